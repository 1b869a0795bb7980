"""An arm in its MuJoCo scene as a plant: camera twist -> IK -> velocity servo -> physics.

The plant owns the simulation's ``MjModel`` and ``MjData`` (the arm, the table, the wrist
camera and the tag target), the :class:`~ibvs_sim.sim.servo.VelocityServo` and the
:class:`~ibvs_sim.sim.ik.CameraTwistIK` (which keeps its own ``MjData``). One
:meth:`ArmPlant.act` turns a camera twist into joint velocities (scaled uniformly when the
joint speed or acceleration limits cannot realize it) and holds them for one period of
physics (2 ms steps).

Frames: world (table top z = 0, z up); the camera's OpenCV frame (the robot's camera
site); twists ``[v; w]`` in the camera frame, m/s and rad/s; joint angles rad in the
robot's joint order.

A hand-eye calibration error (:meth:`ArmPlant.set_mount_error`) makes the commanded
twists, the reported realized twists and the controllers' camera Jacobians those of the
*believed* camera frame, rigidly attached to the flange beside the true one; the measured
twist and the camera pose stay the true camera's. A state history
(:meth:`ArmPlant.keep_history`) keeps the scene of every physics step, for a camera that
takes its frames between the control steps.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.arm import ArmState
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.frames import (
    T_world_cv_from_mjcam,
    adjoint,
    body_twist_between,
    inv_T,
    make_T,
    transform_points,
)
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.plant.plant import Actuation
from ibvs_sim.plant.state_history import StateHistory, TargetAt
from ibvs_sim.sim.clearance import Clearance
from ibvs_sim.sim.ik import CameraTwistIK, IkConfig
from ibvs_sim.sim.robots import RobotSpec
from ibvs_sim.sim.scene import CAMERA, build_scene, set_joint_positions, set_tag_pose
from ibvs_sim.sim.servo import VelocityServo
from ibvs_sim.sim.target import TAG_BODY, TagSpec
from ibvs_sim.utils.loop_timer import IK, PHYSICS, LoopTimer


class ArmPlant:
    """The arm, its scene, its servo and its IK, behind :class:`~ibvs_sim.plant.plant.Plant`.

    Args:
        robot: The arm.
        model: Its compiled scene (:func:`ibvs_sim.sim.scene.build_scene` with this robot).
        tag: The target in the scene.
        Ts: Control period (s), a multiple of the physics step.
        ik: IK settings.
        lookahead_s: Look-ahead time of :attr:`ArmState.jacobian_ahead` (s).
    """

    def __init__(
        self,
        robot: RobotSpec,
        model: mujoco.MjModel,
        tag: TagSpec,
        Ts: float,
        ik: IkConfig | None = None,
        lookahead_s: float = 0.0,
    ) -> None:
        self.robot = robot
        self.model = model
        self.data = mujoco.MjData(model)
        self.tag = tag
        self.Ts = float(Ts)
        self.servo = VelocityServo(model, self.data, robot=robot)
        self.servo.n_steps(self.Ts)  # Ts must be a multiple of the physics step
        self.speed_limits = robot.speed_limit_array()
        self.accel_limits = robot.accel_limit_array()
        self.position_limits = robot.position_limits()
        self.ik = CameraTwistIK.for_robot(model, robot, ik)
        self.lookahead_s = float(lookahead_s)
        self._site_id = model.site(robot.camera_site).id
        self._dof = robot.dof_indices(model)
        self._cam_id = model.camera(CAMERA).id
        self._tag_id = model.body(TAG_BODY).id
        self._tag_corners = corners_in_tag(tag.side_m)
        self.clearance = Clearance(model, robot)
        c = self.ik.config
        self._m_floor = c.manipulability_floor
        self._m_floor_at_rest = min(c.manipulability_threshold, c.manipulability_floor)
        #: Told when the IK and the physics of each period end (None: not timed).
        self.timer: LoopTimer | None = None
        #: The scene at past times (None: not kept; :meth:`keep_history`).
        self.history: StateHistory | None = None
        # twist maps of a hand-eye error: believed frame -> true camera frame, and back
        self._to_true: NDArray[np.float64] | None = None
        self._to_believed: NDArray[np.float64] | None = None

    @classmethod
    def build(
        cls,
        robot: RobotSpec,
        tag: TagSpec,
        T_world_tag: ArrayLike,
        intrinsics: Intrinsics,
        Ts: float,
        ik: IkConfig | None = None,
        lookahead_s: float = 0.0,
    ) -> ArmPlant:
        """Assemble the scene (tag at ``T_world_tag`` (4, 4), wrist camera ``intrinsics``)
        and the plant around it."""
        model = build_scene(tag, T_world_tag, intrinsics=intrinsics, robot=robot)
        return cls(robot, model, tag, Ts, ik, lookahead_s)

    def keep_history(self, target_at: TargetAt | None = None) -> StateHistory:
        """Keep the state of every physics step from the next :meth:`reset` on (see
        :mod:`ibvs_sim.plant.state_history`; ``target_at``: the target's pose at a time,
        None: the poses :meth:`set_target_pose` sets)."""
        self.history = StateHistory(self.model, target_at)
        self.servo.on_substep = self.history.record
        return self.history

    def set_mount_error(self, T_cam_believed: ArrayLike | None) -> None:
        """The believed camera frame in the true one (4, 4), a hand-eye calibration error
        (None or the identity: none). Commands, realized twists and the arm state's
        Jacobians are then the believed frame's (module docstring)."""
        if T_cam_believed is None or np.array_equal(T_cam_believed, np.eye(4)):
            self._to_true = self._to_believed = None
            return
        T = np.asarray(T_cam_believed, dtype=float)
        self._to_true = adjoint(T)
        self._to_believed = adjoint(inv_T(T))

    # ------------------------------------------------------------------ state

    def reset(self, q0: ArrayLike, T_world_tag: ArrayLike) -> None:
        """Back to rest: the model's defaults, the target at ``T_world_tag`` (4, 4), the
        joints at ``q0`` (n,) rad, the IK's last joint velocity zero."""
        mujoco.mj_resetData(self.model, self.data)
        set_tag_pose(self.model, self.data, T_world_tag)
        set_joint_positions(self.model, self.data, q0, robot=self.robot)
        self.ik.reset()
        if self.history is not None:
            self.history.reset(self.data, T_world_tag)

    @property
    def q(self) -> NDArray[np.float64]:
        """Joint angles (n,) rad now (a copy)."""
        return self.servo.q

    def camera_pose(self) -> NDArray[np.float64]:
        """``T_world_cam`` (4, 4) of the wrist camera's OpenCV frame now."""
        return T_world_cv_from_mjcam(
            self.data.cam_xpos[self._cam_id], self.data.cam_xmat[self._cam_id]
        )

    def set_target_pose(self, T_world_tag: ArrayLike) -> None:
        """Move the target to ``T_world_tag`` (4, 4) and update the kinematics."""
        set_tag_pose(self.model, self.data, T_world_tag)
        if self.history is not None and self.history.target_at is None:
            self.history.set_target(self.history.newest_s, T_world_tag)

    def target_pose(self) -> NDArray[np.float64]:
        """``T_world_tag`` (4, 4) of the target now."""
        d = self.data
        return make_T(d.xmat[self._tag_id].reshape(3, 3), d.xpos[self._tag_id])

    def exact_corners(self) -> NDArray[np.float64]:
        """The tag's corners p1..p4 (4, 3) in the camera's OpenCV frame now (m)."""
        T_cv_world = inv_T(self.camera_pose())
        # corners_world(model, data, side) with the tag's body and corners looked up once
        R = self.data.xmat[self._tag_id].reshape(3, 3)
        corners = self._tag_corners @ R.T + self.data.xpos[self._tag_id]
        return transform_points(T_cv_world, corners)

    def arm_state(self) -> ArmState:
        """The arm now: camera Jacobian (OpenCV frame) here and one look-ahead time on
        at the last joint velocities, those velocities, limits, manipulability."""
        q = self.servo.q
        ik = self.ik
        # the IK's kinematics at q (the same numbers as the simulation's state at q), which
        # its solve at this q reuses
        J = ik.kinematics(q).jacobian[:, self._dof]
        m, grad = ik.manipulability_and_gradient(q)
        qd = ik.last_joint_velocity
        J_ahead = ik.jacobian_at(q + qd * self.lookahead_s)[:, self._dof]
        if self._to_believed is not None:
            J, J_ahead = self._to_believed @ J, self._to_believed @ J_ahead
        near = self.clearance.rows(self.data)
        C, dist = (None, None) if near is None else near
        w = ik.joint_weights(q)
        return ArmState.unchecked(
            J,
            qd,
            self.speed_limits,
            self.accel_limits,
            manipulability=m,
            manipulability_gradient=grad,
            manipulability_min=self._m_floor,
            manipulability_min_at_rest=self._m_floor_at_rest,
            joint_positions=q,
            position_limits=self.position_limits,
            jacobian_ahead=J_ahead,
            lookahead_s=self.lookahead_s,
            clearance_rates=C,
            clearances=dist,
            joint_weights=None if w is None else w[self._dof],
        )

    # ------------------------------------------------------------------ motion

    def act(self, twist_cv: ArrayLike, dt: float) -> Actuation:
        """Realise a camera twist (6,) for ``dt`` s: the IK's joint velocities, then ``dt``
        of physics (see the module docstring). With a mount error the twist and the
        realized one are the believed camera frame's, the measured one the true camera's."""
        T0 = self.camera_pose()
        ik = self.ik
        if self._to_true is not None:
            twist_cv = self._to_true @ np.asarray(twist_cv, dtype=float)
        qdot = ik.solve(self.servo.q, twist_cv, dt)
        timer = self.timer
        if timer is not None:
            timer.mark(IK)
        applied = self.servo.step(qdot, dt)
        if timer is not None:
            timer.mark(PHYSICS)
        realized, held = ik.last_twist_realized, ik.last_twist_held
        if self._to_believed is not None:
            realized, held = self._to_believed @ realized, self._to_believed @ held
        return Actuation(
            qdot=applied,
            twist_measured=body_twist_between(T0, self.camera_pose(), dt),
            twist_realized=realized,
            twist_held=held,
            scale=ik.last_scale,
            limiting_joint=ik.last_limiting_joint,
            manipulability=ik.last_manipulability,
        )


__all__ = ["ArmPlant"]
