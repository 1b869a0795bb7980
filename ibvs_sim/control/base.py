"""The base class of the built-in controllers: bounds, memory, estimators, fallback.

Every controller maps the measured features and depths of one control period to a
camera twist in the OpenCV camera frame, ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s), and
keeps whatever memory it needs (the previous command, warm starts, the feed-forward and
delay-compensation estimators) between calls. :class:`Controller` holds what they
share; an outside controller need not subclass it (see :mod:`ibvs_sim.control.protocol`).
"""

from __future__ import annotations

import abc
import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.arm import ArmState
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.delay_compensator import DelayCompensator
from ibvs_sim.control.output import ControlOutput
from ibvs_sim.control.step_input import StepInput
from ibvs_sim.control.target_motion_estimator import TargetMotionEstimate, TargetMotionEstimator
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.small_linalg import all_true, clip, max_reduce


class Controller(abc.ABC):
    """Base of every visual-servo controller.

    Args:
        config: Controller parameters.
        intrinsics: Camera intrinsics.
        n_points: Number of feature points.
    """

    #: Name used by :func:`ibvs_sim.control.make_controller` and in every output.
    name: str = "controller"
    #: Whether :meth:`step` takes the arm's state: the loop passes ``arm=ArmState`` only
    #: to controllers that set this (see :mod:`ibvs_sim.control.protocol`).
    wants_arm: bool = False
    #: Whether :meth:`step` feeds a moving target's estimated image motion forward (it
    #: calls :meth:`_feedforward_step`); the loop switches the feed-forward on only for
    #: such controllers (see :mod:`ibvs_sim.control.protocol`).
    uses_feedforward: bool = False
    #: Whether each step solves an optimization problem (QP, NLP) that can fail; only
    #: such controllers take :meth:`set_solver_fault`.
    solves_online: bool = False
    #: Whether :meth:`step` carries a late measurement forward to the current step when
    #: told the sensor's latency (:meth:`set_latency`; it calls :meth:`_feedforward_step`).
    compensates_latency: bool = False
    #: The delay compensation while on (see :meth:`set_latency`).
    delay_compensator: DelayCompensator | None = None
    #: The age (s) of the next step's frame while frames vary in age (:meth:`set_frame_ages`).
    _frame_age_s: float | None = None
    _solver_fault: Callable[[], bool] | None = None
    #: The target-motion estimator while feed-forward is on (see :meth:`enable_feedforward`).
    feedforward: TargetMotionEstimator | None = None
    #: The estimate of the latest step (None while feed-forward is off).
    last_feedforward: TargetMotionEstimate | None = None

    def __init__(self, config: ControllerConfig, intrinsics: Intrinsics, n_points: int = 4) -> None:
        if not isinstance(config, ControllerConfig):
            raise ConfigError(f"config must be a ControllerConfig, got {type(config).__name__}")
        if not isinstance(intrinsics, Intrinsics):
            raise ConfigError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
        if int(n_points) != n_points or n_points < 1:
            raise ConfigError(f"n_points={n_points!r} must be a positive integer")
        self.config = config
        self.intrinsics = intrinsics
        self.n_points = int(n_points)
        self._twist_max = config.twist_max
        self._du_max = config.du_max
        self._neg_twist_max = -self._twist_max
        self._neg_du_max = -self._du_max
        self._u_prev = np.zeros(6)
        if config.feedforward is True:
            self.enable_feedforward(0)

    def enable_feedforward(self, latency_steps: int = 0) -> None:
        """Estimate the target's image motion and feed it forward from now on.

        Args:
            latency_steps: Age (control periods) of the features given to :meth:`step`;
                the estimate is carried forward to the current step.
        """
        self.feedforward = TargetMotionEstimator.from_config(
            self.config, self.intrinsics, latency_steps, self.n_points
        )
        self.last_feedforward = None

    def set_latency(self, latency_steps: int) -> None:
        """Tell the controller the age of the features given to :meth:`step` (periods).

        A controller with :attr:`compensates_latency` then predicts the current features
        from the late ones through the twists applied since
        (:class:`~ibvs_sim.control.delay_compensator.DelayCompensator`), unless the
        configuration's ``delay_compensation`` is off; with feed-forward on, the
        target-motion estimator's own delay compensation takes precedence while it has a
        state.
        """
        if self.compensates_latency and self.config.delay_compensation and latency_steps:
            self.delay_compensator = DelayCompensator(
                self.intrinsics, self.config.Ts, latency_steps
            )
        else:
            self.delay_compensator = None

    def set_frame_ages(self, latency_steps: int, max_age_s: float) -> None:
        """Frames of varying age (a camera with its own frame rate): each step's frame age
        comes with :meth:`set_frame_age`, at most ``max_age_s``.

        Replaces :meth:`set_latency`: the delay compensation (unless the configuration's
        ``delay_compensation`` is off) carries every frame forward by its own age, the
        feed-forward (when on) takes it at the step nearest to its time.
        """
        self._frame_age_s = None
        if self.compensates_latency and self.config.delay_compensation:
            self.delay_compensator = DelayCompensator(
                self.intrinsics, self.config.Ts, latency_steps, max_age_s=max_age_s
            )
        else:
            self.delay_compensator = None
        if self.feedforward is not None:
            self.feedforward = TargetMotionEstimator.from_config(
                self.config,
                self.intrinsics,
                max(latency_steps, math.ceil(max_age_s / self.config.Ts)),
                self.n_points,
            )

    def set_frame_age(self, age_s: float) -> None:
        """The age (s) of the frame given to the next :meth:`step` (see
        :meth:`set_frame_ages`)."""
        self._frame_age_s = float(age_s)
        if self.feedforward is not None:
            self.feedforward.set_frame_age(age_s)

    def disable_feedforward(self) -> None:
        """Model the target as static again (no estimator)."""
        self.feedforward = None
        self.last_feedforward = None

    def _reset_feedforward(self) -> None:
        """Forget the estimators' state: feed-forward and delay compensation (part of
        every :meth:`reset`)."""
        if self.feedforward is not None:
            self.feedforward.reset()
        if self.delay_compensator is not None:
            self.delay_compensator.reset()
        self.last_feedforward = None

    def _feedforward_step(
        self,
        p: NDArray[np.float64],
        Z: NDArray[np.float64],
        ref: NDArray[np.float64],
        usable: bool,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None, bool]:
        """Features (N, 2), depths (N,), target-induced velocity (2N,) px/s and usability.

        Advances the estimators with this step's measurement and the twist applied over
        the last period (``u_prev``): the delay compensation (when the latency is known,
        :meth:`set_latency`) and the feed-forward (when on). With a valid feed-forward
        estimate the features are its estimated current ones, and a missing frame (``usable`` False)
        is bridged by the prediction (the estimator restarts after
        ``feedforward_max_missing`` of them); otherwise the delay-compensated features
        (the measured ones without latency) with ``d = None``.
        """
        if self.delay_compensator is not None:
            p_now, Z_now = self.delay_compensator.step(p, Z, self._u_prev, age_s=self._frame_age_s)
        else:
            p_now, Z_now = p, Z
        if self.feedforward is None:
            return p_now, Z_now, None, usable
        est = self.feedforward.step(p, Z, self._u_prev)
        self.last_feedforward = est
        if not est.valid:
            return p_now, Z_now, None, usable
        bridged = usable or bool(np.isfinite(ref).all())  # the reference must still be valid
        return est.features, est.depths, est.velocity.reshape(-1), bridged

    def _with_target_motion(
        self, Y: NDArray[np.float64], d: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """Predicted features ``Y`` (Np, 2N), px, moved by the target's velocity ``d`` (2N,)
        px/s held over the horizon, ``Y[i] + (i + 1) Ts d`` (``Y`` itself when ``d`` is None)."""
        if d is None:
            return Y
        return Y + (self.config.Ts * np.arange(1, Y.shape[0] + 1))[:, None] * d

    @property
    def u_prev(self) -> NDArray[np.float64]:
        """The last command (6,) (zero after :meth:`reset`)."""
        return self._u_prev.copy()

    @abc.abstractmethod
    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Forget every internal memory and start from the previous command ``u_prev``.

        Args:
            u_prev: The twist (6,) in force before the first step (zero when None); it
                must lie within the speed bounds.
        """

    def step(
        self,
        features: ArrayLike,
        depths: ArrayLike,
        desired: ArrayLike,
        arm: ArmState | None = None,
    ) -> ControlOutput:
        """Command for one control period.

        The sequence every built-in controller shares: parse and check the measurement,
        carry it forward (feed-forward, delay compensation), fall back on an unusable one,
        otherwise :meth:`_command` (a subclass may instead override the whole step).

        Args:
            features: Measured features (N, 2) in order p1..pN, px.
            depths: Measured depths (N,), m.
            desired: Desired features (N, 2), or a reference over the horizon (Np, N, 2), px.
            arm: The arm's Jacobian, joint velocities and limits now (None on a free-flying
                camera); given only to controllers whose :attr:`wants_arm` is True.
                Controllers that predict keep their command within the joint limits it
                implies; the classic law ignores it.
        """
        t0 = time.perf_counter()
        Np = self.config.Np
        p, Z, ref, usable = self._parse(features, depths, desired, Np)
        p, Z, d, usable = self._feedforward_step(p, Z, ref, usable)
        if not usable:
            nan = math.nan
            return self._fallback_output(
                t0, "invalid measurement", None, (Np, 2 * self.n_points), nan, nan, nan
            )
        return self._command(StepInput(t0, p, Z, ref, d, arm))

    def _command(self, s: StepInput) -> ControlOutput:
        """The command of a step whose measurement ``s`` is usable."""
        raise NotImplementedError(f"{type(self).__name__} must define step or _command")

    def set_applied(self, twist: ArrayLike) -> None:
        """Tell the controller which twist was realized in place of its last command.

        When the arm could not realize the command (the IK scaled it), the realized twist
        (6,) becomes the previous command of the next step, so the velocity-change bounds
        hold for the motion that actually happened. It is clipped into the speed bounds.
        """
        u = np.asarray(twist, dtype=float).reshape(-1)
        if u.shape != (6,) or not np.isfinite(u).all():
            raise ConfigError(f"twist must be 6 finite numbers, got {np.asarray(twist).tolist()}")
        self._u_prev = clip(u, self._neg_twist_max, self._twist_max)

    def set_solver_fault(self, active: Callable[[], bool] | None) -> None:
        """Make every solve fail while ``active()`` is true (a fault hook for testing).

        While it is on, a step takes the controller's own failure path (every solver and
        its fallback solver failed): the safe fallback, with status "fallback" and
        solver status :data:`INJECTED_FAILURE`. ``None`` removes the hook.

        Raises:
            ConfigError: The controller solves nothing online (:attr:`solves_online`).
        """
        if active is not None and not self.solves_online:
            raise ConfigError(
                f"controller {self.name!r} solves no QP or NLP online, so no solver fault "
                "can be injected"
            )
        self._solver_fault = active

    def _solver_fault_active(self) -> bool:
        """Whether this step's solve must fail (consulted by the solve path)."""
        return self._solver_fault is not None and bool(self._solver_fault())

    # helpers shared by the implementations

    def _initial_command(self, u_prev: ArrayLike | None) -> NDArray[np.float64]:
        """Validated starting command (6,)."""
        if u_prev is None:
            return np.zeros(6)
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        if u.shape != (6,) or not np.isfinite(u).all():
            raise ConfigError(f"u_prev must be 6 finite numbers, got {np.asarray(u_prev).tolist()}")
        if np.any(np.abs(u) > self._twist_max * (1.0 + 1e-12)):
            raise ConfigError(
                f"u_prev={u.tolist()} exceeds the speed bounds {self._twist_max.tolist()}"
            )
        return np.clip(u, -self._twist_max, self._twist_max)

    def _parse(
        self, features: ArrayLike, depths: ArrayLike, desired: ArrayLike, Np: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool]:
        """Features (N, 2), depths (N,), reference (Np, 2N) and whether the data are usable.

        Shape errors raise :class:`ConfigError`; non-finite values or non-positive depths
        (a lost detection) only make the data unusable, so the caller falls back.
        """
        n = self.n_points
        p = np.asarray(features, dtype=float)
        if p.shape != (n, 2):
            if p.size != 2 * n:
                raise ConfigError(f"features must have shape ({n}, 2), got {p.shape}")
            p = p.reshape(n, 2)
        z = np.asarray(depths, dtype=float)
        if z.shape != (n,):
            if z.size != n:
                raise ConfigError(f"depths must have shape ({n},), got {z.shape}")
            z = z.reshape(n)
        d = np.asarray(desired, dtype=float)
        if d.size == 2 * n:
            ref = d.reshape(1, 2 * n).repeat(Np, axis=0)
        elif d.size == 2 * n * Np:
            ref = d.reshape(Np, 2 * n)
        else:
            raise ConfigError(f"desired must have shape ({n}, 2) or ({Np}, {n}, 2), got {d.shape}")
        ok = all_true(np.isfinite(p)) and all_true(np.isfinite(z)) and all_true(z > 0.0)
        ok = ok and all_true(np.isfinite(ref))
        return p, z, ref, ok

    def _decelerate(self) -> NDArray[np.float64]:
        """The previous command moved toward zero by at most the velocity-change bound."""
        u = self._u_prev
        du = clip(u, self._neg_du_max, self._du_max)
        return clip(u - du, self._neg_twist_max, self._twist_max)

    def _fallback_output(
        self,
        t0: float,
        reason: str,
        predict: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None,
        n_outputs: tuple[int, int],
        alpha: float,
        S: float,
        M: float,
        iterations: int = 0,
    ) -> ControlOutput:
        """Decelerate the previous command (the safe fallback) and report it.

        Args:
            t0: ``time.perf_counter()`` at the start of the step.
            reason: Why (the solver's status, or "invalid measurement").
            predict: Predicted outputs (Np, 2N) px under a command (6,), or None.
            n_outputs: Shape ``(Np, 2N)`` of the prediction (filled with nan without one).
            alpha: Input weight of the step (nan if none was computed).
            S: Predicted error level (nan if none).
            M: Its rate (nan if none).
            iterations: Solver iterations spent before giving up.
        """
        u = self._decelerate()
        predicted = np.full(n_outputs, np.nan) if predict is None else predict(u)
        return self._commit(u, "fallback", t0, predicted, alpha, S, M, math.nan, reason, iterations)

    def _commit(
        self,
        u: NDArray[np.float64],
        status: str,
        t0: float,
        predicted: NDArray[np.float64] | None,
        alpha: float = math.nan,
        S: float = math.nan,
        M: float = math.nan,
        slack: float = 0.0,
        solver_status: str = "",
        iterations: int = 0,
        clip: float = 0.0,
    ) -> ControlOutput:
        """Make ``u`` (6,) the applied command (the next step's ``u_prev``) and report it.

        ``status`` "solved" becomes "soft" when ``slack`` exceeds the tolerance, else "ok".
        """
        if status == "solved":
            status = "soft" if slack > self.config.slack_tol_px else "ok"
        self._u_prev = u
        return ControlOutput(
            twist=u.copy(),
            status=status,
            alpha=alpha,
            S=S,
            M=M,
            predicted=predicted,
            solve_time_s=time.perf_counter() - t0,
            slack=slack,
            solver_status=solver_status,
            iterations=iterations,
            clip=clip,
        )

    def _clip_command(self, u_raw: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """Command clipped into the velocity-change box around ``u_prev`` and the speed box."""
        up = self._u_prev
        du = clip(u_raw - up, self._neg_du_max, self._du_max)
        u = clip(up + du, self._neg_twist_max, self._twist_max)
        return u, float(max_reduce(np.abs(u - u_raw), axis=None))


__all__ = ["Controller"]
