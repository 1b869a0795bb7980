"""What the UR3 can do at all: the fastest its wrist camera can move and how far it reaches.

Both are upper bounds from the arm's geometry (the DH table of :mod:`ibvs_sim.sim.ur3_dh`
and the camera's offset on the flange) and its joint speed limits (the MJCF's, read by
:func:`ibvs_sim.sim.ur3.joint_speed_limits`), valid in every configuration:

* **lever arms**: the camera's distance from joint i's axis is at most the length of the
  chain beyond that axis, ``r_i = |a_i| + sum_{j>i} (|d_j| + |a_j|) + |p_cam|`` (``d_i``
  runs along axis i itself and adds nothing; for the last joint only the camera's offset
  across the flange's axis counts);
* **camera speed**: with every joint at its speed limit ``qd_i`` and every lever arm at its
  longest, ``|v| <= sum_i qd_i r_i`` (m/s) and ``|w| <= sum_i qd_i`` (rad/s). No
  configuration moves the camera faster, so a per-component speed bound above these can
  never be reached: a scenario asking for one is refused;
* **reach**: the camera is at most ``r_2`` (the chain beyond the shoulder) from the
  shoulder joint.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.sim.ur3_dh import DH_A, DH_D, P_FLANGE_CAM


def lever_arms() -> NDArray[np.float64]:
    """Upper bounds (6,) m of the camera's distance from each joint's axis."""
    cam = float(np.linalg.norm(P_FLANGE_CAM))
    out = np.empty(6)
    for i in range(6):
        beyond = sum(abs(DH_D[j]) + abs(DH_A[j]) for j in range(i + 1, 6))
        out[i] = abs(DH_A[i]) + beyond + cam
    # the last joint turns about the flange's z: only the camera's offset across it counts
    out[5] = abs(DH_A[5]) + float(np.hypot(P_FLANGE_CAM[0], P_FLANGE_CAM[1]))
    return out


@lru_cache(maxsize=1)
def joint_speed_limits() -> tuple[float, ...]:
    """The UR3's joint speed limits (6,) rad/s, as the simulation uses them."""
    import mujoco

    from ibvs_sim.sim.ur3 import joint_speed_limits as read
    from ibvs_sim.sim.ur3 import ur3_xml_path

    return tuple(float(x) for x in read(mujoco.MjModel.from_xml_path(ur3_xml_path())))


def camera_speed_limits() -> tuple[float, float]:
    """``(linear m/s, angular rad/s)``: no configuration of the UR3 moves the camera faster."""
    qd = np.asarray(joint_speed_limits())
    return float(qd @ lever_arms()), float(qd.sum())


def camera_reach_m() -> float:
    """How far (m) the camera can be from the shoulder joint (the base joint's frame 1)."""
    return float(lever_arms()[1])


__all__ = ["camera_reach_m", "camera_speed_limits", "joint_speed_limits", "lever_arms"]
