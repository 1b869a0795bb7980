"""The UR3 visual-servoing scene: arm on a table, wrist RGB-D camera, AprilTag target.

World frame: origin on the table top, z up. The robot base (DH frame 0) stands on the
table at ``T_world_base`` (identity by default). The target is a mocap body, so it can be
moved while the simulation runs (:func:`set_tag_pose`).

The wrist camera's intrinsics are set here, from an :class:`~ibvs_sim.core.camera.Intrinsics`,
on body ``camera_mount`` of ``assets/ur3.xml``, whose frame is the camera's OpenCV frame.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz
from ibvs_sim.sim.cameras import add_pinhole_camera
from ibvs_sim.sim.lighting import add_soft_lighting
from ibvs_sim.sim.target import TAG_BODY, TagSpec, add_tag
from ibvs_sim.sim.ur3 import (
    BASE_BODY,
    CAMERA_BODY,
    CAMERA_SITE,
    FLANGE_SITE,
    JOINT_NAMES,
    actuator_indices,
    dof_indices,
    qpos_indices,
    ur3_xml_path,
)

__all__ = [
    "CAMERA",
    "CAMERA_SITE",
    "DEFAULT_Q",
    "DEFAULT_T_WORLD_BASE",
    "DEFAULT_T_WORLD_TAG",
    "FLANGE_SITE",
    "JOINT_NAMES",
    "OVERVIEW_CAMERA",
    "VIEW_CAMERAS",
    "base_pose",
    "build_scene",
    "build_scene_spec",
    "joint_positions",
    "reset_scene",
    "set_joint_positions",
    "set_tag_pose",
    "tag_pose",
]

#: The wrist RGB-D camera (its frame is ``camera_site`` turned into MuJoCo's camera axes).
CAMERA = "wrist_cam"
#: A fixed camera in the world looking at the robot and the table (same intrinsics).
OVERVIEW_CAMERA = "overview"
#: The views a user can ask for by name (``render --camera``, the env's ``render_camera``).
VIEW_CAMERAS = {"wrist": CAMERA, "overview": OVERVIEW_CAMERA}

#: Default base pose: DH frame 0 at the world origin, on the table top.
DEFAULT_T_WORLD_BASE: NDArray[np.float64] = np.eye(4)
#: Default target: lying face up on the table (the 4 mm plate rests on z = 0), marker top
#: toward +y.
DEFAULT_T_WORLD_TAG: NDArray[np.float64] = make_T(np.eye(3), [0.30, 0.10, 0.004])
#: Default joint angles (rad) for the default base and target: the wrist camera looks
#: straight down at the tag from 0.32 m above its face, tag centred on the principal point
#: and upright (``R_tag_cam = diag(1, -1, -1)``), elbow up. A 0.10 m tag then fills the
#: paper's desired 120 px square. Found by solving the DH camera pose (ur3_dh.fk_camera).
DEFAULT_Q: NDArray[np.float64] = np.array(
    [
        2.962961755342,
        -1.579387595244,
        1.243151122636,
        -1.234559854188,
        -1.570796326795,
        -1.749427225042,
    ]
)

_OVERVIEW_EYE = (0.95, -0.55, 0.55)
_OVERVIEW_TARGET = (0.12, 0.05, 0.15)


def _quat_wxyz(R: ArrayLike) -> list[float]:
    return list(quat_xyzw_to_wxyz(Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()))


def _check_T(T: ArrayLike, name: str) -> NDArray[np.float64]:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{name} must be a finite 4x4 transform, got shape {T.shape}")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ConfigError(f"{name} last row must be [0, 0, 0, 1], got {T[3]}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ConfigError(f"{name} rotation block is not a proper rotation")
    return T


def _look_at_R(
    eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)
) -> NDArray[np.float64]:
    """Orientation (3, 3) of an OpenCV camera frame at ``eye`` looking at ``target``."""
    z = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def build_scene_spec(
    tag: TagSpec | None = None,
    T_world_tag: ArrayLike = DEFAULT_T_WORLD_TAG,
    T_world_base: ArrayLike = DEFAULT_T_WORLD_BASE,
    intrinsics: Intrinsics = PAPER_INTRINSICS,
    *,
    tag_mocap: bool = True,
) -> mujoco.MjSpec:
    """Assemble the scene as an uncompiled spec (add things to it, then ``.compile()``).

    Args:
        tag: Target description (default: 0.10 m tag, id 0).
        T_world_tag: Pose (4, 4) of the tag frame in the world (see :mod:`.target`), m.
        T_world_base: Pose (4, 4) of the robot base (DH frame 0) in the world, m.
        intrinsics: Wrist-camera intrinsics (also used by the overview camera).
        tag_mocap: Make the target a mocap body, movable at run time.
    """
    tag = tag or TagSpec()
    T_world_tag = _check_T(T_world_tag, "T_world_tag")
    T_world_base = _check_T(T_world_base, "T_world_base")
    spec = mujoco.MjSpec.from_file(ur3_xml_path())
    spec.modelname = "ibvs_ur3"
    base = spec.body(BASE_BODY)
    base.pos = list(T_world_base[:3, 3])
    base.quat = _quat_wxyz(T_world_base[:3, :3])
    add_soft_lighting(spec, intrinsics)
    add_tag(spec, tag, T_world_tag[:3, 3], _quat_wxyz(T_world_tag[:3, :3]), mocap=tag_mocap)
    add_pinhole_camera(spec.body(CAMERA_BODY), CAMERA, intrinsics)
    add_pinhole_camera(
        spec.worldbody,
        OVERVIEW_CAMERA,
        intrinsics,
        pos=_OVERVIEW_EYE,
        R_body_cv=_look_at_R(_OVERVIEW_EYE, _OVERVIEW_TARGET),
    )
    return spec


def build_scene(
    tag: TagSpec | None = None,
    T_world_tag: ArrayLike = DEFAULT_T_WORLD_TAG,
    T_world_base: ArrayLike = DEFAULT_T_WORLD_BASE,
    intrinsics: Intrinsics = PAPER_INTRINSICS,
    *,
    tag_mocap: bool = True,
) -> mujoco.MjModel:
    """Compile the scene; arguments as :func:`build_scene_spec`."""
    spec = build_scene_spec(tag, T_world_tag, T_world_base, intrinsics, tag_mocap=tag_mocap)
    return spec.compile()


def set_joint_positions(
    model: mujoco.MjModel, data: mujoco.MjData, q: ArrayLike, *, forward: bool = True
) -> None:
    """Set the arm's joint angles ``q`` (6,) rad at rest and update kinematics.

    Joint velocities and the velocity-servo commands are zeroed too, so a teleported arm
    does not carry on with a stale command.
    """
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (len(JOINT_NAMES),) or not np.all(np.isfinite(q)):
        raise ConfigError(f"q must hold 6 finite joint angles (rad), got {q}")
    data.qpos[qpos_indices(model)] = q
    data.qvel[dof_indices(model)] = 0.0
    data.ctrl[actuator_indices(model)] = 0.0
    if forward:
        mujoco.mj_forward(model, data)


def joint_positions(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    """The arm's joint angles (6,) rad."""
    return data.qpos[qpos_indices(model)].copy()


