"""Estimate how a moving target moves the features in the image, for feed-forward.

With ``s`` the stacked pixel features (2N,), the camera twist ``v`` (OpenCV camera frame)
and the pixel interaction matrix ``L(s, Z)``, the features of a moving target follow

    s_dot = L v + d,

where ``d`` (px/s) is the image motion the target itself causes (the ``de/dt`` term of a
moving target in visual servoing). Between two frames ``j`` and ``j + 1`` the camera
moves with the twist applied over that period, which the controller knows, so ``d`` is
observable from the measured features. Each coordinate of ``s`` has its own Kalman
filter with the known input ``Ts L v``:

* ``model="velocity"``: state ``(s_i, d_i)``, ``d_i`` a random walk (constant velocity);
* ``model="acceleration"``: state ``(s_i, d_i, a_i)``, ``a_i`` a random walk.

The random walk's standard deviation grows by ``accel_px_s2`` px/s (velocity model) or
px/s^2 (acceleration model) over one second; the measurement noise is ``noise_px`` per
coordinate. Every coordinate has the same model and noise, so they share one covariance.

Latency: the features the controller gets at step ``k`` were taken ``latency_steps``
periods earlier (the oldest frame during the first steps, as in
:class:`~ibvs_sim.experiment.runner.ServoLoop`: a repeated frame is not used twice). The filter
runs at the frames' own times; its state is then carried forward to step ``k`` with the
twists applied since and the estimated ``d``, which gives the current features as well
(delay compensation).

A missing frame (NaN features, a dropped or lost detection) only predicts (and the
controllers servo on the predicted features, with the last measured depths). After more
than ``max_missing`` missing frames in a row (the tag is lost) or an innovation above
``gate_px`` (the detection jumped), the filter restarts from the next frame with
``d = 0``; until it has one, the estimate is invalid and the controller servoes on the
raw features without feed-forward.

A camera with its own frame rate delivers frames of varying age (:meth:`set_frame_age`
before each step): the filter then takes each frame at the control step nearest to its
time (the age rounded to whole periods), and a frame that falls on the same step as the
one before it is not used; built with ``latency_steps`` at least the largest age in
periods.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.config import FEEDFORWARD_MODELS, ControllerConfig
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.model import interaction_matrix

#: Prior standard deviation of ``d`` (px/s) and ``a`` (px/s^2) at a (re)start.
_D0_PX_S = 100.0
_A0_PX_S2 = 100.0


@dataclass(frozen=True)
class TargetMotionEstimate:
    """The estimate at the current control step.

    Attributes:
        valid: Whether the filter has a state (False before the first frame and after a
            reset); the other fields are then the raw features and zero motion.
        features: Estimated current features (N, 2), px (delay compensated).
        velocity: Estimated target-induced feature velocity ``d`` (N, 2), px/s.
        measured: Whether a new frame was used this step.
        missing: Missing frames in a row so far.
        depths: Depths (N,) of the latest frame used, m (the measured ones while invalid).
        shrink: Factor in [0, 1] applied to the filter's velocity (the significance
            shrinkage; 0 while the motion is within the estimate's noise).
    """

    valid: bool
    features: NDArray[np.float64]
    velocity: NDArray[np.float64]
    measured: bool
    missing: int
    depths: NDArray[np.float64]
    shrink: float = 0.0


class TargetMotionEstimator:
    """Kalman filter of the target-induced feature velocity (see the module docstring).

    Args:
        intrinsics: Camera intrinsics.
        Ts: Control period (s).
        latency_steps: Age of the frame given at each step, in periods (>= 0).
        noise_px: Measurement noise per coordinate (px, > 0).
        accel_px_s2: Growth of the random walk per second (see the module docstring, > 0).
        max_missing: Missing frames in a row that still only predict (>= 0).
        gate_px: Innovation (px) above which the filter restarts (> 0).
        model: One of :data:`FEEDFORWARD_MODELS`.
        significance: Shrinkage level (>= 0, 0: none): the velocity estimate ``d`` (2N,)
            is scaled by ``max(0, 1 - significance tr(P_d) / ||d||^2)`` with ``P_d`` its
            covariance (positive-part James-Stein), so a static target gets no
            feed-forward from the filter's noise.
        n_points: Number of feature points.
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        Ts: float,
        latency_steps: int = 0,
        *,
        noise_px: float = 0.1,
        accel_px_s2: float = 10.0,
        max_missing: int = 5,
        gate_px: float = 10.0,
        model: str = "velocity",
        significance: float = 1.0,
        n_points: int = 4,
    ) -> None:
        if not (math.isfinite(Ts) and Ts > 0):
            raise ConfigError(f"Ts={Ts!r} must be a positive number of seconds")
        for name, v in (("latency_steps", latency_steps), ("max_missing", max_missing)):
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise ConfigError(f"{name}={v!r} must be an integer >= 0")
        for name, v in (("noise_px", noise_px), ("accel_px_s2", accel_px_s2), ("gate_px", gate_px)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name}={v!r} must be a positive number")
        if not (math.isfinite(significance) and significance >= 0):
            raise ConfigError(f"significance={significance!r} must be a number >= 0")
        self.significance = float(significance)
        if model not in FEEDFORWARD_MODELS:
            raise ConfigError(f"model={model!r}; allowed: {', '.join(FEEDFORWARD_MODELS)}")
        self.intrinsics = intrinsics
        self.Ts = float(Ts)
        self.latency_steps = int(latency_steps)
        self.max_missing = int(max_missing)
        self.gate_px = float(gate_px)
        self.model = model
        self.n_points = int(n_points)
        self._R = float(noise_px) ** 2
        q = float(accel_px_s2) ** 2
        T = self.Ts
        if model == "velocity":
            self._F = np.array([[1.0, T], [0.0, 1.0]])
            self._Q = q * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
            self._P0 = np.diag([self._R, _D0_PX_S**2])
        else:
            self._F = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
            self._Q = q * np.array(
                [
                    [T**5 / 20, T**4 / 8, T**3 / 6],
                    [T**4 / 8, T**3 / 3, T**2 / 2],
                    [T**3 / 6, T**2 / 2, T],
                ]
            )
            self._P0 = np.diag([self._R, _D0_PX_S**2, _A0_PX_S2**2])
        self.reset()

    @classmethod
    def from_config(
        cls, config: ControllerConfig, intrinsics: Intrinsics, latency_steps: int, n_points: int
    ) -> TargetMotionEstimator:
        """The estimator with the ``feedforward_*`` settings of a controller configuration."""
        return cls(
            intrinsics,
            config.Ts,
            latency_steps,
            noise_px=config.feedforward_noise_px,
            accel_px_s2=config.feedforward_accel_px_s2,
            max_missing=config.feedforward_max_missing,
            gate_px=config.feedforward_gate_px,
            model=config.feedforward_model,
            significance=config.feedforward_significance,
            n_points=n_points,
        )

    def reset(self) -> None:
        """Forget the state and the twist history (a new run, or the tag lost)."""
        self._k = 0
        self._twists: deque[tuple[int, NDArray[np.float64]]] = deque(maxlen=self.latency_steps + 2)
        self._last_frame = -1
        self._age_steps: int | None = None
        self._restart()

    def _restart(self) -> None:
        self._X: NDArray[np.float64] | None = None  # (2N, m): s, d (, a) per coordinate
        self._P = self._P0.copy()
        self._t = -1  # frame index of the filter's state
        self._missing = 0
        self._Z: NDArray[np.float64] | None = None

    def set_frame_age(self, age_s: float | None) -> None:
        """The age (s) of the frame given at the next :meth:`step` (None: ``latency_steps``
        periods), at most ``latency_steps`` periods once rounded."""
        if age_s is None:
            self._age_steps = None
            return
        n = round(float(age_s) / self.Ts)
        if not 0 <= n <= self.latency_steps:
            raise ConfigError(
                f"frame age {age_s!r} s is outside [0, {self.latency_steps * self.Ts:g}] s"
            )
        self._age_steps = n

    @property
    def valid(self) -> bool:
        """Whether the filter has a state."""
        return self._X is not None

    def _twist(self, j: int) -> NDArray[np.float64]:
        """The twist applied over period ``[j, j + 1]`` (zero if unknown)."""
        for i, u in self._twists:
            if i == j:
                return u
        return np.zeros(6)

    def _propagate(
        self, X: NDArray[np.float64], j: int, Z: NDArray[np.float64], P: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """State from frame ``j`` to ``j + 1`` (and the covariance in place, if given)."""
        s = X[:, 0].reshape(self.n_points, 2)
        b = interaction_matrix(s, Z, self.intrinsics) @ self._twist(j)
        X = X @ self._F.T
        X[:, 0] += self.Ts * b
        if P is not None:
            P[:] = self._F @ P @ self._F.T + self._Q
        return X

    def step(
        self, features: ArrayLike, depths: ArrayLike, twist_applied: ArrayLike
    ) -> TargetMotionEstimate:
        """Advance one control step.

        Args:
            features: The frame given to the controller now (N, 2), px, taken
                ``latency_steps`` periods ago; NaN when missing.
            depths: Its depths (N,), m; NaN when missing.
            twist_applied: The camera twist (6,) applied over the last period (OpenCV
                camera frame, m/s and rad/s): the controller's previous command, or the
                twist the arm realized in its place.
        """
        n = self.n_points
        p = np.asarray(features, dtype=float).reshape(n, 2)
        Z = np.asarray(depths, dtype=float).reshape(n)
        u = np.asarray(twist_applied, dtype=float).reshape(6)
        k = self._k
        self._k += 1
        if k > 0:
            self._twists.append((k - 1, u.copy()))
        age = self.latency_steps if self._age_steps is None else self._age_steps
        frame = max(0, k - age)
        new = frame > self._last_frame
        self._last_frame = frame
        ok = bool(np.isfinite(p).all() and np.isfinite(Z).all() and (Z > 0).all())
        measured = False
        if new:
            if ok:
                self._Z = Z.copy()
            if self._X is not None:
                while self._t < frame:
                    self._X = self._propagate(self._X, self._t, self._Z, self._P)
                    self._t += 1
            if ok:
                y = p.reshape(-1)
                if self._X is None:
                    self._init(y, frame)
                else:
                    nu = y - self._X[:, 0]
                    if float(np.abs(nu).max()) > self.gate_px:
                        self._restart()
                        self._Z = Z.copy()
                        self._init(y, frame)
                    else:
                        S = self._P[0, 0] + self._R
                        K = self._P[:, 0] / S
                        self._X += np.outer(nu, K)
                        self._P -= np.outer(K, self._P[0, :])
                self._missing = 0
                measured = True
            elif self._X is not None:
                self._missing += 1
                if self._missing > self.max_missing:
                    self._restart()
        if self._X is None:
            return TargetMotionEstimate(False, p, np.zeros((n, 2)), measured, self._missing, Z)
        X = self._X
        for j in range(self._t, k):
            X = self._propagate(X, j, self._Z, None)
        d = X[:, 1]
        # positive-part James-Stein shrinkage toward a static target: an estimate within
        # its own noise (||d||^2 <= significance * trace of its covariance) is zero
        power = float(d @ d)
        noise = self.significance * d.size * float(self._P[1, 1])
        shrink = max(0.0, 1.0 - noise / power) if power > 0.0 else 0.0
        return TargetMotionEstimate(
            True,
            X[:, 0].reshape(n, 2).copy(),
            (shrink * d).reshape(n, 2),
            measured,
            self._missing,
            self._Z.copy(),
            shrink,
        )

    def _init(self, y: NDArray[np.float64], frame: int) -> None:
        m = self._F.shape[0]
        self._X = np.zeros((y.size, m))
        self._X[:, 0] = y
        self._P = self._P0.copy()
        self._t = frame


__all__ = ["FEEDFORWARD_MODELS", "TargetMotionEstimate", "TargetMotionEstimator"]
