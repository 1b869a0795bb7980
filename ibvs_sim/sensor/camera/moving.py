"""A camera moving at a constant twist through a frame: ``scene_at`` for the free camera.

``T_world_cam(t) = T0 @ exp(t * twist)`` with the twist ``(v, w)`` in the camera's own OpenCV
frame (m/s, rad/s), as a body twist. Used by ``ibvs-sim render --camera-twist``, the
camera tests and the motion study.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.frames import se3_exp


def pose_at(T0: ArrayLike, twist: ArrayLike, t: float) -> NDArray[np.float64]:
    """``T0 @ exp(t * twist)`` (4, 4): the camera pose after ``t`` s at the body ``twist``."""
    return np.asarray(T0, dtype=float) @ se3_exp(float(t) * np.asarray(twist, dtype=float))


def moving_scene(
    data: mujoco.MjData,
    place: Callable[[mujoco.MjData, NDArray[np.float64]], None],
    T0: ArrayLike,
    twist: ArrayLike,
    t_ref: float = 0.0,
) -> Callable[[float], mujoco.MjData]:
    """``scene_at(t)``: ``data`` with the camera placed (``place(data, pose)``, which also
    forwards the kinematics) at ``pose_at(T0, twist, t - t_ref)``."""
    T0 = np.asarray(T0, dtype=float)
    xi = np.asarray(twist, dtype=float)

    def scene_at(t: float) -> mujoco.MjData:
        place(data, pose_at(T0, xi, t - t_ref))
        return data

    return scene_at


__all__ = ["moving_scene", "pose_at"]
