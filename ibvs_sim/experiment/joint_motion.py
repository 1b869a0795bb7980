"""The joints' measured motion over a run, against the arm's published limits.

What a lab checks before it sends a controller to the real arm: how close the joints
came to the maker's speed and acceleration limits and to the ends of their ranges. The
speeds are the period averages ``(q(k+1) - q(k)) / Ts`` of the simulated joint angles (as
the camera's twist is measured from its poses), the accelerations the changes of those
speeds from one period to the next over ``Ts``; both as a fraction of each joint's
limit. Units: rad, s; margins in degrees.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sim.robots import RobotSpec, robot_spec


@dataclass(frozen=True)
class JointMotion:
    """The largest demands a run made of the arm's joints.

    Attributes:
        speed_ratio: Largest period-average joint speed over its speed limit.
        speed_joint: The joint that reached it (None: no motion measured).
        accel_ratio: Largest change of a period-average joint speed per period, over
            ``Ts`` and the joint's acceleration limit.
        accel_joint: The joint that reached it.
        margin_deg: Smallest distance (deg) of a limited joint from an end of its range
            (``inf``: no joint is limited).
        margin_joint: The joint that came nearest.
    """

    speed_ratio: float
    speed_joint: str | None
    accel_ratio: float
    accel_joint: str | None
    margin_deg: float
    margin_joint: str | None

    def as_dict(self) -> dict[str, float | str | None]:
        """JSON-ready (``inf`` and ``nan`` become None)."""
        return {
            k: None if isinstance(v, float) and not math.isfinite(v) else v
            for k, v in asdict(self).items()
        }


def joint_motion(q: ArrayLike, t: ArrayLike, robot: str | RobotSpec) -> JointMotion:
    """:class:`JointMotion` of joint angles ``q`` (K, n) rad sampled at times ``t`` (K,) s.

    Raises:
        ConfigError: ``q`` does not hold the arm's joints at every time, or ``t`` is not
            increasing.
    """
    arm = robot_spec(robot)
    q = np.asarray(q, dtype=float)
    t = np.asarray(t, dtype=float).reshape(-1)
    n = arm.n_joints
    if q.ndim != 2 or q.shape != (t.size, n) or not np.isfinite(q).all():
        raise ConfigError(f"q must hold {n} finite joint angles at each of {t.size} times")
    dt = np.diff(t)
    if np.any(~(dt > 0)):
        raise ConfigError("t must be increasing")
    names = arm.joint_names
    speed = np.diff(q, axis=0) / dt[:, None]  # (K-1, n): the period averages
    s_ratio, s_joint = _largest(np.abs(speed) / arm.speed_limit_array(), names)
    # a speed stands for its period's middle; the next one is a period later
    mid_dt = 0.5 * (dt[1:] + dt[:-1])
    accel = np.diff(speed, axis=0) / mid_dt[:, None]
    a_ratio, a_joint = _largest(np.abs(accel) / arm.accel_limit_array(), names)
    lim = arm.position_limits()
    room = np.minimum(q - lim[:, 0], lim[:, 1] - q)  # inf for an unlimited joint
    margin, m_joint = math.inf, None
    if room.size and np.isfinite(room).any():
        j = int(np.argmin(room.min(axis=0)))
        margin, m_joint = math.degrees(float(room[:, j].min())), names[j]
    return JointMotion(s_ratio, s_joint, a_ratio, a_joint, margin, m_joint)


def _largest(ratios: np.ndarray, names: tuple[str, ...]) -> tuple[float, str | None]:
    if ratios.size == 0:
        return 0.0, None
    k, j = np.unravel_index(int(np.argmax(ratios)), ratios.shape)
    return float(ratios[k, j]), names[int(j)]


__all__ = ["JointMotion", "joint_motion"]
