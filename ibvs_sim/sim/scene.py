"""The visual-servoing scene: an arm on a table, its wrist RGB-D camera, an AprilTag target.

The arm is a :class:`~ibvs_sim.sim.robots.RobotSpec` (by name or as a spec; the default
robot when omitted). World frame: origin on the table top, z up. The robot's base body
stands on the table at ``T_world_base`` (identity by default). The target is a mocap body,
so it can be moved while the simulation runs (:func:`set_tag_pose`).

The wrist camera's intrinsics are set here, from an :class:`~ibvs_sim.core.camera.Intrinsics`,
on the robot's camera body, whose frame is the camera's OpenCV frame.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz
from ibvs_sim.sim.cameras import add_pinhole_camera
from ibvs_sim.sim.lighting import add_soft_lighting
from ibvs_sim.sim.robots import DEFAULT_ROBOT, RobotSpec, robot_spec
from ibvs_sim.sim.target import TAG_BODY, TagSpec, add_tag

__all__ = [
    "CAMERA",
    "DEFAULT_Q",
    "DEFAULT_T_WORLD_BASE",
    "DEFAULT_T_WORLD_TAG",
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

#: Robot (name or spec) given to the functions below.
Robot = str | RobotSpec

#: Default base pose: the base body at the world origin, on the table top.
DEFAULT_T_WORLD_BASE: NDArray[np.float64] = np.eye(4)
#: Default target of the default robot (:attr:`RobotSpec.home_tag_pose`).
DEFAULT_T_WORLD_TAG: NDArray[np.float64] = robot_spec(DEFAULT_ROBOT).home_tag_pose_array()
#: Default joint angles (rad) of the default robot for the default base and target
#: (:attr:`RobotSpec.home_q`): the wrist camera looks straight down at the tag.
DEFAULT_Q: NDArray[np.float64] = np.array(robot_spec(DEFAULT_ROBOT).home_q)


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
    robot: Robot = DEFAULT_ROBOT,
) -> mujoco.MjSpec:
    """Assemble the scene as an uncompiled spec (add things to it, then ``.compile()``).

    Args:
        tag: Target description (default: 0.10 m tag, id 0).
        T_world_tag: Pose (4, 4) of the tag frame in the world (see :mod:`.target`), m.
        T_world_base: Pose (4, 4) of the robot's base body in the world, m.
        intrinsics: Wrist-camera intrinsics (also used by the overview camera).
        tag_mocap: Make the target a mocap body, movable at run time.
        robot: The arm (a name in :data:`~ibvs_sim.sim.robots.ROBOTS` or a spec).
    """
    arm = robot_spec(robot)
    tag = tag or TagSpec()
    T_world_tag = _check_T(T_world_tag, "T_world_tag")
    T_world_base = _check_T(T_world_base, "T_world_base")
    spec = mujoco.MjSpec.from_file(arm.mjcf_path())
    spec.modelname = f"ibvs_{arm.name}"
    base = spec.body(arm.base_body)
    base.pos = list(T_world_base[:3, 3])
    base.quat = _quat_wxyz(T_world_base[:3, :3])
    add_soft_lighting(spec, intrinsics)
    add_tag(spec, tag, T_world_tag[:3, 3], _quat_wxyz(T_world_tag[:3, :3]), mocap=tag_mocap)
    add_pinhole_camera(spec.body(arm.camera_body), CAMERA, intrinsics)
    add_pinhole_camera(
        spec.worldbody,
        OVERVIEW_CAMERA,
        intrinsics,
        pos=arm.overview_eye,
        R_body_cv=_look_at_R(arm.overview_eye, arm.overview_target),
    )
    return spec


def build_scene(*args: Any, **kwargs: Any) -> mujoco.MjModel:
    """Compile the scene; arguments as :func:`build_scene_spec`."""
    return build_scene_spec(*args, **kwargs).compile()


def set_joint_positions(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    q: ArrayLike,
    *,
    forward: bool = True,
    robot: Robot = DEFAULT_ROBOT,
) -> None:
    """Set the arm's joint angles ``q`` (n,) rad at rest and update kinematics.

    Joint velocities and the velocity-servo commands are zeroed too, so a teleported arm
    does not carry on with a stale command.
    """
    arm = robot_spec(robot)
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (arm.n_joints,) or not np.all(np.isfinite(q)):
        raise ConfigError(f"q must hold {arm.n_joints} finite joint angles (rad), got {q}")
    data.qpos[arm.qpos_indices(model)] = q
    data.qvel[arm.dof_indices(model)] = 0.0
    data.ctrl[arm.actuator_indices(model)] = 0.0
    if forward:
        mujoco.mj_forward(model, data)


def joint_positions(
    model: mujoco.MjModel, data: mujoco.MjData, robot: Robot = DEFAULT_ROBOT
) -> NDArray[np.float64]:
    """The arm's joint angles (n,) rad."""
    return data.qpos[robot_spec(robot).qpos_indices(model)].copy()


def reset_scene(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    q: ArrayLike | None = None,
    robot: Robot = DEFAULT_ROBOT,
) -> mujoco.MjData:
    """Reset ``data`` to the model defaults with the arm at ``q`` (the robot's
    :attr:`~ibvs_sim.sim.robots.RobotSpec.home_q` when None) and at rest; returns ``data``."""
    arm = robot_spec(robot)
    mujoco.mj_resetData(model, data)
    set_joint_positions(model, data, arm.home_q if q is None else q, robot=arm)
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


def base_pose(model: mujoco.MjModel, robot: Robot = DEFAULT_ROBOT) -> NDArray[np.float64]:
    """Pose ``T_world_base`` (4, 4) of the robot's base body in the compiled model."""
    bid = model.body(robot_spec(robot).base_body).id
    q = quat_wxyz_to_xyzw(model.body_quat[bid])
    return make_T(Rotation.from_quat(q).as_matrix(), model.body_pos[bid])
