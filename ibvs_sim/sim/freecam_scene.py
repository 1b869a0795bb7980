"""A free-flying camera looking at the AprilTag target: no robot, exact camera pose.

Used to test perception against ground truth and to learn or tune without the arm.
The camera rides a mocap body ``camera_rig`` whose frame *is* the OpenCV camera frame.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.frames import quat_xyzw_to_wxyz
from ibvs_sim.sim.cameras import add_pinhole_camera
from ibvs_sim.sim.lighting import add_soft_lighting
from ibvs_sim.sim.target import TagSpec, add_tag

CAMERA = "freecam"
RIG_BODY = "camera_rig"


def build_freecam_spec(
    tag: TagSpec | None = None, intrinsics: Intrinsics = PAPER_INTRINSICS
) -> mujoco.MjSpec:
    """The scene as an uncompiled spec: the tag at the world origin (face up), a mocap camera."""
    tag = tag or TagSpec()
    spec = mujoco.MjSpec()
    spec.modelname = "ibvs_freecam"
    add_soft_lighting(spec, intrinsics)
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2.0, 2.0, 0.05],
        pos=[0.0, 0.0, -0.05],
        rgba=[0.35, 0.37, 0.40, 1.0],
    )
    add_tag(spec, tag)
    rig = spec.worldbody.add_body(name=RIG_BODY, mocap=True, pos=[0.0, 0.0, 0.4])
    add_pinhole_camera(rig, CAMERA, intrinsics)
    return spec


def build_freecam_model(
    tag: TagSpec | None = None, intrinsics: Intrinsics = PAPER_INTRINSICS
) -> mujoco.MjModel:
    """Compile :func:`build_freecam_spec`."""
    return build_freecam_spec(tag, intrinsics).compile()


def set_camera_pose(model: mujoco.MjModel, data: mujoco.MjData, T_world_cv: ArrayLike) -> None:
    """Place the camera (OpenCV frame pose in the world, 4x4) and update kinematics."""
    T = np.asarray(T_world_cv, dtype=float)
    mid = model.body(RIG_BODY).mocapid[0]
    data.mocap_pos[mid] = T[:3, 3]
    data.mocap_quat[mid] = quat_xyzw_to_wxyz(Rotation.from_matrix(T[:3, :3]).as_quat())
    mujoco.mj_forward(model, data)
