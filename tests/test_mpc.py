"""The MPC QP: closed-form agreement, bounds, soft output constraints and fallbacks.

Oracles: the closed-form least-squares solution built from the dense reference
prediction (linearize + ZOH + Eq. 14); an LP (scipy's HiGHS) that decides whether the
hard output bounds can be met at all.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from ibvs_sim.control import (
    CONTROLLER_NAMES,
    STATUSES,
    ControllerConfig,
    LinearMPC,
    make_controller,
)
from ibvs_sim.control.condensed_qp import CondensedQP
from ibvs_sim.control.prediction import prediction_matrices
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.model import linearize, zoh
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES

K = PAPER_INTRINSICS
CFG = ControllerConfig()
TOL = 1e-9


def dense_prediction(
    cfg: ControllerConfig, p: np.ndarray, Z: np.ndarray, u_prev: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Free response Y0 (ny Np,) and Phi (ny Np, 6 Nc) from the reference path."""
    lin = linearize(p, Z, u_prev, K)
    Ak, Bk, Mk = zoh(lin.A_J, lin.B_J, lin.K, cfg.Ts)
    F, G, Phi, Gamma = prediction_matrices(Ak, Bk, Mk, cfg.Np, cfg.Nc)
    return F @ lin.x_op + G @ u_prev + Gamma, Phi


def closed_form(cfg: ControllerConfig, alpha: float, p, Z, u_prev, desired) -> np.ndarray:
    """argmin q ||Y0 + Phi U - Y*||^2 + alpha^2 ||U||^2 (no constraints)."""
    Y0, Phi = dense_prediction(cfg, p, Z, u_prev)
    ystar = np.tile(np.asarray(desired, float).reshape(-1), cfg.Np)
    q = cfg.output_weight
    H = q * Phi.T @ Phi + alpha**2 * np.eye(Phi.shape[1])
    return np.linalg.solve(H, -q * Phi.T @ (Y0 - ystar))


@pytest.mark.parametrize("Nc", [1, 3])
@pytest.mark.parametrize("name", ["mpc-l", "mpc-h"])
def test_unconstrained_solution_equals_least_squares(name: str, Nc: int) -> None:
    cfg = dataclasses.replace(CFG, Nc=Nc)
    ctrl = make_controller(name, cfg, K)
    alpha = cfg.alpha_low if name == "mpc-l" else cfg.alpha_high
    # Small errors keep du inside its bounds (MPC-L moves a lot per pixel of error).
    err = 0.02 if name == "mpc-l" else 0.3
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(20):
        p = DESIRED_FEATURES + rng.normal(0.0, err, (4, 2))
        Z = rng.uniform(0.3, 0.4, 4)
        u_prev = rng.uniform(-0.1, 0.1, 6) * err / 10
        U = closed_form(cfg, alpha, p, Z, u_prev, DESIRED_FEATURES)
        du = U.reshape(Nc, 6)
        u_path = u_prev + np.cumsum(du, axis=0)
        # keep only states where no bound is near: the QP must then equal least squares
        if np.abs(du).max() > 0.8 * cfg.du_max[0] or np.abs(u_path).max() > 0.25:
            continue
        ctrl.reset(u_prev)
        out = ctrl.step(p, Z, DESIRED_FEATURES)
        assert out.status == "ok" and out.slack <= cfg.slack_tol_px
        # to the solver tolerance (eps = 1e-6 on z = du / du_max)
        assert np.allclose(out.twist - u_prev, du[0], rtol=1e-3, atol=1e-4 * cfg.du_max[0])
        Y0, Phi = dense_prediction(cfg, p, Z, u_prev)
        U_applied = U.copy()
        U_applied[:6] = out.twist - u_prev
        assert np.allclose(out.predicted.reshape(-1), Y0 + Phi @ U_applied, atol=1e-6)
        checked += 1
    assert checked >= 10


