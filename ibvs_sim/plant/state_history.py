"""The plant's state history: the scene at any past time, for frames between control steps.

A camera with its own frame rate exposes its frames between the control steps. The
history keeps the joint positions after every physics step (``dt``, 2 ms) since the
episode started and the target's pose; :meth:`StateHistory.scene_at` puts the scene of
any time ``t`` in ``[-inf, now]`` into an ``MjData`` of its own (forwarded kinematics:
body, site and camera poses, the target included), with the joints interpolated linearly
between the two physics steps around ``t``. Before the episode (``t < 0``) the arm rested
at its initial joints and the target at its pose at time 0.

The target is the loop's motion function of time when it has one (the exact pose at
``t``), otherwise the pose last set at or before ``t``.

Times in s from the episode's start; poses ``T_world_*`` (4, 4) in the world frame.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sim.scene import set_tag_pose

#: A target's pose at a time: ``t`` (s) -> ``T_world_tag`` (4, 4).
TargetAt = Callable[[float], NDArray[np.float64]]
#: Slack (s) on asking for the newest recorded time.
_EPS_S = 1e-9


class StateHistory:
    """Joint positions at every physics step and the target's poses (module docstring).

    Args:
        model: The plant's compiled scene.
        target_at: The target's pose at a time (None: the poses set with
            :meth:`set_target`).
    """

    def __init__(self, model: mujoco.MjModel, target_at: TargetAt | None = None) -> None:
        self.model = model
        self.dt = float(model.opt.timestep)
        self.target_at = target_at
        self._data = mujoco.MjData(model)
        self._q: NDArray[np.float64] = np.empty((1024, model.nq))
        self._n = 0
        self._tag_times: list[float] = []
        self._tag_poses: list[NDArray[np.float64]] = []

    @property
    def newest_s(self) -> float:
        """Time (s) of the newest recorded state."""
        return (self._n - 1) * self.dt

    def reset(self, data: mujoco.MjData, T_world_tag: ArrayLike) -> None:
        """A new episode: its state at time 0 is ``data``'s, the target at ``T_world_tag``."""
        self._n = 0
        self._tag_times.clear()
        self._tag_poses.clear()
        self.record(data)
        self.set_target(0.0, T_world_tag)

    def record(self, data: mujoco.MjData) -> None:
        """Append ``data``'s joint positions: the state one physics step after the last."""
        if self._n == len(self._q):
            self._q = np.concatenate([self._q, np.empty_like(self._q)])
        self._q[self._n] = data.qpos
        self._n += 1

    def set_target(self, t: float, T_world_tag: ArrayLike) -> None:
        """The target's pose from time ``t`` (s) on (times come in order)."""
        if self._tag_times and t < self._tag_times[-1]:
            raise ConfigError(f"target pose set at {t} s, before the last one")
        self._tag_times.append(float(t))
        self._tag_poses.append(np.asarray(T_world_tag, dtype=float).copy())

    def joints_at(self, t: float) -> NDArray[np.float64]:
        """Joint positions (nq,) at time ``t`` (s), linear between physics steps.

        Raises:
            ConfigError: ``t`` is after the newest recorded state (the future).
        """
        if self._n == 0:
            raise ConfigError("the state history is empty (no episode started)")
        if not math.isfinite(t) or t > self.newest_s + _EPS_S:
            raise ConfigError(f"no state at t = {t!r} s: the history ends at {self.newest_s:.6g} s")
        if t <= 0.0:
            return self._q[0].copy()
        x = t / self.dt
        i = min(math.floor(x + _EPS_S), self._n - 1)
        f = x - i
        if f <= _EPS_S or i + 1 >= self._n:
            return self._q[i].copy()
        return (1.0 - f) * self._q[i] + f * self._q[i + 1]

    def target_pose_at(self, t: float) -> NDArray[np.float64]:
        """The target's pose ``T_world_tag`` (4, 4) at time ``t`` (s)."""
        if self.target_at is not None:
            return np.asarray(self.target_at(max(0.0, t)), dtype=float)
        i = bisect.bisect_right(self._tag_times, t) - 1
        return self._tag_poses[max(0, i)]

    def scene_at(self, t: float) -> mujoco.MjData:
        """The scene at time ``t`` (s): an ``MjData`` (the history's own, overwritten by
        the next call) with the joints and the target placed and the kinematics forwarded."""
        d = self._data
        d.qpos[:] = self.joints_at(t)
        set_tag_pose(self.model, d, self.target_pose_at(t), forward=False)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_camlight(self.model, d)
        return d


__all__ = ["StateHistory", "TargetAt"]
