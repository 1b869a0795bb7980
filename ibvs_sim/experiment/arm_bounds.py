"""What an arm can do at all: the fastest its wrist camera can move and how far it reaches.

Both are upper bounds from the arm's geometry (its spec's camera lever arms,
:attr:`~ibvs_sim.sim.robots.RobotSpec.camera_lever_arms`: from the arm's DH table
and the camera's offset on the flange) and its joint speed limits, valid in every
configuration:

* **lever arms** ``r_i``: the camera's distance from joint i's axis is at most ``r_i``;
* **camera speed**: with every joint at its speed limit ``qd_i`` and every lever arm at its
  longest, ``|v| <= sum_i qd_i r_i`` (m/s) and ``|w| <= sum_i qd_i`` (rad/s). No
  configuration moves the camera faster, so a per-component speed bound above these can
  never be reached: a scenario asking for one is refused;
* **reach**: the camera is at most ``r_2`` (the chain beyond the shoulder) from the
  shoulder joint.

A robot whose spec gives no lever arms has no such bounds (infinite).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sim.robots import DEFAULT_ROBOT, RobotSpec, robot_spec


def lever_arms(robot: str | RobotSpec = DEFAULT_ROBOT) -> NDArray[np.float64]:
    """Upper bounds (n,) m of the camera's distance from each joint's axis (inf: unknown)."""
    arm = robot_spec(robot)
    if arm.camera_lever_arms is None:
        return np.full(arm.n_joints, np.inf)
    return np.asarray(arm.camera_lever_arms(), dtype=float)


def joint_speed_limits(robot: str | RobotSpec = DEFAULT_ROBOT) -> tuple[float, ...]:
    """The arm's joint speed limits (n,) rad/s, as the simulation uses them."""
    return tuple(float(x) for x in robot_spec(robot).speed_limits)


def camera_speed_limits(robot: str | RobotSpec = DEFAULT_ROBOT) -> tuple[float, float]:
    """``(linear m/s, angular rad/s)``: no configuration of the arm moves the camera faster."""
    qd = np.asarray(joint_speed_limits(robot))
    return float(qd @ lever_arms(robot)), float(qd.sum())


def camera_reach_m(robot: str | RobotSpec = DEFAULT_ROBOT) -> float:
    """How far (m) the camera can be from the shoulder joint (the base joint's frame 1)."""
    return float(lever_arms(robot)[1])


__all__ = ["camera_reach_m", "camera_speed_limits", "joint_speed_limits", "lever_arms"]