def _hard_margin(cfg: ControllerConfig, p, Z, u_prev) -> float:
    """Largest t such that some feasible du keeps every prediction t px inside the bounds."""
    Y0, Phi = dense_prediction(cfg, p, Z, u_prev)
    lo, hi = cfg.output_bounds(4)
    lo, hi = np.tile(lo, cfg.Np), np.tile(hi, cfg.Np)
    dmax, vmax = cfg.du_max, cfg.twist_max
    box = list(zip(np.maximum(-dmax, -vmax - u_prev), np.minimum(dmax, vmax - u_prev), strict=True))
    # variables [du (6), t]: maximize t subject to lo + t <= Y0 + Phi du <= hi - t
    n = Phi.shape[0]
    A = np.vstack([np.hstack([-Phi, np.ones((n, 1))]), np.hstack([Phi, np.ones((n, 1))])])
    b = np.concatenate([Y0 - lo, hi - Y0])
    res = linprog(np.r_[np.zeros(6), -1.0], A_ub=A, b_ub=b, bounds=[*box, (None, 50.0)])
    assert res.status == 0
    return float(res.x[-1])


@pytest.fixture(scope="module")
def controllers() -> dict[str, LinearMPC]:
    return {n: make_controller(n, CFG, K) for n in ("fampc", "mpc-l", "mpc-h")}  # type: ignore[misc]


coord_u = st.floats(20.0, 620.0)
coord_v = st.floats(10.0, 470.0)


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    name=st.sampled_from(["fampc", "mpc-l", "mpc-h"]),
    pts=st.lists(st.tuples(coord_u, coord_v), min_size=4, max_size=4),
    depths=st.lists(st.floats(0.15, 1.2), min_size=4, max_size=4),
    u_frac=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
    desired=st.lists(
        st.tuples(st.floats(100.0, 540.0), st.floats(80.0, 400.0)), min_size=4, max_size=4
    ),
)
def test_commands_respect_bounds_and_outputs_when_feasible(
    controllers: dict[str, LinearMPC], name, pts, depths, u_frac, desired
) -> None:
    ctrl = controllers[name]
    p, Z = np.array(pts), np.array(depths)
    u_prev = np.array(u_frac) * CFG.twist_max
    ctrl.reset(u_prev)
    out = ctrl.step(p, Z, np.array(desired))
    assert out.status in STATUSES
    assert out.twist.shape == (6,)
    assert np.all(np.abs(out.twist) <= CFG.twist_max + TOL)
    assert np.all(np.abs(out.twist - u_prev) <= CFG.du_max + TOL)
    assert out.clip >= 0.0
    margin = _hard_margin(CFG, p, Z, u_prev)
    lo, hi = CFG.output_bounds(4)
    viol = max(0.0, np.maximum(lo - out.predicted, out.predicted - hi).max())
    if out.status != "fallback":
        assert viol == pytest.approx(out.slack, abs=1e-3, rel=1e-4)
    if margin > 0.05:
        # feasible: zero slack and the bounds hold (to the solver's tolerance)
        assert out.status == "ok", (out.status, out.slack, margin)
        assert viol <= 1e-3
    elif margin > 1e-3:
        # feasible by less than the capped slack's room (0.03 px): at most that much
        assert out.status in ("ok", "soft") and out.slack < 0.03
    elif margin < -1e-3:
        # infeasible: the bounds are softened (or the fallback is used), never ignored
        assert out.status in ("soft", "fallback")
        if out.status == "soft":
            assert out.slack >= -margin * (1 - 1e-5) - 1e-3


def test_start_outside_the_output_bounds_gives_a_soft_bounded_command(
    controllers: dict[str, LinearMPC],
) -> None:
    p = np.array([[20.0, 300.0], [25.0, 180.0], [-40.0, 180.0], [-35.0, 300.0]])
    Z = np.full(4, 0.4)
    u0 = np.array([0.1, 0.0, 0.0, 0.0, 0.1, 0.0])
    for name, ctrl in controllers.items():
        ctrl.reset(u0)
        out = ctrl.step(p, Z, DESIRED_FEATURES)
        assert out.status == "soft", name
        assert out.slack > 50.0
        assert np.all(np.abs(out.twist) <= CFG.twist_max + TOL)
        assert np.all(np.abs(out.twist - u0) <= CFG.du_max + TOL)
        # the slack is the largest predicted violation, and the command reduces it
        # compared with holding the previous twist
        lo, hi = CFG.output_bounds(4)
        viol = np.maximum(lo - out.predicted, out.predicted - hi).max()
        assert out.slack == pytest.approx(viol, abs=1e-3)
        Y0, _ = dense_prediction(CFG, p, Z, u0)
        assert viol < np.maximum(lo - Y0.reshape(CFG.Np, 8), Y0.reshape(CFG.Np, 8) - hi).max() - 1.0


