"""Forward kinematics and camera Jacobian of a serial arm, batched over configurations.

MuJoCo's kinematics evaluate one configuration per call; the workspace analysis solves
thousands at once. :class:`ChainKinematics` reads the arm's chain from its compiled model
(each body's pose in its parent, each hinge's axis and anchor, the camera site's pose in
its body), exactly as ``mj_kinematics`` composes them, and evaluates it on arrays of joint
angles with numpy. It agrees with ``mj_kinematics`` / ``mj_jacSite`` to rounding (a test
checks it on random configurations).

Frames: every pose is in the robot's base frame (its base body's frame), m; the camera
frame is the camera site's (the OpenCV camera frame); joint angles (N, n) rad in the
robot's joint order; twists ``[v; w]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T, quat_wxyz_to_xyzw
from ibvs_sim.sim.robots import DEFAULT_ROBOT, RobotSpec, robot_spec


def _T_from(pos: NDArray[np.float64], quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    return make_T(Rotation.from_quat(quat_wxyz_to_xyzw(quat_wxyz)).as_matrix(), pos)


@dataclass(frozen=True)
class _Link:
    """One body of the chain: its pose in its parent, and its arm joint (if any).

    A hinge turning by ``a`` about ``axis`` through ``anchor`` is the transform
    ``H0 + sin(a) H1 + cos(a) H2`` (Rodrigues), so the body's pose in its parent is
    ``T_parent H(a) = B[0] + sin(a) B[1] + cos(a) B[2]``: three constant matrices.
    """

    name: str
    T_parent: NDArray[np.float64]  # (4, 4)
    joint: int  # index in the robot's joint order, -1 for a rigid link
    axis: NDArray[np.float64]  # (3,) unit, in the body frame
    anchor: NDArray[np.float64]  # (3,) m, in the body frame
    q_ref: float  # the joint angle at which the body sits at T_parent (qpos0)

    @property
    def B(self) -> NDArray[np.float64]:
        """``T_parent H0``, ``T_parent H1``, ``T_parent H2`` (3, 4, 4) (see above)."""
        u, a = self.axis, self.anchor
        K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        K2 = K @ K
        H = np.zeros((3, 4, 4))
        H[0, :3, :3], H[0, :3, 3], H[0, 3, 3] = np.eye(3) + K2, -K2 @ a, 1.0
        H[1, :3, :3], H[1, :3, 3] = K, -K @ a
        H[2, :3, :3], H[2, :3, 3] = -K2, K2 @ a
        return self.T_parent @ H


class ChainKinematics:
    """The chain base body -> camera site of an arm in a compiled model.

    Args:
        model: A compiled model holding the arm (the scene, or the arm's MJCF alone).
        robot: The arm.

    Raises:
        ConfigError: The path from the base body to the camera holds a joint that is not
            one of the arm's hinges, or misses one of them.
    """

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec) -> None:
        self.robot = robot
        base = model.body(robot.base_body).id
        site = model.site(robot.camera_site).id
        path = []
        b = int(model.site_bodyid[site])
        while b != base:
            if b == 0:
                raise ConfigError(f"the camera site of {robot.name!r} is not below its base body")
            path.append(b)
            b = int(model.body_parentid[b])
        arm_joints = {int(j): i for i, j in enumerate(robot.joint_ids(model))}
        links = []
        for b in reversed(path):
            adr, num = int(model.body_jntadr[b]), int(model.body_jntnum[b])
            joints = list(range(adr, adr + num)) if num > 0 else []
            if len(joints) > 1 or any(
                j not in arm_joints or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
                for j in joints
            ):
                raise ConfigError(
                    f"body {model.body(b).name!r} of {robot.name!r}: the chain to the camera "
                    "must move by the arm's hinge joints only, one per body"
                )
            j = joints[0] if joints else -1
            links.append(
                _Link(
                    name=model.body(b).name,
                    T_parent=_T_from(model.body_pos[b], model.body_quat[b]),
                    joint=arm_joints[j] if j >= 0 else -1,
                    axis=np.array(model.jnt_axis[j]) if j >= 0 else np.zeros(3),
                    anchor=np.array(model.jnt_pos[j]) if j >= 0 else np.zeros(3),
                    q_ref=float(model.qpos0[model.jnt_qposadr[j]]) if j >= 0 else 0.0,
                )
            )
        order = [lk.joint for lk in links if lk.joint >= 0]
        if order != list(range(robot.n_joints)):
            raise ConfigError(
                f"{robot.name!r}: the joints between the base and the camera must be "
                f"{', '.join(robot.joint_names)} in that order"
            )
        self._links = links
        self._B = [lk.B if lk.joint >= 0 else None for lk in links]
        #: Names of the chain's bodies, base excluded, in order (the rows of :meth:`poses`).
        self.bodies: tuple[str, ...] = tuple(lk.name for lk in links)
        self._T_cam = _T_from(model.site_pos[site], model.site_quat[site])

    def poses(self, q: ArrayLike) -> NDArray[np.float64]:
        """Base-frame poses (N, B + 1, 4, 4) of the chain's bodies (:attr:`bodies`) and,
        last, of the camera, for joint angles ``q`` (N, n) rad."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        out = np.empty((n, len(self._links) + 1, 4, 4))
        T = np.broadcast_to(np.eye(4), (n, 4, 4))
        for i, (lk, B) in enumerate(zip(self._links, self._B, strict=True)):
            if B is None:
                T = T @ lk.T_parent
            else:
                angle = q[:, lk.joint] - lk.q_ref
                s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
                T = T @ (B[0] + s * B[1] + c * B[2])
            out[:, i] = T
        out[:, -1] = T @ self._T_cam
        return out

    def camera_poses(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_cam`` (N, 4, 4) for joint angles ``q`` (N, n) rad."""
        return self.poses(q)[:, -1]

    def camera_jacobian(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """Body Jacobian (N, 6, n) of the camera: ``[v; w]`` in the camera frame per unit qd.

        Args:
            poses: Output of :meth:`poses`.
        """
        links = [(i, lk) for i, lk in enumerate(self._links) if lk.joint >= 0]
        frames = poses[:, [i for i, _ in links]]  # (N, n, 4, 4): the joints' bodies
        R = frames[..., :3, :3]
        axes = np.einsum("nkij,kj->nki", R, np.array([lk.axis for _, lk in links]))
        anchors = frames[..., :3, 3] + np.einsum(
            "nkij,kj->nki", R, np.array([lk.anchor for _, lk in links])
        )
        cam = poses[:, -1]
        Jv = np.cross(axes, cam[:, None, :3, 3] - anchors)  # (N, n, 3), base frame
        Rt = np.swapaxes(cam[:, :3, :3], 1, 2)
        J = np.empty((poses.shape[0], 6, len(links)))
        J[:, :3] = Rt @ np.swapaxes(Jv, 1, 2)
        J[:, 3:] = Rt @ np.swapaxes(axes, 1, 2)
        return J

    def origins(self, poses: NDArray[np.float64], bodies: tuple[str, ...]) -> NDArray[np.float64]:
        """Base-frame origins (N, len(bodies), 3) of some chain bodies, m."""
        try:
            idx = [self.bodies.index(b) for b in bodies]
        except ValueError:
            raise ConfigError(
                f"{self.robot.name!r}: bodies {bodies} must be on the chain {self.bodies}"
            ) from None
        return poses[:, idx][..., :3, 3]


def arm_kinematics(robot: str | RobotSpec = DEFAULT_ROBOT) -> ChainKinematics:
    """The kinematics of an arm read from its MJCF file alone (its base frame at the world
    origin); built once per robot."""
    return _arm_kinematics(robot_spec(robot))


@lru_cache(maxsize=8)
def _arm_kinematics(arm: RobotSpec) -> ChainKinematics:
    return ChainKinematics(mujoco.MjModel.from_xml_path(arm.mjcf_path()), arm)


def manipulability_batch(J: NDArray[np.float64]) -> NDArray[np.float64]:
    """Yoshikawa manipulability ``sqrt(det(J J^T))`` (N,) of Jacobians (N, 6, n)."""
    return np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, 1, 2)), 0.0))


__all__ = ["ChainKinematics", "arm_kinematics", "manipulability_batch"]
