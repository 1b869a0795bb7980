"""The nonlinear MPC: model, optimality, bounds, fallbacks and the closed loop on the UR3.

Oracles: the independent state dynamics of :mod:`ibvs_sim.core.model`; the free-flying camera
integrated exactly on SE(3) (the prediction and the bounds are checked on the exact
motion, not on the controller's own model); a brute-force search of the command box
with the exact-motion cost.
"""

from __future__ import annotations

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from ibvs_sim.control import ControllerConfig, NMPCOptions, NonlinearMPC, make_controller
from ibvs_sim.control.nmpc import point_rates
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T
from ibvs_sim.core.model import state_dynamics
from ibvs_sim.core.tag_geometry import R_TAG_CV_UPRIGHT, corners_in_tag
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, FreeFlyingCamera, paper_scenario
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario

K = PAPER_INTRINSICS
CFG = ControllerConfig()


@pytest.fixture(scope="module")
def nmpc_low() -> NonlinearMPC:
    """NMPC with the fixed weight alpha_low (no fuzzy memory between calls)."""
    return NonlinearMPC(CFG, K, NMPCOptions(alpha="low"))


def exact_features(cam: FreeFlyingCamera, twists: np.ndarray) -> np.ndarray:
    """Features (len, 4, 2) after each period with the given twists held, on SE(3)."""
    c = cam.copy()
    out = []
    for u in twists:
        c.step(u, CFG.Ts)
        out.append(c.features())
    return np.array(out)


def random_camera(rng: np.random.Generator, depth: float = 0.25) -> FreeFlyingCamera:
    """A camera looking at the 0.065 m tag from a random nearby pose."""
    from ibvs_sim.core.frames import se3_exp

    T = make_T(R_TAG_CV_UPRIGHT, [0.0, 0.0, depth]) @ se3_exp(
        np.concatenate([rng.uniform(-0.04, 0.04, 3), rng.uniform(-0.3, 0.3, 3)])
    )
    return FreeFlyingCamera(corners_in_tag(0.065), T, K)


def test_point_rates_equal_the_model_state_dynamics() -> None:
    rng = np.random.default_rng(1)
    x = ca.SX.sym("x", 12)
    u = ca.SX.sym("u", 6)
    f = ca.Function("f", [x, u], [point_rates(x, u, K, 4)])
    for _ in range(20):
        p = rng.uniform([40, 30], [600, 450], (4, 2))
        Z = rng.uniform(0.1, 1.0, 4)
        tw = rng.uniform(-0.3, 0.3, 6)
        got = np.asarray(f(np.column_stack([p, Z]).reshape(-1), tw)).reshape(4, 3)
        ref = state_dynamics(np.concatenate([p.reshape(-1), Z]), tw, K)
        assert np.allclose(got[:, :2].reshape(-1), ref[:8], rtol=1e-12, atol=1e-9)
        assert np.allclose(got[:, 2], ref[8:], rtol=1e-12, atol=1e-12)


def test_prediction_matches_the_exact_motion_over_the_horizon(nmpc_low: NonlinearMPC) -> None:
    rng = np.random.default_rng(2)
    for _ in range(10):
        cam = random_camera(rng)
        up = rng.uniform(-0.25, 0.25, 6)
        du = rng.uniform(-1, 1, 6) * CFG.du_max
        Y = nmpc_low.predict(cam.features(), cam.depths(), up, du)  # (Np, 8)
        ref = exact_features(cam, np.tile(up + du, (CFG.Np, 1)))
        assert np.abs(Y - ref.reshape(CFG.Np, 8)).max() < 0.05  # RK4, one step per Ts


def test_command_is_the_optimum_of_the_exact_motion_cost(nmpc_low: NonlinearMPC) -> None:
    """No command on a grid of the velocity-change box does better on the exact cost."""
    rng = np.random.default_rng(3)
    cam = random_camera(rng, depth=0.3)
    p, Z = cam.features(), cam.depths()
    up = np.zeros(6)
    ref = np.tile(DESIRED_FEATURES.reshape(-1), CFG.Np)
    alpha = CFG.alpha_low

    def cost(u: np.ndarray) -> float:
        e = exact_features(cam, np.tile(u, (CFG.Np, 1))).reshape(-1) - ref
        return CFG.output_weight * e @ e + alpha**2 * np.sum((u - up) ** 2)

    nmpc_low.reset()
    out = nmpc_low.step(p, Z, DESIRED_FEATURES)
    assert out.status == "ok" and out.alpha == alpha
    best = cost(out.twist)
    # random points of the box and the solution perturbed along every axis
    cands = [rng.uniform(-1, 1, 6) * CFG.du_max for _ in range(200)]
    for j in range(6):
        for s in (-1e-3, 1e-3):
            d = out.twist.copy()
            d[j] += s
            cands.append(np.clip(d, -CFG.du_max, CFG.du_max))
    worse = [cost(up + c) for c in cands]
    assert best <= min(worse) * (1 + 1e-6)


