"""Linear MPC of the feature dynamics as a QP on OSQP (Eq. 15-17, 23).

At each step, with ``Y`` the stacked predictions and ``U`` the stacked velocity changes:

    minimize    q ||Y - Y*||^2 + alpha^2 ||U||^2 + rho1 eps + rho2 eps^2
    subject to  Y = Y0 + Phi U                      (prediction, Eq. 14)
                y_min - eps <= Y <= y_max + eps     (output bounds, every predicted step)
                v_min <= u(k+j) <= v_max            (velocity bounds)
                -a Ts <= du(k+j) <= a Ts            (velocity-change bounds)
                joint speed and acceleration bounds (with an arm: ibvs_sim.control.arm)
                eps >= 0

With feed-forward on (:meth:`~ibvs_sim.control.types.Controller.enable_feedforward`),
the prediction starts from the estimated current features and the free response ``Y0``
carries the estimated target-induced feature velocity ``d`` over the horizon,
``y(k+i|k) += i Ts d`` (constant velocity): the cost and the output bounds then apply to
the predicted moving features.

The single slack ``eps`` (px) softens the output bounds so the QP always has a solution.
Its linear penalty ``rho1`` is exact (zero slack whenever the hard problem is feasible)
only while ``rho1`` exceeds the sum of the bound multipliers, which nearly infeasible
states can break. So when a solve returns a positive slack, an LP finds the least slack
any admissible command achieves and the QP is solved again with the slack capped there:
the result tracks best among the commands of least violation (zero when the hard bounds
can be met). The QP's bounds sit 0.1 px inside the nominal ones, which absorbs OSQP's
tolerance; the reported slack is the violation of the nominal bounds. Internally
``U = D z`` with ``D`` the velocity-change bounds, so ``z`` is dimensionless in [-1, 1].
The problem is set up once; every step updates ``P``, ``q``, ``A``, ``l``, ``u`` with the
same sparsity and warm starts.

One row per predicted output carries its bounds. Over the box of ``z`` the row can only
reach ``[min, max]`` of ``Phi_i D z``; a bound it cannot reach is redundant and is set to
infinity (the row becomes loose when both are), which changes no solution but spares
OSQP hundreds of iterations on inactive rows. The slack enters each row with the sign
that softens its reachable bound. Only when a row can reach both bounds (the reachable
set spans the whole window; not possible with the default bounds) is its second bound
tightened by ``eps`` instead: still exact while the hard problem is feasible (``eps = 0``).
"""

from __future__ import annotations

import abc
import math
import time
from dataclasses import dataclass

import daqp
import numpy as np
import osqp
import scipy.sparse as spa
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from ibvs_sim.control.arm import ArmState, joint_rows, n_joint_rows, unit_rows
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.interrupts import raise_if_interrupted
from ibvs_sim.control.prediction import HorizonPredictor, stack_phi
from ibvs_sim.control.types import INJECTED_FAILURE, Controller, ControlOutput
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError

