"""The condensed MPC QP against a second, separately written formulation.

The reference is written here from the paper's equations, sharing no prediction or QP
code with :mod:`ibvs_sim.control.mpc`:

* the point interaction matrix ``L_p`` of Eq. 2 (as corrected in the notes) written out;
* the linearization at ``(s(k), u(k-1))`` with ``A_J`` by central finite differences of
  ``s -> L_p(s, Z) u(k-1)`` and ``B_J = L_p``, the affine term ``K = -A_J s(k)`` (Eq. 8-9);
* exact ZOH from one ``expm`` of the augmented system (Eq. 10);
* the prediction by rolling the discrete model forward with the move-blocked inputs
  ``u(k+j) = u(k-1) + du(k) + .. + du(k+min(j, Nc-1))`` (Eq. 12-14), its matrix by
  superposition of unit inputs;
* the QP in physical units (``du`` in m/s and rad/s, no scaling, no slack variable, hard
  output bounds 0.1 px inside the nominal ones as the controller's QP) solved by quadprog
  (Goldfarb-Idnani) through ``qpsolvers``, a solver the controllers do not use; the
  arm's joint rows come from :func:`ibvs_sim.control.arm.joint_rows` (the arm model, not
  the prediction).

The states are recorded from closed-loop runs of the simulated UR3 (test1, test2, the
visibility task), so the Jacobians, joint velocities and features are those a run meets;
the first move of both formulations must agree to 1e-6 for Nc = 1, 2, 3, 5, with and
without active bounds (the set of cases must contain each kind), for the default QP
solver ("auto": OSQP at Nc = 1, with tolerances tightened for the comparison, DAQP
beyond) and for DAQP at every horizon.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
import scipy.linalg
from qpsolvers import solve_qp

from ibvs_sim.control import make_controller
from ibvs_sim.control.arm import ArmState, joint_rows
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.fampc import FuzzyAdaptiveMPC
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario

MARGIN_PX = 0.1  # the controller's QP keeps the predictions this far inside the bounds
#: Tight OSQP tolerances and polishing: the comparison is of formulations, not of ADMM
TIGHT = {
    "osqp_eps_abs": 1e-9,
    "osqp_eps_rel": 1e-9,
    "osqp_polishing": True,
    "osqp_max_iter": 100000,
}


def L_point(u: float, v: float, Z: float, k: Intrinsics) -> np.ndarray:
    """Eq. 2 (corrected): the pixel interaction matrix (2, 6) of one point."""
    fx, fy = k.fx, k.fy
    ub, vb = u - k.cx, v - k.cy
    return np.array(
        [
            [-fx / Z, 0.0, ub / Z, ub * vb / fy, -(fx + ub * ub / fx), fx * vb / fy],
            [0.0, -fy / Z, vb / Z, fy + vb * vb / fy, -ub * vb / fx, -fy * ub / fx],
        ]
    )


def L_stack(s: np.ndarray, Z: np.ndarray, k: Intrinsics) -> np.ndarray:
    return np.vstack([L_point(s[2 * i], s[2 * i + 1], Z[i], k) for i in range(len(Z))])


def reference_prediction(
    cfg: ControllerConfig, k: Intrinsics, p: np.ndarray, Z: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``Y(U) = Y0 + Phi U``: (ny Np,) and (ny Np, 6 Nc) with ``U`` the stacked ``du``."""
    s0 = p.reshape(-1)
    n = s0.size
    B_J = L_stack(s0, Z, k)
    A_J = np.zeros((n, n))
    h = 1e-4  # px; f is quadratic in s, so central differences are exact up to rounding
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        A_J[:, i] = (L_stack(s0 + e, Z, k) - L_stack(s0 - e, Z, k)) @ up / (2 * h)
    K_aff = -A_J @ s0
    aug = np.zeros((n + 7, n + 7))
    aug[:n, :n] = A_J
    aug[:n, n : n + 6] = B_J
    aug[:n, n + 6] = K_aff
    E = scipy.linalg.expm(aug * cfg.Ts)
    A_k, B_k, M_k = E[:n, :n], E[:n, n : n + 6], E[:n, n + 6]

    def roll(U: np.ndarray) -> np.ndarray:
        du = U.reshape(cfg.Nc, 6)
        x, Y = s0.copy(), []
        for j in range(cfg.Np):
            u = up + du[: min(j, cfg.Nc - 1) + 1].sum(axis=0)
            x = A_k @ x + B_k @ u + M_k
            Y.append(x)
        return np.concatenate(Y)

    Y0 = roll(np.zeros(6 * cfg.Nc))
    Phi = np.column_stack([roll(e) - Y0 for e in np.eye(6 * cfg.Nc)])
    return Y0, Phi


