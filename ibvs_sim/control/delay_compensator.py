"""Delay compensation: carry a late measurement forward to the current control step.

A sensor with a latency of ``L`` periods delivers at step ``k`` the frame taken at step
``k - L`` (the oldest frame during the first ``L`` steps, as
:class:`~ibvs_sim.experiment.runner.ServoLoop` queues them). Since that frame was taken,
the camera has moved with the twists ``u(k - L) .. u(k - 1)``, which the controller
commanded (or the arm realized in their place), so the current features are predictable:
each point is lifted to 3D with its depth, ``P = Z K^-1 [u, v, 1]`` (OpenCV camera
frame), moved into the camera frame one period later by the rigid motion of the twist
held over ``Ts``, ``P' = exp(-Ts [u]^) P``, and projected again. For a static target and
a twist the arm realizes exactly, this is the exact feature motion of the interaction
model (no linearization, the depths move too).

Without it a predictive controller plans from features that are ``L`` periods old as if
they were current. With a control horizon ``Nc >= 2`` the controller can plan to stop
short within the horizon, and the unmodelled delay closes a limit cycle around the goal
(the velocity-change bounds keep it bounded): the error wanders at a pixel or two, for
ever. Delay compensation removes that loop delay from the model.

A camera with its own frame rate delivers frames of any age, not whole periods: given the
age ``a`` (s) of each delivered frame (``step(..., age_s=a)``), the frame's time
``k Ts - a`` falls inside some period, and the frame is carried forward through the rest
of that period's twist (``exp(-(t_{j+1} - t_frame) [u_j]^)``) and the whole periods
after it. Before the run (a frame time below 0) the camera was at rest.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, se3_exp


class DelayCompensator:
    """Predicts the current features from a frame ``latency_steps`` periods old.

    Call :meth:`step` once per control step with the delivered frame and the twist applied
    over the last period; it keeps the twists the latency spans.

    Args:
        intrinsics: Camera intrinsics (the ones the controller believes).
        Ts: Control period (s).
        latency_steps: Age of the delivered frame, in periods (>= 0; 0 compensates nothing
            unless ``max_age_s`` is set).
        max_age_s: Largest age (s) of a frame given with ``age_s`` (frames of any age:
            the twists it spans are kept); None: every frame is ``latency_steps`` old.
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        Ts: float,
        latency_steps: int,
        max_age_s: float | None = None,
    ) -> None:
        if isinstance(latency_steps, bool) or int(latency_steps) != latency_steps:
            raise ConfigError(f"latency_steps={latency_steps!r} must be an integer >= 0")
        if latency_steps < 0:
            raise ConfigError(f"latency_steps={latency_steps!r} must be an integer >= 0")
        if not (np.isfinite(Ts) and Ts > 0):
            raise ConfigError(f"Ts={Ts!r} must be a positive number of seconds")
        self.intrinsics = intrinsics
        self.Ts = float(Ts)
        self.latency_steps = int(latency_steps)
        if max_age_s is not None and not (np.isfinite(max_age_s) and max_age_s >= 0):
            raise ConfigError(f"max_age_s={max_age_s!r} must be a number of seconds >= 0")
        self.max_age_s = max_age_s
        self._kept = (
            self.latency_steps
            if max_age_s is None
            else max(self.latency_steps, int(np.ceil(max_age_s / self.Ts)) + 1)
        )
        self.reset()

    def reset(self) -> None:
        """Forget the twist history (a new run)."""
        self._k = 0
        # (step index j, camera motion over [j, j + 1]: T_cam(j+1)_cam(j)) of the last L periods
        self._motions: deque[tuple[int, NDArray[np.float64]]] = deque(maxlen=self._kept)

    def step(
        self,
        features: ArrayLike,
        depths: ArrayLike,
        twist_applied: ArrayLike,
        age_s: float | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The delivered frame carried forward to now.

        Args:
            features: Delivered features (N, 2), px (NaN when the frame is missing).
            depths: Their depths (N,), m.
            twist_applied: Camera twist (6,) applied over the last period, OpenCV camera
                frame (m/s, rad/s); ignored at the first step.
            age_s: The frame's age (s, at most ``max_age_s``); None: ``latency_steps``
                periods (the first frame during the first steps).

        Returns:
            ``(features, depths)`` predicted for the current step, (N, 2) px and (N,) m; the
            input itself when there is nothing to compensate, NaN features stay NaN. A
            point the prediction puts behind the camera keeps the delivered values.
        """
        k = self._k
        self._k += 1
        p = np.asarray(features, dtype=float)
        Z = np.asarray(depths, dtype=float)
        if self.max_age_s is not None:
            age = self.latency_steps * self.Ts if age_s is None else float(age_s)
            return self._step_age(k, p, Z, twist_applied, age)
        if age_s is not None:
            raise ConfigError("a frame age needs a DelayCompensator built with max_age_s")
        if self.latency_steps == 0:
            return p, Z
        if k > 0:
            u = np.asarray(twist_applied, dtype=float).reshape(6)
            # the camera frame at j + 1 is the one at j moved by exp(Ts u^)
            self._motions.append((k - 1, inv_T(se3_exp(u * self.Ts))))
        frame = max(0, k - self.latency_steps)
        motions = self._motions
        if motions and motions[0][0] >= frame:  # every motion held is after the frame
            steps = [T for _, T in motions]
        else:
            steps = [T for j, T in motions if j >= frame]
        return self._carry(p, Z, steps)

    def _step_age(
        self,
        k: int,
        p: NDArray[np.float64],
        Z: NDArray[np.float64],
        twist_applied: ArrayLike,
        age_s: float,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`step` for a frame ``age_s`` old (its time ``k Ts - age_s``)."""
        if not (np.isfinite(age_s) and 0.0 <= age_s <= self.max_age_s + 1e-9):  # type: ignore[operator]
            raise ConfigError(f"frame age {age_s!r} s is outside [0, {self.max_age_s:g}] s")
        if k > 0:
            u = np.asarray(twist_applied, dtype=float).reshape(6)
            self._motions.append((k - 1, u.copy()))
        t_frame = k * self.Ts - age_s
        steps = []
        for j, u in self._motions:
            # the part of period [j Ts, (j + 1) Ts] after the frame (none before the run)
            held = (j + 1) * self.Ts - max(t_frame, j * self.Ts, 0.0)
            if held > 1e-12:
                steps.append(inv_T(se3_exp(u * min(held, self.Ts))))
        return self._carry(p, Z, steps)

    def _carry(
        self, p: NDArray[np.float64], Z: NDArray[np.float64], steps: list[NDArray[np.float64]]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The points moved through the camera motions ``steps`` (oldest first)."""
        if not steps:
            return p, Z
        T = steps[0]
        for T_next in steps[1:]:
            T = T_next @ T
        P = self.intrinsics.unproject(p, Z)  # (N, 3) in the frame's camera
        P_now = P @ T[:3, :3].T + T[:3, 3]
        Z_now = P_now[:, 2]
        ahead = Z_now > 1e-6
        if ahead.all():  # the usual case (the same numbers as below)
            return self.intrinsics.project(P_now), Z_now
        p_now = p.copy()
        p_now[ahead] = self.intrinsics.project(P_now[ahead])
        return p_now, np.where(ahead, Z_now, Z)


__all__ = ["DelayCompensator"]