def test_solver_failure_uses_the_lp_then_the_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    ctrl = make_controller("mpc-l", dataclasses.replace(CFG, osqp_max_iter=1), K)
    u_prev = np.array([0.2, -0.01, 0.05, -0.3, 0.0, 0.024])
    p = DESIRED_FEATURES + 40.0
    # OSQP cannot finish in one iteration: the least-violation LP supplies the command
    ctrl.reset(u_prev)
    out = ctrl.step(p, np.full(4, 0.4), DESIRED_FEATURES)
    assert out.status == "ok" and "least-violation LP" in out.solver_status
    assert np.all(np.abs(out.twist) <= CFG.twist_max + TOL)
    assert np.all(np.abs(out.twist - u_prev) <= CFG.du_max + TOL)
    # and when that fails too, the previous twist is decelerated
    monkeypatch.setattr(CondensedQP, "least_violation", lambda self: None)
    ctrl.reset(u_prev)
    out = ctrl.step(p, np.full(4, 0.4), DESIRED_FEATURES)
    assert out.status == "fallback"
    assert "iteration" in out.solver_status
    expect = u_prev - np.clip(u_prev, -CFG.du_max, CFG.du_max)
    assert np.allclose(out.twist, expect)


def test_lost_features_use_the_fallback() -> None:
    u_prev = np.array([0.2, -0.01, 0.05, -0.3, 0.0, 0.024])
    expect = u_prev - np.clip(u_prev, -CFG.du_max, CFG.du_max)
    # lost detection: non-finite features
    ctrl2 = make_controller("fampc", CFG, K)
    ctrl2.reset(u_prev)
    out2 = ctrl2.step(np.full((4, 2), np.nan), np.full(4, np.nan), DESIRED_FEATURES)
    assert out2.status == "fallback" and np.allclose(out2.twist, expect)
    out3 = ctrl2.step(np.full((4, 2), np.nan), np.full(4, np.nan), DESIRED_FEATURES)
    assert np.allclose(out3.twist, expect - np.clip(expect, -CFG.du_max, CFG.du_max))


def test_reference_trajectory_and_determinism(controllers: dict[str, LinearMPC]) -> None:
    ctrl = controllers["fampc"]
    p = DESIRED_FEATURES + np.array([[10.0, -5.0]] * 4)
    Z = np.full(4, 0.35)
    ctrl.reset()
    a = [ctrl.step(p, Z, DESIRED_FEATURES) for _ in range(3)]
    ctrl.reset()
    traj = np.broadcast_to(DESIRED_FEATURES, (CFG.Np, 4, 2))
    b = [ctrl.step(p, Z, traj) for _ in range(3)]
    for x, y in zip(a, b, strict=True):
        assert np.allclose(x.twist, y.twist, atol=1e-12) and x.alpha == y.alpha
    with pytest.raises(ConfigError, match="desired"):
        ctrl.step(p, Z, np.zeros((3, 4, 2)))
    with pytest.raises(ConfigError, match="features"):
        ctrl.step(np.zeros((3, 2)), Z, DESIRED_FEATURES)
    with pytest.raises(ConfigError, match="u_prev"):
        ctrl.reset([1.0, 0, 0, 0, 0, 0])


def test_make_controller_names() -> None:
    for name in CONTROLLER_NAMES:
        c = make_controller(name, CFG, K)
        assert c.name == name
    with pytest.raises(ConfigError) as err:
        make_controller("pid", CFG, K)
    for name in CONTROLLER_NAMES:
        assert name in str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"Nc": 11}, "Nc"),
        ({"Ts": 0.0}, "Ts"),
        ({"Ts": float("nan")}, "Ts"),
        ({"u_min_px": 600.0}, "u_min_px"),
        ({"v_min_px": 500.0}, "v_min_px"),
        ({"alpha_high": 250.0}, "alpha_high"),
        ({"v_max": -0.1}, "v_max"),
        ({"Np": 2.5}, "Np"),
        ({"Np": 100_000, "Nc": 1}, "Np"),
        ({"Np": 200, "Nc": 60}, "Nc"),
        ({"osqp_max_iter": 10**9}, "osqp_max_iter"),
        ({"ibvs_matrix": "pseudo"}, "ibvs_matrix"),
        ({"ibvs_gain_inf": 3.0}, "ibvs_gain"),
        ({"propagate_depth": 1}, "propagate_depth"),
    ],
)
def test_config_validation_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        ControllerConfig(**kwargs)