def reference_first_move(
    cfg: ControllerConfig,
    k: Intrinsics,
    p: np.ndarray,
    Z: np.ndarray,
    up: np.ndarray,
    desired: np.ndarray,
    alpha: float,
    arm: ArmState | None,
) -> tuple[np.ndarray, set[str]]:
    """The reference QP's ``u(k)`` (6,) and the kinds of bounds active at its solution."""
    Nc, Np = cfg.Nc, cfg.Np
    Y0, Phi = reference_prediction(cfg, k, p, Z, up)
    ref = np.tile(desired.reshape(-1), Np)
    q = cfg.output_weight
    P = 2 * q * Phi.T @ Phi + 2 * alpha**2 * np.eye(6 * Nc)
    c = 2 * q * Phi.T @ (Y0 - ref)
    lo, hi = cfg.output_bounds(len(Z))
    y_lo = np.tile(lo + MARGIN_PX, Np)
    y_hi = np.tile(hi - MARGIN_PX, Np)
    # the twists of the blocks: u(k+j) = up + S_j U
    S = np.kron(np.tril(np.ones((Nc, Nc))), np.eye(6))
    vmax = np.tile(cfg.twist_max, Nc)
    G = [Phi, -Phi, S, -S]
    h = [y_hi - Y0, Y0 - y_lo, vmax - np.tile(up, Nc), vmax + np.tile(up, Nc)]
    if arm is not None:
        A_z, a_lo, a_hi = joint_rows(arm, up, cfg.du_max, cfg.Ts, Nc, twist_max=cfg.twist_max)
        A_du = A_z / np.tile(cfg.du_max, Nc)  # rows on z = du / du_max, here on du
        keep_hi, keep_lo = a_hi < 1e20, a_lo > -1e20
        G += [A_du[keep_hi], -A_du[keep_lo]]
        h += [a_hi[keep_hi], -a_lo[keep_lo]]
    Gm, hv = np.vstack(G), np.concatenate(h)
    dmax = np.tile(cfg.du_max, Nc)
    # solved in du / du_max (every variable in [-1, 1]): quadprog's Cholesky of P in m/s
    # units is ill-conditioned (condition about 1e8) and misses the optimum
    Zs = solve_qp(
        dmax[:, None] * P * dmax,
        dmax * c,
        Gm * dmax,
        hv,
        lb=-1.0 + 0 * dmax,
        ub=1.0 + 0 * dmax,
        solver="quadprog",
    )
    assert Zs is not None, "the reference QP has no solution"
    U = dmax * Zs
    tol = 1e-7
    kinds = set()
    slack = hv - Gm @ U
    n_out = 2 * Phi.shape[0]
    if (slack[:n_out] < tol).any():
        kinds.add("output")
    if (slack[n_out : n_out + 12 * Nc] < tol).any():
        kinds.add("velocity")
    if arm is not None and (slack[n_out + 12 * Nc :] < tol).any():
        kinds.add("joint")
    if (np.abs(np.abs(U) - dmax) < tol).any():
        kinds.add("velocity change")
    return up + U[:6], kinds


class _Recorder(FuzzyAdaptiveMPC):
    """FAMPC that keeps the inputs of chosen steps: (features, depths, u_prev, arm)."""

    keep: tuple[int, ...] = ()

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.log: list[tuple[np.ndarray, np.ndarray, np.ndarray, ArmState | None]] = []
        self._k = 0

    def reset(self, u_prev=None) -> None:
        super().reset(u_prev)
        self._k = 0

    def step(self, features, depths, desired, arm=None):
        if self._k in self.keep and np.isfinite(features).all():
            self.log.append((np.array(features), np.array(depths), self.u_prev, arm))
        self._k += 1
        return super().step(features, depths, desired, arm=arm)


@cache
def recorded_states() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, ArmState | None]]:
    """States of oracle runs: the start, the transient at the bounds, near the goal."""
    states = []
    for name in ("test1", "test2", "visibility"):
        sc = load_scenario(name)
        rec = _Recorder(sc.controller, sc.intrinsics)
        rec.keep = (0, 3, 25, 70, 200)
        with ServoLoop(sc, rec, oracle=True) as loop:
            loop.run(8.5)
        for f, d, up, arm in rec.log:
            states.append((name, f, d, up, arm))
    return states


#: (Nc, QP solver): "auto" is OSQP at Nc = 1 and DAQP beyond, so DAQP is added at Nc = 1.
SOLVES = [(1, "auto"), (1, "daqp"), (2, "auto"), (3, "auto"), (5, "auto")]


@pytest.mark.parametrize(("Nc", "solver"), SOLVES)
@pytest.mark.parametrize("controller", ["mpc-l", "mpc-h", "fampc"])
def test_first_move_equals_the_reference_formulation(controller: str, Nc: int, solver: str) -> None:
    seen: set[str] = set()
    n_free = 0
    for name, f, d, up, arm in recorded_states():
        sc = load_scenario(name)
        cfg = dataclasses.replace(sc.controller, Nc=Nc, qp_solver=solver, **TIGHT)
        # the task's goal, with and without the arm; and the features moved next to the
        # image's left border, at rest, with a goal beyond it (the output bound holds them)
        near = f - [f[:, 0].min() - 48.0, 0.0]
        cases = (
            (f, up, sc.desired_px, False),
            (f, up, sc.desired_px, True),
            (near, 0.0 * up, near - [23.0, 0.0], True),
        )
        for f_case, up_case, desired, with_arm in cases:
            a = arm if with_arm else None
            ctrl = make_controller(controller, cfg, sc.intrinsics)
            ctrl.reset(up_case)
            out = ctrl.step(f_case, d, desired, arm=a)
            assert out.status == "ok", (name, out.status, out.solver_status)
            u_ref, kinds = reference_first_move(
                cfg, sc.intrinsics, f_case, d, up_case, desired, out.alpha, a
            )
            err = float(np.abs(out.twist - u_ref).max())
            assert err <= 1e-6, (name, Nc, with_arm, kinds, err, out.twist, u_ref)
            seen |= kinds
            n_free += not kinds
    # the cases cover free solutions and every kind of bound
    assert n_free >= 3
    assert {"output", "velocity", "velocity change", "joint"} <= seen, seen
