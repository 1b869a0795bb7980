"""Nonlinear MPC of the point features and their depths, on CasADi and IPOPT.

The same problem as :class:`~ibvs_sim.control.mpc.LinearMPC` (cost, constraints,
horizons, slack), with the nonlinear model in place of the successive linearization:

    minimize    q ||Y - Y*||^2 + alpha^2 ||U||^2 + rho1 eps + rho2 eps^2
    subject to  x(k+j+1) = RK4(x(k+j), u(k+j))      (features and depths, j < Np)
                y_min - eps <= Y <= y_max + eps     (output bounds, every predicted step)
                v_min <= u(k+j) <= v_max            (velocity bounds)
                -a Ts <= du(k+j) <= a Ts            (velocity-change bounds)
                eps >= 0

The state of each point is ``(u, v, Z)`` (px, px, m) with ``pdot = L_p(p, Z) u`` and
``Zdot = L_Z(p, Z) u`` (see :mod:`ibvs_sim.core.model`): the depths are always propagated.
Each period of Ts is integrated by explicit RK4 in ``substeps`` steps, with the twist
``u(k+j) = u(k-1) + du(k) + ... + du(k+min(j, Nc-1))`` held over the period. The decision
variables are ``z = du / (a Ts)`` (dimensionless, in [-1, 1], as in the linear MPC) and
the slack ``eps`` (px); the output bounds sit the same 0.1 px inside the nominal ones.

With feed-forward on, the horizon starts from the estimated current features and adds
the estimated target-induced feature velocity to the pixel rates, ``pdot = L_p u + d``
(constant over the horizon; the depths keep their camera-only rate).

The slack's linear penalty is exact only while it exceeds the sum of the bound
multipliers; so, as in the linear MPC, a solution with a positive slack triggers a
second NLP that finds the least slack any admissible command achieves, and the problem
is solved again with the slack capped 0.03 px above it.

The input weight comes from the same fuzzy schedule as FAMPC (``alpha="fuzzy"``, with
``S(k)`` from the nonlinear free response under ``u(k-1)``), or is fixed at
``alpha_low`` / ``alpha_high`` of the configuration.

The NLP (single shooting, exact Hessian) is built once: symbolic expressions, their
derivatives and the IPOPT instance. Each step passes the measured state, ``u(k-1)``, the
reference and ``alpha`` as parameters and warm starts IPOPT from the previous solution
and its multipliers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.alpha_policy import AlphaPolicy, FixedAlpha
from ibvs_sim.control.arm import joint_rows, n_joint_rows
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.fampc import FuzzyAlpha
from ibvs_sim.control.interrupts import signals_after_solve
from ibvs_sim.control.predictive import (
    OUTPUT_MARGIN_PX,
    SLACK_CAP_PX,
    FreeResponse,
    PredictiveController,
    Solution,
)
from ibvs_sim.control.step_input import StepInput
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.extras import optional_module

ca = optional_module("casadi", "nmpc", "the nmpc controller")

#: Sources of the input weight.
NMPC_ALPHAS = ("fuzzy", "low", "high")
_INF = math.inf
_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class NMPCOptions:
    """Options of the nonlinear MPC only (everything shared is in ``ControllerConfig``).

    Attributes:
        alpha: Input weight: "fuzzy" (the FAMPC schedule), "low" (``alpha_low``) or
            "high" (``alpha_high``).
        substeps: RK4 steps per control period.
        tol: IPOPT's convergence tolerance ``tol``.
        max_iter: Iteration limit; beyond it the step falls back.
        warm_start: Start each solve from the previous solution (and multipliers).
    """

    alpha: str = "fuzzy"
    substeps: int = 1
    tol: float = 1.0e-8
    max_iter: int = 100
    warm_start: bool = True

    def __post_init__(self) -> None:
        if self.alpha not in NMPC_ALPHAS:
            raise ConfigError(f"NMPCOptions.alpha={self.alpha!r}; allowed: {NMPC_ALPHAS}")
        for name in ("substeps", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ConfigError(f"NMPCOptions.{name}={v!r} must be an integer >= 1")
        if not (math.isfinite(self.tol) and self.tol > 0):
            raise ConfigError(f"NMPCOptions.tol={self.tol!r} must be a positive number")
        if not isinstance(self.warm_start, bool):
            raise ConfigError(f"NMPCOptions.warm_start={self.warm_start!r} must be a bool")


def point_rates(x: ca.SX, u: ca.SX, k: Intrinsics, n: int) -> ca.SX:
    """Rates (3N,) of the state ``x = [u1, v1, Z1, ..., uN, vN, ZN]`` under twist ``u`` (6,).

    Pixel rows of :func:`ibvs_sim.core.model.interaction_matrix` and the depth rate
    ``Zdot = -vz + Z (x wy - y wx)`` with normalized ``x = ub / fx``, ``y = vb / fy``.
    """
    fx, fy = k.fx, k.fy
    vx, vy, vz, wx, wy, wz = (u[i] for i in range(6))
    out = []
    for i in range(n):
        ub = x[3 * i] - k.cx
        vb = x[3 * i + 1] - k.cy
        Z = x[3 * i + 2]
        iz = 1.0 / Z
        du = -fx * iz * vx + ub * iz * vz + ub * vb / fy * wx - (fx + ub * ub / fx) * wy
        du += fx / fy * vb * wz
        dv = -fy * iz * vy + vb * iz * vz + (fy + vb * vb / fy) * wx - ub * vb / fx * wy
        dv -= fy / fx * ub * wz
        dZ = -vz + Z * (ub / fx * wy - vb / fy * wx)
        out += [du, dv, dZ]
    return ca.vertcat(*out)


def rk4_period(
    x: ca.SX,
    u: ca.SX,
    k: Intrinsics,
    n: int,
    Ts: float,
    substeps: int,
    extra: ca.SX | None = None,
) -> ca.SX:
    """State after one period ``Ts`` with the twist held, by ``substeps`` RK4 steps.

    ``extra`` (3N,) is a constant rate added to the state's (the target-induced motion).
    """
    h = Ts / substeps

    def rates(y: ca.SX) -> ca.SX:
        r = point_rates(y, u, k, n)
        return r if extra is None else r + extra

    for _ in range(substeps):
        k1 = rates(x)
        k2 = rates(x + 0.5 * h * k1)
        k3 = rates(x + 0.5 * h * k2)
        k4 = rates(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


class NonlinearMPC(PredictiveController):
    """NMPC with the nonlinear feature and depth dynamics (see the module docstring).

    Args:
        config: Controller parameters (horizons, bounds, weights, fuzzy sets).
        intrinsics: Camera intrinsics.
        options: NMPC-only options (defaults when None).
        n_points: Number of feature points.
    """

    name = "nmpc"

    def __init__(
        self,
        config: ControllerConfig,
        intrinsics: Intrinsics,
        options: NMPCOptions | None = None,
        *,
        n_points: int = 4,
    ) -> None:
        super().__init__(config, intrinsics, n_points)
        self.options = NMPCOptions() if options is None else options
        if not isinstance(self.options, NMPCOptions):
            raise ConfigError(f"options must be NMPCOptions, got {type(options).__name__}")
        c = config
        self.Np, self.Nc = c.Np, c.Nc
        self._ny = 2 * self.n_points
        self.alpha_policy: AlphaPolicy
        if self.options.alpha == "fuzzy":
            self.alpha_policy = FuzzyAlpha(c)
        else:
            a = c.alpha_low if self.options.alpha == "low" else c.alpha_high
            self.alpha_policy = FixedAlpha(a, c.Ts)
        self._D = np.tile(self._du_max, self.Nc)  # (6 Nc,) scale of z
        lo, hi = c.output_bounds(self.n_points)
        self._y_lo = np.tile(lo + OUTPUT_MARGIN_PX, self.Np)  # (ny Np,)
        self._y_hi = np.tile(hi - OUTPUT_MARGIN_PX, self.Np)
        self._n_clearance = 0
        self._build(6)
        self.reset()

    # problem construction -----------------------------------------------------------

    def _horizon(self, x0: ca.SX, up: ca.SX, z: ca.SX, d: ca.SX) -> ca.SX:
        """Stacked outputs ``y(k+1) .. y(k+Np)`` (ny Np,) for the scaled changes ``z``,
        with the target-induced feature velocity ``d`` (ny,) px/s added each period."""
        c, n, o = self.config, self.n_points, self.options
        D = ca.DM(self._du_max)
        # d on the pixel entries of the state (the depths keep their camera-only rate)
        dx = ca.vertcat(*[e for i in range(n) for e in (d[2 * i], d[2 * i + 1], 0.0)])
        x, u, ys = x0, up, []
        for j in range(self.Np):
            if j < self.Nc:
                u = u + D * z[6 * j : 6 * (j + 1)]
            x = rk4_period(x, u, self.intrinsics, n, c.Ts, o.substeps, dx)
            ys.append(ca.vertcat(*[x[3 * i + r] for i in range(n) for r in (0, 1)]))
        return ca.vertcat(*ys)

    def _build(self, n_joints: int, clearance_rows: int = 0) -> None:
        """Build the NLP (symbolic expressions, derivatives, IPOPT) with the joint rows of
        an ``n_joints`` arm and ``clearance_rows`` clearance dampers (rebuilt when an arm
        of another joint count arrives, and with the dampers the first time a link comes
        near the table; they then stay, as zero rows while no link is near)."""
        c, o, n = self.config, self.options, self.n_points
        self._n_joints = n_joints
        self._n_clearance = clearance_rows
        ny, Np, Nc = self._ny, self.Np, self.Nc
        nu = 6 * Nc
        self._nu, self._nw = nu, nu + 1
        x0 = ca.SX.sym("x0", 3 * n)
        up = ca.SX.sym("up", 6)
        ref = ca.SX.sym("ref", ny * Np)
        alpha = ca.SX.sym("alpha")
        d = ca.SX.sym("d", ny)  # target-induced feature velocity (px/s), zero without
        # joint-limit rows on z (ibvs_sim.control.arm), zero and loose without an arm
        self._n_arm = n_joint_rows(n_joints, Nc, clearance_rows)
        A_arm = ca.SX.sym("A_arm", self._n_arm, nu)
        w = ca.SX.sym("w", nu + 1)
        z, eps = w[:nu], w[nu]
        Y = self._horizon(x0, up, z, d)
        U = ca.DM(self._D) * z
        e = Y - ref
        J = c.output_weight * ca.dot(e, e) + alpha**2 * ca.dot(U, U)
        J += c.slack_weight * eps + c.slack_quadratic * eps**2
        g = [Y + eps, Y - eps]
        # velocity bounds of u(k+1) .. u(k+Nc-1): u(k) is bounded through z's box
        for j in range(1, Nc):
            g.append(ca.DM(self._du_max) * sum(z[6 * i : 6 * (i + 1)] for i in range(j + 1)))
        g.append(ca.mtimes(A_arm, z))
        P = ca.vertcat(x0, up, ref, alpha, ca.vec(A_arm), d)
        nlp = {"x": w, "p": P, "f": J, "g": ca.vertcat(*g)}
        self._ng = 2 * ny * Np + 6 * (Nc - 1) + self._n_arm
        self._r_arm = self._ng - self._n_arm
        opts = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": o.tol,
            "ipopt.max_iter": int(o.max_iter),
        }
        if o.warm_start:
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-6,
                    "ipopt.warm_start_mult_bound_push": 1e-6,
                    "ipopt.mu_init": 1e-3,
                }
            )
        self._solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        # least slack the constraints admit (a tiny term on z makes the optimum unique)
        slack_nlp = {**nlp, "f": eps + 1e-8 * ca.dot(z, z)}
        cold = {k: v for k, v in opts.items() if "warm_start" not in k and "mu_init" not in k}
        self._slack_solver = ca.nlpsol("nmpc_slack", "ipopt", slack_nlp, cold)
        # the free response (du = 0) for S(k), the prediction under a given z, the cost
        self._predict = ca.Function("predict", [x0, up, z, d], [Y])
        J_track = c.output_weight * ca.dot(e, e) + alpha**2 * ca.dot(U, U)
        self._cost = ca.Function("cost", [x0, up, ref, alpha, z, d], [J_track])
        # constant bounds of g
        lbg = np.full(self._ng, -_INF)
        ubg = np.full(self._ng, _INF)
        lbg[: ny * Np] = self._y_lo
        ubg[ny * Np : 2 * ny * Np] = self._y_hi
        self._lbg, self._ubg = lbg, ubg
        self._lbx = np.concatenate([-np.ones(nu), [0.0]])
        self._ubx = np.concatenate([np.ones(nu), [_INF]])

    # Controller API -----------------------------------------------------------------

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Set the previous command (zero by default); forget the weight's memory and the
        warm start."""
        self._u_prev = self._initial_command(u_prev)
        self.alpha_policy.reset()
        self._reset_feedforward()
        self._d = np.zeros(self._ny)
        self._w0 = np.zeros(self._nw)
        self._lam_x0 = np.zeros(self._nw)
        self._lam_g0 = np.zeros(self._ng)
        self._warm = False

    @staticmethod
    def _call(solver: ca.Function, args: dict) -> tuple[dict, str, int, bool]:
        """Run an IPOPT instance: solution, status text, iterations, success."""
        with signals_after_solve():
            sol = solver(**args)
        st = solver.stats()
        status = str(st.get("return_status", ""))
        ok = bool(st.get("success", False)) or status in _IPOPT_OK
        ok = ok and bool(np.isfinite(np.asarray(sol["x"])).all())
        return sol, status, int(st.get("iter_count", 0)), ok

    def _state(self, p: NDArray[np.float64], Z: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.column_stack([p, Z]).reshape(-1)

    def predict(
        self,
        features: ArrayLike,
        depths: ArrayLike,
        u_prev: ArrayLike,
        du: ArrayLike,
        target_velocity: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Nonlinear prediction (Np, 2N), px, of the features under the changes ``du``.

        Args:
            features: Current features (N, 2), px.
            depths: Current depths (N,), m.
            u_prev: Previous twist (6,).
            du: Velocity changes (Nc, 6) (or (6,) when Nc = 1), m/s and rad/s.
            target_velocity: Target-induced feature velocity (N, 2), px/s (zero if None).
        """
        p = np.asarray(features, dtype=float).reshape(self.n_points, 2)
        Z = np.asarray(depths, dtype=float).reshape(self.n_points)
        z = np.asarray(du, dtype=float).reshape(-1) / self._D
        d = self._velocity(target_velocity)
        Y = self._predict(self._state(p, Z), np.asarray(u_prev, dtype=float), z, d)
        return np.asarray(Y).reshape(self.Np, self._ny)

    def objective(
        self,
        features: ArrayLike,
        depths: ArrayLike,
        u_prev: ArrayLike,
        twist: ArrayLike,
        desired: ArrayLike,
        alpha: float,
    ) -> float:
        """Cost ``q ||Y - Y*||^2 + alpha^2 ||U||^2`` of a command under the nonlinear model.

        The command ``twist`` (6,) is ``u(k)``; later changes are zero (the whole ``U``
        when Nc = 1). Used to compare another controller's command with this optimum.
        """
        p, Z, ref, usable = self._parse(features, depths, desired, self.Np)
        if not usable:
            raise ConfigError("objective() needs finite features and positive depths")
        z = np.zeros(self._nu)
        up = np.asarray(u_prev, dtype=float).reshape(6)
        z[:6] = (np.asarray(twist, dtype=float).reshape(6) - up) / self._du_max
        r = np.ascontiguousarray(ref).reshape(-1)
        return float(self._cost(self._state(p, Z), up, r, float(alpha), z, np.zeros(self._ny)))

    def _velocity(self, d: ArrayLike | None) -> NDArray[np.float64]:
        """Target-induced feature velocity as the NLP parameter (2N,), zero for None."""
        if d is None:
            return np.zeros(self._ny)
        v = np.asarray(d, dtype=float).reshape(-1)
        if v.shape != (self._ny,) or not np.isfinite(v).all():
            raise ConfigError(f"target_velocity must be {self._ny} finite numbers (px/s)")
        return v

    def _forget_solver(self) -> None:
        self._warm = False

    # the steps of PredictiveController.step ------------------------------------------

    def _free_response(
        self, p: NDArray[np.float64], Z: NDArray[np.float64], d: NDArray[np.float64] | None
    ) -> FreeResponse:
        x0 = self._state(p, Z)
        self._d = self._velocity(d)
        Y0 = np.asarray(self._predict(x0, self._u_prev, np.zeros(self._nu), self._d))
        return FreeResponse(Y0.reshape(self.Np, self._ny), x0)

    def _solve(self, free: FreeResponse, s: StepInput, alpha: float) -> Solution:
        ref, arm = s.ref, s.arm
        near = 0 if arm is None or arm.clearance_rates is None else len(arm.clearances)
        if arm is not None and arm.n_joints != self._n_joints:
            self._build(arm.n_joints, near)
            self._warm = False
        elif near > self._n_clearance:
            self._build(self._n_joints, near)
            self._warm = False
        x0, up, d = free.data, self._u_prev, self._d
        lbg, ubg = self._lbg.copy(), self._ubg.copy()
        A_arm = np.zeros((self._n_arm, self._nu))
        if arm is not None:
            rows = joint_rows(
                arm, up, self._du_max, self.config.Ts, self.Nc, twist_max=self._twist_max
            )
            k = rows[0].shape[0]  # without a link near: the clearance rows stay zero, loose
            A_arm[:k], lbg[self._r_arm : self._r_arm + k], ubg[self._r_arm : self._r_arm + k] = rows
        par = np.concatenate(
            [
                x0,
                up,
                np.ascontiguousarray(ref).reshape(-1),
                [alpha],
                A_arm.reshape(-1, order="F"),
                d,
            ]
        )
        nu = self._nu
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[:6] = np.maximum(-1.0, (-self._twist_max - up) / self._du_max)
        ubx[:6] = np.minimum(1.0, (self._twist_max - up) / self._du_max)
        if self.Nc > 1:
            r = 2 * self._ny * self.Np
            lbg[r : self._r_arm] = np.tile(-self._twist_max - up, self.Nc - 1)
            ubg[r : self._r_arm] = np.tile(self._twist_max - up, self.Nc - 1)
        w0 = np.clip(self._w0, lbx, ubx) if self._warm else np.zeros(self._nw)
        args = {"x0": w0, "p": par, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if self._warm:
            args["lam_x0"] = self._lam_x0
            args["lam_g0"] = self._lam_g0
        sol, status, iters, solved = self._call(self._solver, args)
        if not solved:
            self._warm = False
            return Solution(None, status or "solver failed", iters)
        w = np.asarray(sol["x"]).reshape(-1)
        if w[nu] > OUTPUT_MARGIN_PX:
            # The penalty may have been too weak: find the least slack any admissible
            # command achieves and solve again with the slack capped just above it.
            args_s = {k: v for k, v in args.items() if k not in ("lam_x0", "lam_g0")}
            sol_s, _, it_s, ok_s = self._call(self._slack_solver, args_s)
            iters += it_s
            if ok_s:
                ubx_c = ubx.copy()
                ubx_c[nu] = float(np.asarray(sol_s["x"])[nu, 0]) + SLACK_CAP_PX
                capped = {**args, "ubx": ubx_c, "x0": np.clip(w, lbx, ubx_c)}
                sol_c, st_c, it_c, ok_c = self._call(self._solver, capped)
                iters += it_c
                if ok_c:
                    sol, status = sol_c, st_c
                else:
                    sol, status = sol_s, "least-slack NLP"
                w = np.asarray(sol["x"]).reshape(-1)
        if self.options.warm_start:
            # shift: du(k+1..) starts from du(k+1..) of this solution, the last block repeated
            self._w0 = w.copy()
            if self.Nc > 1:
                self._w0[: nu - 6] = w[6:nu]
            self._lam_x0 = np.asarray(sol["lam_x"]).reshape(-1)
            self._lam_g0 = np.asarray(sol["lam_g"]).reshape(-1)
            self._warm = True
        return Solution(w, status, iters)

    def _predicted(
        self, free: FreeResponse, u_cmd: NDArray[np.float64], x: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        up = self._u_prev
        z = x[: self._nu].copy()
        z[:6] = (u_cmd - up) / self._du_max
        return np.asarray(self._predict(free.data, up, z, self._d)).reshape(self.Np, self._ny)

    def _fallback_prediction(
        self, free: FreeResponse
    ) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
        up = self._u_prev.copy()
        x0 = free.data

        def predict(u: NDArray[np.float64]) -> NDArray[np.float64]:
            z = np.zeros(self._nu)
            z[:6] = (u - up) / self._du_max
            return np.asarray(self._predict(x0, up, z, self._d)).reshape(self.Np, self._ny)

        return predict


__all__ = ["NMPC_ALPHAS", "NMPCOptions", "NonlinearMPC", "point_rates"]
