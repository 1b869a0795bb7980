"""Every controller parameter in one frozen, validated dataclass.

Units: seconds, metres, radians, pixels. Bounds on the twist are per component, in the
OpenCV camera frame. The defaults are the paper's experiment settings (Ts, horizons,
bounds) plus the weights chosen for this project (see :class:`ControllerConfig`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError

#: Interaction matrices the classic law can use.
IBVS_MATRICES = ("current", "desired", "mean")
#: QP solvers of the linear MPCs (see :mod:`ibvs_sim.control.mpc`).
QP_SOLVERS = ("auto", "osqp", "daqp")
#: Values of :attr:`ControllerConfig.feedforward`.
FEEDFORWARD_SWITCH = ("auto", True, False)
#: Models of the target's image motion (see ibvs_sim.control.target_motion_estimator).
FEEDFORWARD_MODELS = ("velocity", "acceleration")


#: Longest prediction horizon (steps): 8 s at 25 Hz, far beyond a servoing transient; the
#: QP's rows and the NMPC's graph grow with it, and a horizon of 10^5 would build for hours.
MAX_NP = 200
#: Longest control horizon (steps): the dense QP has 6 Nc variables.
MAX_NC = 50
#: Most iterations OSQP may be given.
MAX_OSQP_ITER = 1_000_000


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of every controller (MPC-L, MPC-H, FAMPC, classic IBVS).

    Attributes:
        Ts: Control period (s).
        Np: Prediction horizon (steps), at most :data:`MAX_NP`.
        Nc: Control horizon (steps), ``1 <= Nc <= Np``, at most :data:`MAX_NC`.
        v_max: Linear speed bound per component (m/s).
        w_max: Angular speed bound per component (rad/s).
        a_lin_max: Linear acceleration bound per component (m/s^2); ``|du| <= a Ts``.
        a_ang_max: Angular acceleration bound per component (rad/s^2).
        u_min_px: Lower output bound on every feature's u (px), Eq. 23.
        u_max_px: Upper output bound on u (px).
        v_min_px: Lower output bound on v (px).
        v_max_px: Upper output bound on v (px).
        output_weight: Weight ``q`` of the squared pixel error in the cost (1/px^2); the
            cost is ``q ||Y* - Y||^2 + alpha^2 ||U||^2`` (Eq. 16 with ``Q = q I``), so only
            ``alpha^2 / q`` matters. The image is weakly sensitive to the coupled
            translation-rotation motions (the smallest singular value of ``L`` is about
            1/140 of the largest), and a large ``alpha^2 / q`` all but freezes those
            directions: with ``q = 5`` even ``alpha = 200`` still converges (slowly),
            while ``alpha = 10`` leaves every direction limited by the velocity and
            velocity-change bounds only.
        alpha_low: Fixed input weight of MPC-L (10: as fast as the bounds allow).
        alpha_high: Fixed input weight of MPC-H (200, the top of the range: slow final
            approach, smooth commands).
        alpha_min: Lower end of the fuzzy output universe.
        alpha_max: Upper end of the fuzzy output universe.
        slack_weight: Linear penalty on the output-bound slack (cost per px). It is exact
            while it exceeds the sum of the bound multipliers; where it does not, the
            controller re-solves with the slack capped at its least value (see
            :mod:`ibvs_sim.control.mpc`). Larger values slow OSQP down.
        slack_quadratic: Small quadratic penalty on the slack (cost per px^2).
        slack_tol_px: Slack above this is reported as status "soft" (px).
        osqp_eps_abs: OSQP absolute tolerance.
        osqp_eps_rel: OSQP relative tolerance.
        qp_solver: The linear MPCs' QP solver: "osqp" (ADMM, warm started), "daqp" (a
            dense dual active-set method solved from scratch each step: exact to its
            tolerances, and faster on these small dense QPs), or "auto": OSQP for
            ``Nc = 1`` (the paper's setting and solver), DAQP for ``Nc >= 2``, where ADMM
            can need thousands of iterations on nearly degenerate geometry or stop at its
            limit and leave the command to the least-violation LP. Both solve the same
            QP; their first moves agree to 1e-6 where OSQP converges.
        osqp_polishing: Let OSQP polish each solution (one solve of the KKT system on the
            active set it found): a solution accurate to about machine precision where
            the polish succeeds, for about twice the solve time; off by default.
        osqp_max_iter: OSQP iteration limit; beyond it the least-violation LP supplies
            the command (and the fallback, should that fail too).
        fuzzy_s_centers: Cores of the sets C1, C2, C3 on the normalized ``S`` axis [0, 1]
            (C1 is 1 below the first, C3 is 1 above the last; triangles in between).
            The defaults keep ``alpha`` low until the error is within a few tenths of
            a percent of the largest one seen, so FAMPC moves like MPC-L and holds the
            goal like MPC-H (smooth commands under measurement noise).
        fuzzy_m_centers: Cores of D1, D2, D3 on the normalized ``M`` axis [0, 1].
        fuzzy_s_floor_px: Smallest normalizer of ``S`` (px), so a start at the goal does
            not divide by zero.
        fuzzy_m_time_s: ``M`` is normalized by ``S_ref / fuzzy_m_time_s`` (px/s), i.e. the
            rate that would remove the reference error in this time.
        fuzzy_table_size: Grid points per axis of the precomputed fuzzy table.
        fuzzy_universe_points: Samples of the output universe used for the centroid.
        propagate_depth: Predict the depths over the horizon instead of holding them.
        delay_compensation: Carry the sensor's late features forward to the current step
            through the twists applied since, before predicting (the MPCs and the NMPC;
            see :mod:`ibvs_sim.control.delay_compensator`). Off, they plan from features
            ``sensor.latency_steps`` periods old as if they were current, which with a
            control horizon ``Nc >= 2`` ends in a limit cycle near the goal.
        ibvs_gain: Constant gain ``lambda`` of the classic law (1/s).
        ibvs_adaptive: Use the adaptive gain ``lambda(|e|_inf)`` instead of the constant.
        ibvs_gain_zero: Adaptive gain at zero error ``lambda_0`` (1/s).
        ibvs_gain_inf: Adaptive gain at infinite error ``lambda_inf`` (1/s).
        ibvs_gain_slope: Slope of the adaptive gain at zero error ``lambda_0'`` (1/(s px)).
        ibvs_matrix: Interaction matrix of the classic law: "current", "desired" or "mean".
        ibvs_limit_accel: Also bound the classic law's velocity change by ``a Ts``.
        ibvs_desired_depth_m: Depth of every desired feature for the "desired"/"mean"
            matrices (m); 0.32 m is the depth at which a 0.10 m tag spans the 120 px
            desired square with fx = 383.57 px.
        feedforward: Estimate the target's image motion and feed it forward (every
            controller): True, False, or "auto" (on when the scenario's target moves,
            see :func:`feedforward_enabled`).
        feedforward_model: "velocity" (constant velocity) or "acceleration" (constant
            acceleration) model of the target-induced feature motion.
        feedforward_noise_px: Measurement noise per feature coordinate the filter
            assumes (px).
        feedforward_accel_px_s2: Growth per second of the filter's random walk (px/s
            for the velocity model, px/s^2 for the acceleration model).
        feedforward_max_missing: Missing frames in a row the filter bridges by
            prediction before it restarts (the tag counts as lost).
        feedforward_gate_px: Innovation (px) above which the filter restarts.
        feedforward_significance: Shrinkage of the velocity estimate toward zero while
            it is within its own noise (0: none; see
            :class:`~ibvs_sim.control.target_motion_estimator.TargetMotionEstimator`).
    """

    Ts: float = 0.04
    Np: int = 10
    Nc: int = 1
    v_max: float = 0.3
    w_max: float = 0.3
    a_lin_max: float = 0.6
    a_ang_max: float = 0.6
    u_min_px: float = 40.0
    u_max_px: float = 600.0
    v_min_px: float = 30.0
    v_max_px: float = 450.0
    output_weight: float = 5.0
    alpha_low: float = 10.0
    alpha_high: float = 200.0
    alpha_min: float = 0.0
    alpha_max: float = 200.0
    slack_weight: float = 1.0e4
    slack_quadratic: float = 1.0
    slack_tol_px: float = 1.0e-3
    osqp_eps_abs: float = 1.0e-6
    osqp_eps_rel: float = 1.0e-6
    osqp_max_iter: int = 4000
    osqp_polishing: bool = False
    qp_solver: str = "auto"
    fuzzy_s_centers: tuple[float, float, float] = (0.0, 0.003, 0.03)
    fuzzy_m_centers: tuple[float, float, float] = (0.0, 0.1, 1.0)
    fuzzy_s_floor_px: float = 200.0
    fuzzy_m_time_s: float = 1.0
    fuzzy_table_size: int = 101
    fuzzy_universe_points: int = 401
    propagate_depth: bool = False
    delay_compensation: bool = True
    ibvs_gain: float = 1.0
    ibvs_adaptive: bool = False
    ibvs_gain_zero: float = 2.0
    ibvs_gain_inf: float = 0.5
    ibvs_gain_slope: float = 0.05
    ibvs_matrix: str = "current"
    ibvs_limit_accel: bool = True
    ibvs_desired_depth_m: float = 0.32
    feedforward: bool | str = "auto"
    feedforward_model: str = "velocity"
    feedforward_noise_px: float = 0.1
    feedforward_accel_px_s2: float = 10.0
    feedforward_max_missing: int = 5
    feedforward_gate_px: float = 10.0
    feedforward_significance: float = 1.0

    @property
    def qp_backend(self) -> str:
        """The QP solver the linear MPCs use: :attr:`qp_solver` with "auto" resolved."""
        if self.qp_solver == "auto":
            return "osqp" if self.Nc == 1 else "daqp"
        return self.qp_solver

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if isinstance(val, (bool, str)):
                continue
            vals = val if isinstance(val, tuple) else (val,)
            for v in vals:
                if not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                    raise ConfigError(f"ControllerConfig.{f.name}={val!r} must be finite numbers")
        for name in (
            "propagate_depth",
            "delay_compensation",
            "osqp_polishing",
            "ibvs_adaptive",
            "ibvs_limit_accel",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"ControllerConfig.{name}={getattr(self, name)!r} must be a bool")
        ff = self.feedforward
        if not (isinstance(ff, bool) or ff == "auto"):
            raise ConfigError(f'ControllerConfig.feedforward={ff!r}; allowed: "auto", true, false')
        if self.feedforward_model not in FEEDFORWARD_MODELS:
            raise ConfigError(
                f"ControllerConfig.feedforward_model={self.feedforward_model!r}; allowed: "
                f"{', '.join(FEEDFORWARD_MODELS)}"
            )
        if self.feedforward_significance < 0:
            raise ConfigError(
                "ControllerConfig.feedforward_significance="
                f"{self.feedforward_significance!r} must be >= 0"
            )
        if self.feedforward_max_missing < 0:
            raise ConfigError(
                "ControllerConfig.feedforward_max_missing="
                f"{self.feedforward_max_missing!r} must be >= 0"
            )
        for name in (
            "Np",
            "Nc",
            "osqp_max_iter",
            "fuzzy_table_size",
            "fuzzy_universe_points",
            "feedforward_max_missing",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v:
                raise ConfigError(f"ControllerConfig.{name}={v!r} must be an integer")
        positive = (
            "Ts",
            "v_max",
            "w_max",
            "a_lin_max",
            "a_ang_max",
            "output_weight",
            "slack_weight",
            "slack_quadratic",
            "slack_tol_px",
            "osqp_eps_abs",
            "fuzzy_s_floor_px",
            "fuzzy_m_time_s",
            "ibvs_gain",
            "ibvs_desired_depth_m",
            "feedforward_noise_px",
            "feedforward_accel_px_s2",
            "feedforward_gate_px",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(f"ControllerConfig.{name}={getattr(self, name)!r} must be > 0")
        if self.osqp_eps_rel < 0:
            raise ConfigError(f"ControllerConfig.osqp_eps_rel={self.osqp_eps_rel!r} must be >= 0")
        if not 1 <= self.Np <= MAX_NP:
            raise ConfigError(f"ControllerConfig.Np={self.Np!r} must be 1 to {MAX_NP}")
        if not 1 <= self.Nc <= min(self.Np, MAX_NC):
            raise ConfigError(
                f"ControllerConfig.Nc={self.Nc!r} must satisfy 1 <= Nc <= Np (Np={self.Np}) "
                f"and Nc <= {MAX_NC}"
            )
        if not 1 <= self.osqp_max_iter <= MAX_OSQP_ITER:
            raise ConfigError(
                f"ControllerConfig.osqp_max_iter={self.osqp_max_iter!r} must be 1 to "
                f"{MAX_OSQP_ITER}"
            )
        for lo, hi in (
            ("u_min_px", "u_max_px"),
            ("v_min_px", "v_max_px"),
            ("alpha_min", "alpha_max"),
        ):
            if not getattr(self, lo) < getattr(self, hi):
                raise ConfigError(
                    f"ControllerConfig.{lo}={getattr(self, lo)!r} must be < "
                    f"{hi}={getattr(self, hi)!r}"
                )
        if self.alpha_min < 0:
            raise ConfigError(f"ControllerConfig.alpha_min={self.alpha_min!r} must be >= 0")
        for name in ("alpha_low", "alpha_high"):
            v = getattr(self, name)
            if not self.alpha_min <= v <= self.alpha_max:
                raise ConfigError(
                    f"ControllerConfig.{name}={v!r} must lie in "
                    f"[alpha_min, alpha_max] = [{self.alpha_min}, {self.alpha_max}]"
                )
        for name in ("fuzzy_s_centers", "fuzzy_m_centers"):
            c = getattr(self, name)
            if len(c) != 3 or not (0.0 <= c[0] < c[1] < c[2] <= 1.0):
                raise ConfigError(
                    f"ControllerConfig.{name}={c!r} must be three increasing values in [0, 1]"
                )
        if self.fuzzy_table_size < 3:
            raise ConfigError(
                f"ControllerConfig.fuzzy_table_size={self.fuzzy_table_size!r} must be >= 3"
            )
        if self.fuzzy_universe_points < 11:
            raise ConfigError(
                "ControllerConfig.fuzzy_universe_points="
                f"{self.fuzzy_universe_points!r} must be >= 11"
            )
        if self.qp_solver not in QP_SOLVERS:
            raise ConfigError(
                f"ControllerConfig.qp_solver={self.qp_solver!r}; allowed: {', '.join(QP_SOLVERS)}"
            )
        if self.ibvs_matrix not in IBVS_MATRICES:
            raise ConfigError(
                f"ControllerConfig.ibvs_matrix={self.ibvs_matrix!r}; allowed: {IBVS_MATRICES}"
            )
        if not self.ibvs_gain_zero > self.ibvs_gain_inf > 0:
            raise ConfigError(
                f"ControllerConfig.ibvs_gain_zero={self.ibvs_gain_zero!r} and ibvs_gain_inf="
                f"{self.ibvs_gain_inf!r} must satisfy gain_zero > gain_inf > 0"
            )
        if self.ibvs_gain_slope <= 0:
            raise ConfigError(
                f"ControllerConfig.ibvs_gain_slope={self.ibvs_gain_slope!r} must be > 0"
            )

    @property
    def twist_max(self) -> NDArray[np.float64]:
        """Per-component speed bound (6,): m/s then rad/s."""
        return np.array([self.v_max] * 3 + [self.w_max] * 3)

    @property
    def du_max(self) -> NDArray[np.float64]:
        """Per-component bound on the velocity change per period (6,): ``a_max Ts``."""
        return self.Ts * np.array([self.a_lin_max] * 3 + [self.a_ang_max] * 3)

    def output_bounds(self, n_points: int = 4) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper output bounds (2N,) of a stacked feature vector ``[u, v] * N`` (px)."""
        lo = np.tile([self.u_min_px, self.v_min_px], n_points)
        hi = np.tile([self.u_max_px, self.v_max_px], n_points)
        return lo, hi


def feedforward_enabled(config: ControllerConfig, target_moves: bool) -> bool:
    """Whether feed-forward is on: ``config.feedforward``, or ``target_moves`` for "auto"."""
    ff = config.feedforward
    return bool(target_moves) if ff == "auto" else bool(ff)
