"""Linear MPC of the feature dynamics as a condensed QP (Eq. 15-17, 23) on OSQP or DAQP.

At each step, with ``Y`` the stacked predictions and ``U`` the stacked velocity changes:

    minimize    q ||Y - Y*||^2 + alpha^2 ||U||^2 + rho1 eps + rho2 eps^2
    subject to  Y = Y0 + Phi U                      (prediction, Eq. 14)
                y_min - eps <= Y <= y_max + eps     (output bounds, every predicted step)
                v_min <= u(k+j) <= v_max            (velocity bounds)
                -a Ts <= du(k+j) <= a Ts            (velocity-change bounds)
                joint speed and acceleration bounds (with an arm: ibvs_sim.control.arm)
                eps >= 0

With feed-forward on (:meth:`~ibvs_sim.control.base.Controller.enable_feedforward`),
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
The problem is set up once per layout (:class:`~ibvs_sim.control.condensed_qp.CondensedQP`:
without the arm's joint rows, and with those of an arm); every step updates ``P``, ``q``,
``A``, ``l``, ``u`` with the same sparsity and warm starts OSQP (DAQP, the default from
``Nc = 2``, solves each step from scratch; ``controller.qp_solver``).

One row per predicted output carries its bounds. Over the box of ``z`` the row can only
reach ``[min, max]`` of ``Phi_i D z``; a bound it cannot reach is redundant and is set to
infinity (the row becomes loose when both are), which changes no solution but spares
OSQP hundreds of iterations on inactive rows. The slack enters each row with the sign
that softens its reachable bound. Only when a row can reach both bounds (the reachable
set spans the whole window; not possible with the default bounds) is its second bound
tightened by ``eps`` instead: still exact while the hard problem is feasible (``eps = 0``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.alpha_policy import AlphaPolicy, FixedAlpha
from ibvs_sim.control.arm import ArmState, joint_rows, n_joint_rows, unit_rows
from ibvs_sim.control.condensed_qp import QP_INF, CondensedQP
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.prediction import HorizonPredictor
from ibvs_sim.control.predictive import (
    OUTPUT_MARGIN_PX,
    SLACK_CAP_PX,
    FreeResponse,
    PredictiveController,
    Solution,
)
from ibvs_sim.control.step_input import StepInput
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.small_linalg import any_true


class LinearMPC(PredictiveController):
    """Successively linearized MPC with a fixed or scheduled input weight.

    Each step linearizes at ``(p(k), u(k-1))``, predicts over the horizon, evaluates
    ``S(k)`` of Eq. 22 on the free response (the prediction with ``u(k-1)`` held, known
    before the QP is solved), asks the policy for ``alpha``, solves the QP and applies
    ``u(k) = u(k-1) + du*`` (first block), clipped into the bounds to remove the solver's
    tolerance (the correction is reported as ``clip``); the sequence is
    :class:`~ibvs_sim.control.predictive.PredictiveController`'s.

    Args:
        config: Controller parameters.
        intrinsics: Camera intrinsics.
        alpha_policy: Source of ``alpha`` each step.
        name: Name reported by the controller.
        n_points: Number of feature points.
    """

    name = "mpc"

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
        self._y_lo = np.tile(lo + OUTPUT_MARGIN_PX, self.Np)  # (ny Np,)
        self._y_hi = np.tile(hi - OUTPUT_MARGIN_PX, self.Np)
        self._D = np.tile(self._du_max, self.Nc)  # (6 Nc,) scale of z
        self._backend = c.qp_backend
        # One QP per layout, of the same variables: without the arm's joint rows (the
        # free-flying camera, and an arm far from its limits, so that loose joint rows
        # cost the solver nothing) and with those of an arm of n joints, built when such
        # an arm first needs them (a 6-joint arm's at once).
        self._qps: dict[tuple[int, int], CondensedQP] = {}
        for n_joints in (0, 6):
            self._qp_for(n_joints)
        # the z box of one step as centre and half-widths (later blocks: [-1, 1])
        self._box_centre = np.zeros(6 * self.Nc)
        self._box_half = np.ones(6 * self.Nc)
        self._Phis: NDArray[np.float64] | None = None
        self.reset()

    # QP layouts --------------------------------------------------------------------

    def _qp_for(self, n_joints: int, clearance_rows: int = 0) -> CondensedQP:
        """The QP without joint rows (0) or with those of an ``n_joints`` arm (and
        ``clearance_rows`` clearance dampers)."""
        key = (n_joints, clearance_rows)
        qp = self._qps.get(key)
        if qp is None:
            n_arm = n_joint_rows(n_joints, self.Nc, clearance_rows) if n_joints else 0
            qp = CondensedQP(
                self.config, self._ny, n_arm, self._D, self._y_lo, self._y_hi, self._backend
            )
            self._nominal_fill(qp)
            qp.setup()
            self._qps[key] = qp
        return qp

    def _nominal_fill(self, qp: CondensedQP) -> None:
        """Fill a new QP at a nominal operating point (the factorization pattern is what
        matters)."""
        c = self.config
        side = 60.0
        cx, cy = self.intrinsics.cx, self.intrinsics.cy
        base = np.array([[side, side], [side, -side], [-side, -side], [-side, side]])
        reps = -(-self.n_points // 4)
        p_nom = np.tile(base, (reps, 1))[: self.n_points] + np.array([cx, cy])
        z_nom = np.full(self.n_points, self.intrinsics.fx * 0.1 / (2 * side))
        G, Y0 = self.predictor.predict(p_nom, z_nom, np.zeros(6))
        qp.fill(
            G,
            Y0,
            np.broadcast_to(p_nom.reshape(1, -1), Y0.shape),
            0.5 * (c.alpha_low + c.alpha_high),
            self._velocity_box(),
        )

    def _velocity_box(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """This step's twist bounds as velocity changes in z units (6,) x 2 (unclipped to
        the velocity-change box, which block 0 meets as well)."""
        up = self._u_prev
        return (-self._twist_max - up) / self._du_max, (self._twist_max - up) / self._du_max

    def _arm_rows(
        self,
        arm: ArmState | None,
        box: tuple[NDArray[np.float64], NDArray[np.float64]],
    ) -> tuple[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None, int]:
        """The joint-limit rows with the bounds the z box can reach, or None if none can
        (``box``: :meth:`_velocity_box`), and how many of them are clearance dampers."""
        if arm is None:
            return None, 0
        up = self._u_prev
        # rows of unit norm only when one can bind (the test does not depend on the norm)
        A, lo, hi = joint_rows(
            arm, up, self._du_max, self.config.Ts, self.Nc, unit=False, twist_max=self._twist_max
        )
        # the z box of this step (as in CondensedQP.fill): a bound it cannot reach is
        # dropped; over a box of centre c and half-widths r a row reaches A c -/+ |A| r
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
        k = A.shape[0] - n_joint_rows(arm.n_joints, self.Nc)  # clearance dampers, last
        if k and not (need_lo[-k:].any() or need_hi[-k:].any()):
            # none can bind this step: the layout without them (as far from the table)
            A, lo, hi, need_lo, need_hi = A[:-k], lo[:-k], hi[:-k], need_lo[:-k], need_hi[:-k]
            k = 0
        if not (any_true(need_lo) or any_true(need_hi)):
            return None, 0
        A, lo, hi = unit_rows(A, lo, hi)
        return (A, np.where(need_lo, lo, -QP_INF), np.where(need_hi, hi, QP_INF)), k

    # Controller API ----------------------------------------------------------------

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Set the previous command (zero by default); clear the weight's memory and warm start."""
        self._u_prev = self._initial_command(u_prev)
        self.alpha_policy.reset()
        self._reset_feedforward()
        self._forget_solver()

    def _forget_solver(self) -> None:
        """Initial step size and a zero warm start of every layout's solver, so a run does
        not depend on the last one."""
        for qp in self._qps.values():
            qp.restart()

    # the steps of PredictiveController.step ------------------------------------------

    def _free_response(
        self, p: NDArray[np.float64], Z: NDArray[np.float64], d: NDArray[np.float64] | None
    ) -> FreeResponse:
        G, Y0 = self.predictor.predict(p, Z, self._u_prev)  # (Np, ny, 6), (Np, ny)
        Y0 = self._with_target_motion(Y0, d)  # the target's estimated image motion
        return FreeResponse(Y0, G)

    def _solve(self, free: FreeResponse, s: StepInput, alpha: float) -> Solution:
        ref, arm = s.ref, s.arm
        box = self._velocity_box()
        arm_rows, k = self._arm_rows(arm, box)
        qp = self._qp_for(0 if arm_rows is None else arm.n_joints, k)  # type: ignore[union-attr]
        self._Phis = qp.fill(free.data, free.Y0, ref, alpha, box, arm_rows)
        res = qp.solve()
        iterations = res.iterations
        nu = qp.nu
        z, status = res.x, res.status
        if not res.ok or z[nu] > OUTPUT_MARGIN_PX:
            # Either the penalty was too weak for this state or the solver stalled (nearly
            # degenerate geometry). Cap the slack at the least violation any admissible
            # command achieves and solve again: lexicographic soft bounds.
            lp = qp.least_violation()
            if lp is None:
                self._forget_solver()
                return Solution(None, status, iterations)
            qp.cap_slack(lp[nu] + SLACK_CAP_PX)
            if not res.ok:
                self._forget_solver()
                qp.warm_start(lp)
            res2 = qp.solve(update=False)
            iterations += res2.iterations
            if res2.ok:
                z, status = res2.x, res2.status
            else:
                # thin feasible sets can stall ADMM: the LP's command is admissible too
                self._forget_solver()
                z, status = lp, f"least-violation LP ({res2.status})"
        return Solution(z, status, iterations)

    def _predicted(
        self, free: FreeResponse, u_cmd: NDArray[np.float64], x: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        nu = 6 * self.Nc
        U = self._D * x[:nu]
        U[:6] = u_cmd - self._u_prev
        return free.Y0 + (self._Phis @ (U / self._D)).reshape(self.Np, self._ny)

    def _fallback_prediction(self, free: FreeResponse):
        up = self._u_prev.copy()
        G, Y0 = free.data, free.Y0
        return lambda u: Y0 + G @ (u - up)


__all__ = ["AlphaPolicy", "FixedAlpha", "LinearMPC"]
