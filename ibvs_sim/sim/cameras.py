"""Adding pinhole cameras with exact intrinsics to an MJCF spec."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.frames import R_MJCAM_CV, quat_xyzw_to_wxyz


def add_pinhole_camera(
    body: mujoco.MjsBody,
    name: str,
    intrinsics: Intrinsics,
    pos: ArrayLike = (0.0, 0.0, 0.0),
    R_body_cv: ArrayLike | None = None,
) -> mujoco.MjsCamera:
    """Add a camera whose compiled intrinsics equal ``intrinsics`` exactly.

    The sensor is 1 mm per pixel, so ``focalpixel`` and ``principalpixel`` are exact;
    the principal point offset maps OpenCV's pixel-centre convention onto MuJoCo's
    (``principalpixel = (W/2 - 0.5 - cx, H/2 - 0.5 - cy)``).

    Args:
        body: Body that carries the camera.
        name: Camera name.
        intrinsics: Target intrinsics (px).
        pos: Camera origin in the body frame (m).
        R_body_cv: Orientation (3, 3) of the OpenCV camera frame in the body frame;
            identity when omitted (optical axis along the body's +z).
    """
    R_body_cv = np.eye(3) if R_body_cv is None else np.asarray(R_body_cv, dtype=float)
    R_body_mj = R_body_cv @ R_MJCAM_CV
    quat = quat_xyzw_to_wxyz(Rotation.from_matrix(R_body_mj).as_quat())
    w, h = intrinsics.width, intrinsics.height
    return body.add_camera(
        name=name,
        pos=list(np.asarray(pos, dtype=float)),
        quat=list(quat),
        resolution=[w, h],
        sensor_size=[w * 1e-3, h * 1e-3],
        focal_pixel=[intrinsics.fx, intrinsics.fy],
        principal_pixel=[w / 2 - 0.5 - intrinsics.cx, h / 2 - 0.5 - intrinsics.cy],
    )
