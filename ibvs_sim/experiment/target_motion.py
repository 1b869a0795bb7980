"""Moving targets: a documented trajectory of the tag about its start pose.

The ``"paper_like"`` motion combines the three motions of the paper's dynamic-target
experiment (Sec. 4.3), all starting at ``start_s`` (time ``tau = t - start_s``):

* **lift and fall** along the world z axis: ``dz = lift_m (1 - cos(2 pi tau / lift_period_s)) / 2``,
  repeated (the tag rises by ``lift_m`` and comes back every period, starting and ending
  at rest);
* **linear motion** in the world frame at the constant ``velocity_m_s`` for
  ``linear_duration_s`` (it then stays where it stopped);
* **rotation about the tag normal** (the tag frame's z axis):
  ``yaw = yaw_deg (1 - cos(2 pi tau / yaw_period_s)) / 2``, repeated.

So ``T_world_tag(t) = Trans(p0 + [dx, dy, dz]) R0 Rz(yaw)`` with ``(p0, R0)`` the start
pose. Before ``start_s`` the tag is at its start pose. The closed loop samples the
motion once per control period (the target is held over the physics steps of a period).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.errors import ConfigError

#: Kinds of target motion.
MOTION_KINDS = ("none", "paper_like")


@dataclass(frozen=True)
class TargetMotionConfig:
    """Parameters of the target's motion (the ``[target.motion]`` table of a scenario).

    Attributes:
        kind: "none" (static target) or "paper_like" (see the module docstring).
        start_s: Time the motion starts (s).
        lift_m: Height of the lift and fall (m), world z.
        lift_period_s: Duration of one lift and fall (s).
        velocity_m_s: Velocity of the linear motion (m/s), world frame.
        linear_duration_s: Duration of the linear motion (s).
        yaw_deg: Largest rotation about the tag normal (deg).
        yaw_period_s: Duration of one rotation there and back (s).
    """

    kind: str = "none"
    start_s: float = 2.0
    lift_m: float = 0.02
    lift_period_s: float = 6.0
    velocity_m_s: tuple[float, float, float] = (0.01, 0.0, 0.0)
    linear_duration_s: float = 6.0
    yaw_deg: float = 10.0
    yaw_period_s: float = 8.0

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ConfigError(f"motion kind={self.kind!r}; allowed: {', '.join(MOTION_KINDS)}")
        if len(self.velocity_m_s) != 3:
            raise ConfigError(f"motion velocity_m_s={self.velocity_m_s!r} must be 3 numbers")
        vals = (self.start_s, self.lift_m, self.linear_duration_s, self.yaw_deg)
        vals += (*self.velocity_m_s, self.lift_period_s, self.yaw_period_s)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise ConfigError(f"motion parameters must be finite numbers, got {self!r}")
        for name in ("start_s", "linear_duration_s"):
            if getattr(self, name) < 0:
                raise ConfigError(f"motion {name}={getattr(self, name)!r} must be >= 0")
        for name in ("lift_period_s", "yaw_period_s"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"motion {name}={getattr(self, name)!r} must be > 0")

    @property
    def moving(self) -> bool:
        """Whether the target moves at all."""
        return self.kind != "none"

    def offset(self, t: float) -> tuple[NDArray[np.float64], float]:
        """Translation (3,) in the world frame (m) and yaw about the tag normal (rad) at ``t``."""
        tau = float(t) - self.start_s
        if not self.moving or tau <= 0.0:
            return np.zeros(3), 0.0
        dz = 0.5 * self.lift_m * (1.0 - math.cos(2.0 * math.pi * tau / self.lift_period_s))
        d = np.asarray(self.velocity_m_s, dtype=float) * min(tau, self.linear_duration_s)
        d[2] += dz
        yaw = 0.5 * math.radians(self.yaw_deg)
        yaw *= 1.0 - math.cos(2.0 * math.pi * tau / self.yaw_period_s)
        return d, yaw


def motion_function(
    config: TargetMotionConfig, T_world_tag0: ArrayLike
) -> Callable[[float], NDArray[np.float64]] | None:
    """``t -> T_world_tag(t)`` (4, 4) about the start pose ``T_world_tag0``; None if static."""
    if not config.moving:
        return None
    T0 = np.array(T_world_tag0, dtype=float)
    if T0.shape != (4, 4):
        raise ConfigError(f"T_world_tag0 must be 4x4, got {T0.shape}")

    def T_world_tag(t: float) -> NDArray[np.float64]:
        d, yaw = config.offset(t)
        c, s = math.cos(yaw), math.sin(yaw)
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        T[:3, 3] = T0[:3, 3] + d
        return T

    return T_world_tag


__all__ = ["MOTION_KINDS", "TargetMotionConfig", "motion_function"]
