"""The linear MPC's condensed QP of one layout: its rows, dense data and solver.

Variables ``x = [z; eps]``: the velocity changes scaled by their bounds, ``z = U / D``
(6 Nc, dimensionless, in [-1, 1]), and the output-bound slack ``eps`` (px). Rows, in order:

* ``0 .. ny Np``: the predicted outputs ``y0 + Phi D z`` between the output bounds, each
  softened by ``eps`` on the side it can reach (see :mod:`ibvs_sim.control.mpc`);
* ``r3 .. r4``: the box of ``z`` (block 0 also meets the speed bounds);
* ``r4 .. r5``: the speed bounds of blocks 1 .. Nc-1 (cumulative sums of the blocks);
* ``r5 .. rs``: the arm's joint rows (none in the layout without the arm);
* ``rs``: the slack, ``0 <= eps <= cap``.

A layout is built once; every step writes its numbers into the same dense arrays, and
the solver (OSQP, updated in place and warm started, or DAQP, from scratch on the dense
arrays) solves them. Everything here is plain data plus the solve; what the numbers mean
is the MPC's business.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import daqp
import numpy as np
import osqp
import scipy.sparse as spa
from numpy.typing import NDArray

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.interrupts import raise_if_interrupted
from ibvs_sim.control.prediction import stack_phi
from ibvs_sim.core.small_linalg import add_reduce

#: Infinity of OSQP and DAQP (bounds at or beyond it are absent).
QP_INF = 1.0e30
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
_RHO0 = 0.1  # OSQP's default initial ADMM step size
_OSQP_INF = float(osqp.constant("OSQP_INFTY"))


def _osqp_ext(solver: osqp.OSQP) -> Any:
    """The extension's solver object behind ``solver`` (its ``update_data_vec``,
    ``update_data_mat``, ``solve``, ``info`` and ``solution``), or None where this OSQP
    has none (then its Python interface is used)."""
    ext = getattr(solver, "_solver", None)
    names = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
    return ext if ext is not None and all(hasattr(ext, n) for n in names) else None


@dataclass(frozen=True)
class QPResult:
    """One solve: the solution ``[z; eps]``, whether it is usable, the solver's words."""

    x: NDArray[np.float64]
    ok: bool
    status: str
    iterations: int