def test_output_bound_holds_on_the_exact_motion_when_the_goal_lies_beyond_it() -> None:
    """Goal 10 px past u_max: the features stop at the bound (active), never beyond."""
    ctrl = make_controller("nmpc", CFG, K)
    goal = DESIRED_FEATURES + np.array([230.0, 0.0])  # right corners at u = 610 px > 600
    cam = paper_scenario("test2", side_m=0.065)
    lo, hi = CFG.output_bounds()
    ctrl.reset()
    u_max_seen = 0.0
    for _ in range(100):
        u_prev = ctrl.u_prev
        out = ctrl.step(cam.features(), cam.depths(), goal)
        assert out.status == "ok" and out.slack == 0.0
        assert np.all(np.abs(out.twist) <= CFG.twist_max + 1e-12)
        assert np.all(np.abs(out.twist - u_prev) <= CFG.du_max + 1e-12)
        cam.step(out.twist, CFG.Ts)
        f = cam.features().reshape(-1)
        assert np.all(f >= lo - 1e-6) and np.all(f <= hi + 1e-6)
        u_max_seen = max(u_max_seen, float(f[::2].max()))
    assert u_max_seen > hi[0] - 1.0  # the bound was reached: it was active
    assert np.abs(cam.features()[2:] - goal[2:]).max() < 1.0  # the free corners converged


def test_invalid_measurement_decelerates_and_reset_is_deterministic() -> None:
    ctrl = make_controller("nmpc", CFG, K)
    u0 = np.array([0.1, -0.05, 0.02, 0.0, 0.2, -0.01])
    ctrl.reset(u0)
    out = ctrl.step(np.full((4, 2), np.nan), np.full(4, np.nan), DESIRED_FEATURES)
    assert out.status == "fallback"
    assert np.all(np.abs(out.twist) <= np.abs(u0) + 1e-15)
    assert np.all(np.abs(out.twist - u0) <= CFG.du_max + 1e-12)
    cam = paper_scenario("test1", side_m=0.065)
    a, b = [], []
    for seq in (a, b):
        ctrl.reset()
        c = cam.copy()
        for _ in range(5):
            o = ctrl.step(c.features(), c.depths(), DESIRED_FEATURES)
            c.step(o.twist, CFG.Ts)
            seq.append(o.twist)
    assert np.allclose(a, b, atol=1e-10)
    with pytest.raises(ConfigError, match="alpha"):
        NMPCOptions(alpha="medium")
    with pytest.raises(ConfigError, match="substeps"):
        NMPCOptions(substeps=0)


@pytest.mark.parametrize("name", ["test1", "test2"])
def test_nmpc_converges_on_the_ur3_within_every_bound(name: str) -> None:
    """Closed loop with exact projected features (oracle), latency and the real arm."""
    tr = run_scenario(load_scenario(name), "nmpc", oracle=True)
    m = tr.metrics()
    assert tr.meta["controller"] == "nmpc" and tr.meta["oracle"]
    assert np.all(tr.control_status == "ok")
    assert m.converged and m.final_error_px < 1.0
    assert m.visibility_violation_px == 0.0
    assert m.max_linear_speed <= 0.3 * 1.02 and m.max_angular_speed <= 0.3 * 1.02
    assert m.max_linear_accel <= 0.6 * 1.05 and m.max_angular_accel <= 0.6 * 1.05
    assert np.all(np.abs(np.diff(tr.twist_cmd, axis=0)) <= 0.6 * 0.04 + 1e-9)


def test_cli_runs_nmpc() -> None:
    args = ["run", "test2", "--controller", "nmpc", "--oracle", "--duration", "2", "--json"]
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args],
        capture_output=True,
        text=True,
        check=True,
    )
    out = json.loads(r.stdout)
    assert out["controller"] == "nmpc" and out["visibility_violation_px"] == 0.0
    assert out["final_error_px"] < 5.0