_OSQP_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
#: DAQP's exit flags of a solution: optimal, optimal with soft constraints violated.
_DAQP_OK = (1, 2)
_DAQP_STATUS = {
    1: "solved",
    2: "solved (soft)",
    -1: "primal infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}
_INF = 1.0e30
_OUTPUT_MARGIN_PX = 0.1
_RHO0 = 0.1  # OSQP's default initial ADMM step size
_SLACK_CAP_PX = 0.03  # room above the least violation when the slack is capped
#: What _build_qp sets: one QP's layout, data arrays and solver.
_LAYOUT_ATTRS = (
    "_nu",
    "_nz",
    "_nyp",
    "_r3",
    "_r4",
    "_r5",
    "_rs",
    "_m",
    "_n_arm",
    "_A",
    "_a_rows",
    "_a_cols",
    "_a_ind",
    "_p_rows",
    "_p_cols",
    "_p_ind",
    "_P",
    "_q",
    "_l",
    "_u",
    "_zlo",
    "_zhi",
    "_reach_margin",
    "_solver",
)


@dataclass(frozen=True)
class _QPResult:
    """One QP solve: the solution ``[z; eps]``, whether it is usable, the solver's words."""

    x: NDArray[np.float64]
    ok: bool
    status: str
    iterations: int


class AlphaPolicy(abc.ABC):
    """Source of the input weight ``alpha`` from the predicted error level ``S`` (px)."""

    def __init__(self, Ts: float) -> None:
        self.Ts = float(Ts)
        self._s_prev = math.nan

    def reset(self) -> None:
        """Forget the previous error level."""
        self._s_prev = math.nan

    def rate(self, S: float) -> float:
        """``M = |S(k) - S(k-1)| / Ts`` (px/s), 0 on the first call; remembers ``S``."""
        M = 0.0 if math.isnan(self._s_prev) else abs(S - self._s_prev) / self.Ts
        self._s_prev = S
        return M

    @abc.abstractmethod
    def __call__(self, S: float) -> tuple[float, float]:
        """``(alpha, M)`` for the current error level."""


class FixedAlpha(AlphaPolicy):
    """A constant ``alpha`` (MPC-L, MPC-H); ``M`` is still reported."""

    def __init__(self, alpha: float, Ts: float) -> None:
        super().__init__(Ts)
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ConfigError(f"alpha={alpha!r} must be a finite number >= 0")
        self.alpha = float(alpha)

    def __call__(self, S: float) -> tuple[float, float]:
        return self.alpha, self.rate(S)


class LinearMPC(Controller):
    """Successively linearized MPC with a fixed or scheduled input weight.

    Each step linearizes at ``(p(k), u(k-1))``, predicts over the horizon, evaluates
    ``S(k)`` of Eq. 22 on the free response (the prediction with ``u(k-1)`` held, known
    before the QP is solved), asks the policy for ``alpha``, solves the QP and applies
    ``u(k) = u(k-1) + du*`` (first block), clipped into the bounds to remove OSQP's
    tolerance (the correction is reported as ``clip``).

    Args:
        config: Controller parameters.
        intrinsics: Camera intrinsics.
        alpha_policy: Source of ``alpha`` each step.
        name: Name reported by the controller.
        n_points: Number of feature points.
    """

    name = "mpc"
    solves_online = True
    wants_arm = True
    uses_feedforward = True
    compensates_latency = True

    def __init__(
        self,
        config: ControllerConfig,
        intrinsics: Intrinsics,
        alpha_policy: AlphaPolicy,
        *,
        name: str | None = None,
        n_points: int = 4,
    ) -> None:
        super().__init__(config, intrinsics, n_points)
        if name is not None:
            self.name = name
        self.alpha_policy = alpha_policy
        c = config
        self.Np, self.Nc = c.Np, c.Nc
        self.predictor = HorizonPredictor(intrinsics, c.Ts, c.Np, propagate_depth=c.propagate_depth)
        self._ny = 2 * self.n_points
        lo, hi = c.output_bounds(self.n_points)
        # The QP sees the output bounds moved 0.1 px inward: more than OSQP's primal
        # tolerance, and room for the small slack an inexact penalty may leave.
        self._y_lo = np.tile(lo + _OUTPUT_MARGIN_PX, self.Np)  # (ny Np,)
        self._y_hi = np.tile(hi - _OUTPUT_MARGIN_PX, self.Np)
        self._w = float(c.output_weight)
        self._D = np.tile(self._du_max, self.Nc)  # (6 Nc,) scale of z
        self._backend = c.qp_backend
        # Two QPs of the same variables: with the arm's joint rows (used while one of them
        # can bind) and without (the free-flying camera, and the arm far from its limits),
        # so that loose joint rows cost the solver nothing.
        self._layouts: dict[bool, dict[str, object]] = {}
        for with_arm in (False, True):
            self._build_qp(n_joint_rows(6, self.Nc) if with_arm else 0)
            self._layouts[with_arm] = {k: getattr(self, k) for k in _LAYOUT_ATTRS}
        self._with_arm = True
        # the z box of one step as centre and half-widths (later blocks: [-1, 1])
        self._box_centre = np.zeros(6 * self.Nc)
        self._box_half = np.ones(6 * self.Nc)
        self.reset()

    # QP layout ---------------------------------------------------------------------

    def _use_layout(self, with_arm: bool) -> None:
        """Make the QP with (or without) the arm's joint rows the current one."""
        if with_arm != self._with_arm:
            self.__dict__.update(self._layouts[with_arm])
            self._with_arm = with_arm

    def _build_qp(self, n_arm: int) -> None:
        c = self.config
        ny, Np, Nc = self._ny, self.Np, self.Nc
        nu = 6 * Nc
        nz = nu + 1
        nyp = ny * Np
        self._nu, self._nz, self._nyp = nu, nz, nyp
        r3 = nyp
        r4 = r3 + nu
        r5 = r4 + 6 * (Nc - 1)
        # joint-limit rows of a 6-joint arm (if any), then the slack's
        self._n_arm = n_arm
        rs = r5 + self._n_arm
        m = rs + 1
        self._r3, self._r4, self._r5, self._rs, self._m = r3, r4, r5, rs, m

        # Structural pattern of Phi: block (i, j) is nonzero for i >= j (0-based).
        phi_mask = np.zeros((Np, ny, Nc, 6), dtype=bool)
        for j in range(Nc):
            phi_mask[j:, :, j, :] = True
        phi_mask = phi_mask.reshape(nyp, nu)

        A = np.zeros((m, nz))
        mask = np.zeros((m, nz), dtype=bool)
        A[:nyp, nu] = 1.0
        mask[:nyp, :nu] = phi_mask
        A[r3:r4, :nu] = np.eye(nu)
        for j in range(1, Nc):
            for n in range(j + 1):
                A[r4 + 6 * (j - 1) : r4 + 6 * j, 6 * n : 6 * (n + 1)] = np.eye(6)
        A[rs, nu] = 1.0
        mask |= A != 0.0
        mask[r5:rs, :nu] = True
        self._A = A
        csc = spa.csc_matrix(mask.astype(float))
        csc.sort_indices()
        self._a_rows = csc.indices.copy()
        self._a_cols = np.repeat(np.arange(nz), np.diff(csc.indptr))
        self._a_ind = (csc.indices.copy(), csc.indptr.copy())

        pmask = np.triu(np.ones((nz, nz), dtype=bool))
        pmask[:nu, nu] = False
        pcsc = spa.csc_matrix(pmask.astype(float))
        pcsc.sort_indices()
        self._p_rows = pcsc.indices.copy()
        self._p_cols = np.repeat(np.arange(nz), np.diff(pcsc.indptr))
        self._p_ind = (pcsc.indices.copy(), pcsc.indptr.copy())
        self._P = np.zeros((nz, nz))
        self._P[nu, nu] = 2.0 * c.slack_quadratic

        self._q = np.zeros(nz)
        self._q[nu] = c.slack_weight
        self._l = np.full(m, -_INF)
        self._u = np.full(m, _INF)
        self._l[r3:r4] = -1.0
        self._u[r3:r4] = 1.0
        self._l[rs] = 0.0
        self._zlo = -np.ones(nu)
        self._zhi = np.ones(nu)
        self._reach_margin = 1.0e-6  # px

        # Set up at a nominal operating point (the factorization pattern is what matters).
        side = 60.0
        cx, cy = self.intrinsics.cx, self.intrinsics.cy
        base = np.array([[side, side], [side, -side], [-side, -side], [-side, side]])
        reps = -(-self.n_points // 4)
        p_nom = np.tile(base, (reps, 1))[: self.n_points] + np.array([cx, cy])
        z_nom = np.full(self.n_points, self.intrinsics.fx * 0.1 / (2 * side))
        G, Y0 = self.predictor.predict(p_nom, z_nom, np.zeros(6))
        self._fill(
            G,
            Y0,
            np.broadcast_to(p_nom.reshape(1, -1), Y0.shape),
            0.5 * (c.alpha_low + c.alpha_high),
            self._velocity_box(),
        )
        if self._backend == "daqp":
            self._solver = None  # DAQP solves the dense arrays from scratch every step
            return
        P0 = spa.csc_matrix((self._P[self._p_rows, self._p_cols], *self._p_ind), shape=(nz, nz))
        A0 = spa.csc_matrix((self._A[self._a_rows, self._a_cols], *self._a_ind), shape=(m, nz))
        self._solver = osqp.OSQP()
        self._solver.setup(
            P0,
            self._q,
            A0,
            self._l,
            self._u,
            verbose=False,
            eps_abs=c.osqp_eps_abs,
            eps_rel=c.osqp_eps_rel,
            max_iter=int(c.osqp_max_iter),
            rho=_RHO0,
            polishing=bool(c.osqp_polishing),
            warm_starting=True,
            # z is already normalized by the velocity-change bounds; OSQP's equilibration,
            # frozen at setup while P and A change every step, slowed convergence
            # (hundreds of iterations at p99), so it is off.
            scaling=0,
            check_termination=5,
            adaptive_rho_interval=50,
        )

    def _fill(
        self,
        G: NDArray[np.float64],
        Y0: NDArray[np.float64],
        ref: NDArray[np.float64],
        alpha: float,
        box: tuple[NDArray[np.float64], NDArray[np.float64]],
        arm_rows: tuple[NDArray[np.float64], ...] | None = None,
    ) -> NDArray[np.float64]:
        """Write this step's QP data into the dense work arrays; returns ``Phi D`` (ny Np, nu)."""
        nu, nyp = self._nu, self._nyp
        Phis = stack_phi(G, self.Nc) * self._D  # (ny Np, nu)
        e0 = (Y0 - ref).reshape(-1)  # (ny Np,)
        w = self._w
        H = Phis.T @ Phis
        H *= 2.0 * w
        H[np.diag_indices(nu)] += (2.0 * alpha * alpha) * self._D * self._D
        self._P[:nu, :nu] = H
        self._q[:nu] = (2.0 * w) * (Phis.T @ e0)
        self._A[:nyp, :nu] = Phis
        # Velocity bounds in z units: block 0 meets the velocity-change box directly.
        vlo, vhi = box
        zlo = self._zlo
        zhi = self._zhi
        np.maximum(-1.0, vlo, out=zlo[:6])
        np.minimum(1.0, vhi, out=zhi[:6])
        r3 = self._r3
        self._l[r3 : r3 + nu] = zlo
        self._u[r3 : r3 + nu] = zhi
        if self.Nc > 1:
            r4 = self._r4
            self._l[r4 : self._r5] = np.tile(vlo, self.Nc - 1)
            self._u[r4 : self._r5] = np.tile(vhi, self.Nc - 1)
        # Reachable range of every output row over the z box; unreachable bounds drop.
        a = Phis * zlo
        b = Phis * zhi
        reach_lo = np.minimum(a, b).sum(axis=1)
        reach_hi = np.maximum(a, b).sum(axis=1)
        y0 = Y0.reshape(-1)
        lo = self._y_lo - y0
        hi = self._y_hi - y0
        need_lo = reach_lo <= lo + self._reach_margin
        need_hi = reach_hi >= hi - self._reach_margin
        if arm_rows is not None:
            A_arm, lo_arm, hi_arm = arm_rows
            self._A[self._r5 : self._rs, :nu] = A_arm
            self._l[self._r5 : self._rs] = lo_arm
            self._u[self._r5 : self._rs] = hi_arm
        self._u[self._rs] = _INF  # slack uncapped unless a step needs it
        self._l[:nyp] = np.where(need_lo, lo, -_INF)
        self._u[:nyp] = np.where(need_hi, hi, _INF)
        # slack sign: +1 softens the lower bound, -1 the upper one
        self._A[:nyp, nu] = np.where(need_hi & ~need_lo, -1.0, 1.0)
        return Phis

    def _velocity_box(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """This step's twist bounds as velocity changes in z units (6,) x 2 (unclipped to
        the velocity-change box, which block 0 meets as well)."""
        up = self._u_prev
        return (-self._twist_max - up) / self._du_max, (self._twist_max - up) / self._du_max

    def _arm_rows(
        self,
        arm: ArmState | None,
        box: tuple[NDArray[np.float64], NDArray[np.float64]],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
        """The joint-limit rows with the bounds the z box can reach, or None if none can
        (``box``: :meth:`_velocity_box`)."""
        if arm is None:
            return None
        if arm.n_joints != 6:
            raise ConfigError(f"the MPC's joint rows are for a 6-joint arm, got {arm.n_joints}")
        up = self._u_prev
        # rows of unit norm only when one can bind (the test does not depend on the norm)
        A, lo, hi = joint_rows(
            arm, up, self._du_max, self.config.Ts, self.Nc, unit=False, twist_max=self._twist_max
        )
        # the z box of this step (as in _fill): a bound it cannot reach is dropped; over a
        # box of centre c and half-widths r a row reaches A c -/+ |A| r
        zlo = np.maximum(-1.0, box[0])
        zhi = np.minimum(1.0, box[1])
        centre = self._box_centre
        half = self._box_half
        centre[:6] = 0.5 * (zlo + zhi)
        half[:6] = 0.5 * (zhi - zlo)
        mid = A @ centre
        rad = np.abs(A) @ half
        tol = 1e-6 * rad
        need_lo = mid - rad <= lo + tol
        need_hi = mid + rad >= hi - tol
        if not (need_lo.any() or need_hi.any()):
            return None
        A, lo, hi = unit_rows(A, lo, hi)
        return A, np.where(need_lo, lo, -_INF), np.where(need_hi, hi, _INF)

    # Controller API ----------------------------------------------------------------

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Set the previous command (zero by default); clear the weight's memory and warm start."""
        self._u_prev = self._initial_command(u_prev)
        self.alpha_policy.reset()
        self._reset_feedforward()
        self._restart_solver()

    def _restart_solver(self) -> None:
        """Initial step size and a zero warm start, so a run does not depend on the last one."""
        for layout in self._layouts.values():
            solver = layout["_solver"]
            if solver is None:
                continue
            solver.update_settings(rho=_RHO0)  # type: ignore[attr-defined]
            solver.warm_start(x=np.zeros(self._nz), y=np.zeros(int(layout["_m"])))  # type: ignore[attr-defined]

    def step(
        self,
        features: ArrayLike,
        depths: ArrayLike,
        desired: ArrayLike,
        arm: ArmState | None = None,
    ) -> ControlOutput:
        """One MPC step (see :meth:`Controller.step`)."""
        t0 = time.perf_counter()
        p, Z, ref, usable = self._parse(features, depths, desired, self.Np)
        p, Z, d, usable = self._feedforward_step(p, Z, ref, usable)
        if not usable:
            return self._fallback(
                t0, "invalid measurement", None, None, math.nan, math.nan, math.nan
            )
        up = self._u_prev
        G, Y0 = self.predictor.predict(p, Z, up)  # (Np, ny, 6), (Np, ny)
        Y0 = self._with_target_motion(Y0, d)  # the target's estimated image motion
        S = float(np.abs(ref - Y0).sum()) / self.Np
        alpha, M = self.alpha_policy(S)
        if self._solver_fault_active():
            self._restart_solver()
            return self._fallback(t0, INJECTED_FAILURE, G, Y0, alpha, S, M)
        box = self._velocity_box()
        arm_rows = self._arm_rows(arm, box)
        self._use_layout(arm_rows is not None)
        Phis = self._fill(G, Y0, ref, alpha, box, arm_rows)
        res = self._solve_qp(update=True)
        iterations = res.iterations
        nu = self._nu
        z, solver_status = res.x, res.status
        if not res.ok or z[nu] > _OUTPUT_MARGIN_PX:
            # Either the penalty was too weak for this state or the solver stalled (nearly
            # degenerate geometry). Cap the slack at the least violation any admissible
            # command achieves and solve again: lexicographic soft bounds.
            lp = self._least_violation()
            if lp is None:
                self._restart_solver()
                return self._fallback(t0, solver_status, G, Y0, alpha, S, M, iterations)
            self._u[self._rs] = lp[nu] + _SLACK_CAP_PX
            res = self._solve_qp(update=False, cap_only=True, restart_from=None if res.ok else lp)
            iterations += res.iterations
            if res.ok:
                z, solver_status = res.x, res.status
            else:
                # thin feasible sets can stall ADMM: the LP's command is admissible too
                self._restart_solver()
                z, solver_status = lp, f"least-violation LP ({res.status})"
        # violation of the nominal bounds (the QP's bounds sit the margin inside them)
        slack = max(0.0, float(z[nu]) - _OUTPUT_MARGIN_PX)
        u_raw = up + self._D[:6] * z[:6]
        u_cmd, clip = self._clip_command(u_raw)
        U = self._D * z[:nu]
        U[:6] = u_cmd - up
        predicted = Y0 + (Phis @ (U / self._D)).reshape(self.Np, self._ny)
        return self._commit(
            u_cmd, "solved", t0, predicted, alpha, S, M, slack, solver_status, iterations, clip
        )

    def _solve_qp(
        self,
        *,
        update: bool,
        cap_only: bool = False,
        restart_from: NDArray[np.float64] | None = None,
    ) -> _QPResult:
        """Solve the current QP with the configured solver.

        Args:
            update: Pass this step's whole QP data to the solver first.
            cap_only: Only the slack's upper bound changed since the last solve.
            restart_from: Restart the solver and warm start it from this point (OSQP).
        """
        if self._backend == "daqp":
            # dense active set, from scratch: exact to its tolerances, no warm start needed
            x, _, flag, info = daqp.solve(self._P, self._q, self._A, self._u, self._l)
            x = np.asarray(x, dtype=float)
            ok = flag in _DAQP_OK and bool(np.isfinite(x).all())
            status = _DAQP_STATUS.get(int(flag), f"exit flag {flag}")
            return _QPResult(x, ok, status, int(info["iterations"]))
        solver = self._solver
        if update:
            solver.update(
                q=self._q,
                l=self._l,
                u=self._u,
                Px=self._P[self._p_rows, self._p_cols],
                Ax=self._A[self._a_rows, self._a_cols],
            )
        elif cap_only:
            solver.update(u=self._u)
        if restart_from is not None:
            self._restart_solver()
            solver.warm_start(x=restart_from)
        res = solver.solve(raise_error=False)
        raise_if_interrupted(res)  # a Ctrl-C that OSQP caught during the solve
        x = np.asarray(res.x, dtype=float)
        ok = res.info.status_val in _OSQP_OK and bool(np.isfinite(x).all())
        return _QPResult(x, ok, res.info.status, int(res.info.iter))

    def _least_violation(self) -> NDArray[np.float64] | None:
        """``[z; eps]`` of least slack (px) that the current constraints admit (LP, HiGHS)."""
        A = self._A
        lo, hi = self._l, self._u
        rows = np.arange(self._rs)  # every row but the slack's own bound
        has_lo = rows[lo[rows] > -_INF]
        has_hi = rows[hi[rows] < _INF]
        A_ub = np.vstack([-A[has_lo], A[has_hi]])
        b_ub = np.concatenate([-lo[has_lo], hi[has_hi]])
        cost = np.zeros(self._nz)
        cost[self._nu] = 1.0
        bounds = [(None, None)] * self._nu + [(0.0, None)]
        res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            return None
        return np.asarray(res.x, dtype=float)

    def _fallback(
        self,
        t0: float,
        reason: str,
        G: NDArray[np.float64] | None,
        Y0: NDArray[np.float64] | None,
        alpha: float,
        S: float,
        M: float,
        iterations: int = 0,
    ) -> ControlOutput:
        up = self._u_prev.copy()
        predict = None if G is None or Y0 is None else (lambda u: Y0 + G @ (u - up))
        return self._fallback_output(
            t0, reason, predict, (self.Np, self._ny), alpha, S, M, iterations
        )