class CondensedQP:
    """One layout of the MPC's QP (see the module docstring).

    Args:
        config: Controller parameters (weights, slack penalties, solver settings).
        ny: Outputs per step (2 per feature point).
        n_arm: Joint rows (0: the layout without the arm).
        D: Velocity-change bounds (6 Nc,), the scale of ``z``.
        y_lo: Lower output bounds over the horizon (ny Np,), px (the QP's, inside the
            nominal ones).
        y_hi: Upper output bounds (ny Np,), px.
        backend: "osqp" or "daqp".
    """

    def __init__(
        self,
        config: ControllerConfig,
        ny: int,
        n_arm: int,
        D: NDArray[np.float64],
        y_lo: NDArray[np.float64],
        y_hi: NDArray[np.float64],
        backend: str,
    ) -> None:
        c = config
        self.config = c
        Np, Nc = c.Np, c.Nc
        self.Nc = Nc
        self.backend = backend
        self._D = D
        self._w = float(c.output_weight)
        self._y_lo, self._y_hi = y_lo, y_hi
        nu = 6 * Nc
        nz = nu + 1
        nyp = ny * Np
        self.nu, self.nz, self.nyp = nu, nz, nyp
        r3 = nyp
        r4 = r3 + nu
        r5 = r4 + 6 * (Nc - 1)
        self.n_arm = n_arm
        rs = r5 + n_arm
        m = rs + 1
        self.r3, self.r4, self.r5, self.rs, self.m = r3, r4, r5, rs, m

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
        self.A = A
        csc = spa.csc_matrix(mask.astype(float))
        csc.sort_indices()
        self._a_rows = csc.indices.copy()
        self._a_cols = np.repeat(np.arange(nz), np.diff(csc.indptr))
        self._a_flat = self._a_rows * nz + self._a_cols  # A[rows, cols] == A.flat[flat]
        self._a_ind = (csc.indices.copy(), csc.indptr.copy())

        pmask = np.triu(np.ones((nz, nz), dtype=bool))
        pmask[:nu, nu] = False
        pcsc = spa.csc_matrix(pmask.astype(float))
        pcsc.sort_indices()
        self._p_rows = pcsc.indices.copy()
        self._p_cols = np.repeat(np.arange(nz), np.diff(pcsc.indptr))
        self._p_flat = self._p_rows * nz + self._p_cols
        self._p_ind = (pcsc.indices.copy(), pcsc.indptr.copy())
        self.P = np.zeros((nz, nz))
        self.P[nu, nu] = 2.0 * c.slack_quadratic

        self.q = np.zeros(nz)
        self.q[nu] = c.slack_weight
        self.l = np.full(m, -QP_INF)
        self.u = np.full(m, QP_INF)
        self.l[r3:r4] = -1.0
        self.u[r3:r4] = 1.0
        self.l[rs] = 0.0
        self._zlo = -np.ones(nu)
        self._zhi = np.ones(nu)
        self._reach_margin = 1.0e-6  # px
        self._solver: osqp.OSQP | None = None
        self._ext: Any = None

    def fill(
        self,
        G: NDArray[np.float64],
        Y0: NDArray[np.float64],
        ref: NDArray[np.float64],
        alpha: float,
        box: tuple[NDArray[np.float64], NDArray[np.float64]],
        arm_rows: tuple[NDArray[np.float64], ...] | None = None,
    ) -> NDArray[np.float64]:
        """Write one step's QP data into the dense arrays; returns ``Phi D`` (ny Np, nu).

        Args:
            G: Step responses (Np, ny, 6), px per unit twist held.
            Y0: Free response (Np, ny), px.
            ref: Reference over the horizon (Np, ny), px.
            alpha: Input weight.
            box: The twist bounds of block 0 as velocity changes in ``z`` units (6,) x 2.
            arm_rows: ``(A, lo, hi)`` joint rows on ``z``, or None (layout without them).
        """
        nu, nyp = self.nu, self.nyp
        Phis = stack_phi(G, self.Nc) * self._D  # (ny Np, nu)
        e0 = (Y0 - ref).reshape(-1)  # (ny Np,)
        w = self._w
        H = Phis.T @ Phis
        H *= 2.0 * w
        H.flat[:: nu + 1] += (2.0 * alpha * alpha) * self._D * self._D  # the diagonal
        self.P[:nu, :nu] = H
        self.q[:nu] = (2.0 * w) * (Phis.T @ e0)
        self.A[:nyp, :nu] = Phis
        # Velocity bounds in z units: block 0 meets the velocity-change box directly.
        vlo, vhi = box
        zlo = self._zlo
        zhi = self._zhi
        np.maximum(-1.0, vlo, out=zlo[:6])
        np.minimum(1.0, vhi, out=zhi[:6])
        r3 = self.r3
        self.l[r3 : r3 + nu] = zlo
        self.u[r3 : r3 + nu] = zhi
        if self.Nc > 1:
            r4 = self.r4
            self.l[r4 : self.r5] = np.tile(vlo, self.Nc - 1)
            self.u[r4 : self.r5] = np.tile(vhi, self.Nc - 1)
        # Reachable range of every output row over the z box; unreachable bounds drop.
        a = Phis * zlo
        b = Phis * zhi
        reach_lo = add_reduce(np.minimum(a, b), axis=1)  # a.sum(axis=1) without its wrapper
        reach_hi = add_reduce(np.maximum(a, b), axis=1)
        y0 = Y0.reshape(-1)
        lo = self._y_lo - y0
        hi = self._y_hi - y0
        need_lo = reach_lo <= lo + self._reach_margin
        need_hi = reach_hi >= hi - self._reach_margin
        if arm_rows is not None:
            A_arm, lo_arm, hi_arm = arm_rows
            self.A[self.r5 : self.rs, :nu] = A_arm
            self.l[self.r5 : self.rs] = lo_arm
            self.u[self.r5 : self.rs] = hi_arm
        self.u[self.rs] = QP_INF  # slack uncapped unless a step needs it
        self.l[:nyp] = np.where(need_lo, lo, -QP_INF)
        self.u[:nyp] = np.where(need_hi, hi, QP_INF)
        # slack sign: +1 softens the lower bound, -1 the upper one
        self.A[:nyp, nu] = np.where(need_hi & ~need_lo, -1.0, 1.0)
        return Phis

    def setup(self) -> None:
        """Build the solver on the data filled so far (OSQP factorizes its pattern once)."""
        if self.backend == "daqp":
            return  # DAQP solves the dense arrays from scratch every step
        c = self.config
        nz, m = self.nz, self.m
        P0 = spa.csc_matrix((self.P[self._p_rows, self._p_cols], *self._p_ind), shape=(nz, nz))
        A0 = spa.csc_matrix((self.A[self._a_rows, self._a_cols], *self._a_ind), shape=(m, nz))
        self._solver = osqp.OSQP()
        self._solver.setup(
            P0,
            self.q,
            A0,
            self.l,
            self.u,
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
        self._ext = _osqp_ext(self._solver)

    def restart(self) -> None:
        """Initial step size and a zero warm start (OSQP), so a run does not depend on the last."""
        if self._solver is None:
            return
        self._solver.update_settings(rho=_RHO0)
        self._solver.warm_start(x=np.zeros(self.nz), y=np.zeros(self.m))

    def cap_slack(self, cap_px: float) -> None:
        """Bound the slack from above (px) and pass the new bound to the solver."""
        self.u[self.rs] = cap_px
        if self._ext is not None:
            self._ext.update_data_vec(q=None, l=None, u=np.minimum(self.u, _OSQP_INF))
        elif self._solver is not None:
            self._solver.update(u=self.u)

    def warm_start(self, x: NDArray[np.float64]) -> None:
        """Start the next solve from ``x`` (OSQP; DAQP always starts from scratch)."""
        if self._solver is not None:
            self._solver.warm_start(x=x)

    def solve(self, *, update: bool = True) -> QPResult:
        """Solve the current data; ``update``: pass the whole data to the solver first (after
        :meth:`fill`)."""
        if self.backend == "daqp":
            x, _, flag, info = daqp.solve(self.P, self.q, self.A, self.u, self.l)
            x = np.asarray(x, dtype=float)
            ok = flag in _DAQP_OK and bool(np.isfinite(x).all())
            status = _DAQP_STATUS.get(int(flag), f"exit flag {flag}")
            return QPResult(x, ok, status, int(info["iterations"]))
        solver = self._solver
        if solver is None:
            raise RuntimeError("CondensedQP.setup() must run before solve()")
        ext = self._ext
        if ext is None:
            return self._solve_osqp(solver, update)
        if update:
            # as OSQP.update(q=, l=, u=, Px=, Ax=) does, without its bookkeeping for
            # derivatives (the same data reach the same solver)
            ext.update_data_vec(
                q=self.q, l=np.maximum(self.l, -_OSQP_INF), u=np.minimum(self.u, _OSQP_INF)
            )
            ext.update_data_mat(
                P_x=self.P.take(self._p_flat), P_i=None, A_x=self.A.take(self._a_flat), A_i=None
            )
        ext.solve()
        info = ext.info
        raise_if_interrupted(ext)  # a Ctrl-C that OSQP caught during the solve
        x = np.asarray(ext.solution.x, dtype=float)
        ok = info.status_val in _OSQP_OK and bool(np.isfinite(x).all())
        return QPResult(x, ok, info.status, int(info.iter))

    def _solve_osqp(self, solver: osqp.OSQP, update: bool) -> QPResult:
        """:meth:`solve` through OSQP's Python interface."""
        if update:
            solver.update(
                q=self.q,
                l=self.l,
                u=self.u,
                Px=self.P.take(self._p_flat),
                Ax=self.A.take(self._a_flat),
            )
        res = solver.solve(raise_error=False)
        raise_if_interrupted(res)  # a Ctrl-C that OSQP caught during the solve
        x = np.asarray(res.x, dtype=float)
        ok = res.info.status_val in _OSQP_OK and bool(np.isfinite(x).all())
        return QPResult(x, ok, res.info.status, int(res.info.iter))

    def least_violation(self) -> NDArray[np.float64] | None:
        """``[z; eps]`` of least slack (px) that the current constraints admit (LP, HiGHS)."""
        A = self.A
        lo, hi = self.l, self.u
        rows = np.arange(self.rs)  # every row but the slack's own bound
        has_lo = rows[lo[rows] > -QP_INF]
        has_hi = rows[hi[rows] < QP_INF]
        A_ub = np.vstack([-A[has_lo], A[has_hi]])
        b_ub = np.concatenate([-lo[has_lo], hi[has_hi]])
        cost = np.zeros(self.nz)
        cost[self.nu] = 1.0
        bounds = [(None, None)] * self.nu + [(0.0, None)]
        from scipy.optimize import linprog  # rare path: imported when first needed

        res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            return None
        return np.asarray(res.x, dtype=float)


__all__ = ["QP_INF", "CondensedQP", "QPResult"]