def reset_scene(
    model: mujoco.MjModel, data: mujoco.MjData, q: ArrayLike = DEFAULT_Q
) -> mujoco.MjData:
    """Reset ``data`` to the model defaults with the arm at ``q`` and at rest; returns ``data``."""
    mujoco.mj_resetData(model, data)
    set_joint_positions(model, data, q)
    return data


def set_tag_pose(
    model: mujoco.MjModel, data: mujoco.MjData, T_world_tag: ArrayLike, *, forward: bool = True
) -> None:
    """Move the (mocap) target to ``T_world_tag`` (4, 4); takes effect at the next step/forward."""
    T = _check_T(T_world_tag, "T_world_tag")
    mid = int(model.body(TAG_BODY).mocapid[0])
    if mid < 0:
        raise ConfigError("the tag is not a mocap body; build the scene with tag_mocap=True")
    data.mocap_pos[mid] = T[:3, 3]
    data.mocap_quat[mid] = _quat_wxyz(T[:3, :3])
    if forward:
        mujoco.mj_forward(model, data)


def tag_pose(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    """Current pose ``T_world_tag`` (4, 4) of the target (after forward kinematics)."""
    bid = model.body(TAG_BODY).id
    return make_T(data.xmat[bid].reshape(3, 3), data.xpos[bid])


def base_pose(model: mujoco.MjModel) -> NDArray[np.float64]:
    """Pose ``T_world_base`` (4, 4) of the robot base (DH frame 0) in the compiled model."""
    bid = model.body(BASE_BODY).id
    q = quat_wxyz_to_xyzw(model.body_quat[bid])
    return make_T(Rotation.from_quat(q).as_matrix(), model.body_pos[bid])
