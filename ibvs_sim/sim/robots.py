"""Robots as values: an arm's MJCF file, the names in it, its limits and its default set-up.

A :class:`RobotSpec` is all the simulation, the IK, the servo, the set-up and the workspace
analysis know of an arm (mink's ``Configuration`` wraps any ``MjModel`` the same way):
nothing else in the package names a particular robot. :data:`ROBOTS` holds the shipped
ones by name; a scenario picks one with ``[robot] model = "ur3"``.

Frames: the base body's frame is the robot's base frame; the camera site's frame is the
wrist camera's OpenCV frame (x right, y down, z along the optical axis). Joint angles in
rad, in :attr:`RobotSpec.joint_names` order; speeds rad/s, accelerations rad/s^2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T
from ibvs_sim.sim import dh_tables, ur3_dh
from ibvs_sim.utils.resources import asset_path

#: Analytic forward kinematics: ``(q (n,) rad, T_world_base (4, 4) or None) -> T_world_cam``.
CameraKinematics = Callable[[ArrayLike, "ArrayLike | None"], NDArray[np.float64]]


@dataclass(frozen=True)
class RobotSpec:
    """One arm, as data.

    Attributes:
        name: Registry key (``[robot] model`` in a scenario).
        label: Name for people (messages, titles).
        mjcf: Asset file of the arm, its table and camera mount (``assets/``).
        joint_names: Hinge joints in kinematic order; each has one velocity actuator.
        joint_ranges: Position range ``(lower, upper)`` of each joint (rad), as in the MJCF.
        limited: Whether each joint's range is enforced (a continuous joint is not).
        speed_limits: Joint speed limits (rad/s).
        accel_limits: Joint acceleration limits of the velocity commands (rad/s^2).
        base_body: Body whose frame is the robot's base frame.
        flange_site: Site at the tool flange.
        camera_body: Body that carries the wrist camera (its frame is the camera's OpenCV
            frame).
        camera_site: Site at the camera body's frame.
        q_seed: Default seed of the set-up's inverse kinematics (rad): it picks the arm's
            branch (elbow up, wrist down, ...).
        home_q: Joint angles (rad) of the default set-up: the camera looks straight down at
            the default tag (:attr:`home_tag_pose`).
        home_tag_pose: Default target pose ``T_world_tag`` (4, 4) (m), for :attr:`home_q`.
        target_position_m: The default set-up's tag position (m, world; the base stands at
            the world origin): a scenario's ``target.position_m`` when it gives none.
        target_rpy_deg: The default set-up's tag orientation (deg, fixed axes x-y-z): a
            scenario's ``target.rpy_deg`` when it gives none. The set-up (with
            :attr:`q_seed`) is chosen by the workspace analysis (``tools/choose_setup.py``).
        clearance_bodies: Bodies whose origins the workspace analysis keeps above the table
            top (with the camera), those the arm's motion can bring down to it.
        camera_kinematics: Closed-form forward kinematics of the camera, when the arm has one
            (the set-up's least squares then uses it; MuJoCo's kinematics otherwise).
        camera_lever_arms: Upper bounds (n,) m of the camera's distance from each joint's
            axis over every configuration, when known (they bound how fast and how far
            the camera can go: :mod:`ibvs_sim.experiment.arm_bounds`).
        branch_joints: ``(name, index)`` of the joints whose sign (of ``sin``) tells the
            arm's IK branches apart, for their labels (a UR: elbow and wrist 2; the Panda:
            joint 2, the shoulder's lean, and joint 6, the wrist's bend).
        overview_eye: Position (m, world) of the scene's overview camera.
        overview_target: Point (m, world) the overview camera looks at: with
            :attr:`overview_eye`, it frames this arm at its set-ups.
    """

    name: str
    label: str
    mjcf: str
    joint_names: tuple[str, ...]
    joint_ranges: tuple[tuple[float, float], ...]
    limited: tuple[bool, ...]
    speed_limits: tuple[float, ...]
    accel_limits: tuple[float, ...]
    base_body: str
    flange_site: str
    camera_body: str
    camera_site: str
    q_seed: tuple[float, ...]
    home_q: tuple[float, ...]
    home_tag_pose: tuple[tuple[float, ...], ...]
    target_position_m: tuple[float, float, float] = (0.543, 0.0, 0.042)
    target_rpy_deg: tuple[float, float, float] = (31.576, 18.702, -87.951)
    clearance_bodies: tuple[str, ...] = ()
    camera_kinematics: CameraKinematics | None = None
    camera_lever_arms: Callable[[], NDArray[np.float64]] | None = None
    branch_joints: tuple[tuple[str, int], ...] = (("elbow", 2), ("wrist", 4))
    overview_eye: tuple[float, float, float] = (0.95, -0.55, 0.55)
    overview_target: tuple[float, float, float] = (0.12, 0.05, 0.15)

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        for key in ("joint_ranges", "limited", "speed_limits", "accel_limits", "q_seed", "home_q"):
            if len(getattr(self, key)) != n:
                raise ConfigError(f"robot {self.name!r}: {key} must have {n} entries")
        if any(not 0 <= j < n for _, j in self.branch_joints):
            raise ConfigError(f"robot {self.name!r}: branch_joints index outside 0..{n - 1}")
        if np.any(np.asarray(self.speed_limits) <= 0) or np.any(np.asarray(self.accel_limits) <= 0):
            raise ConfigError(f"robot {self.name!r}: speed and acceleration limits must be > 0")

    # ------------------------------------------------------------------ values

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)

    def mjcf_path(self) -> str:
        """Path of the arm's MJCF file."""
        return str(asset_path(self.mjcf))

    def speed_limit_array(self) -> NDArray[np.float64]:
        """Joint speed limits (n,) rad/s."""
        return np.array(self.speed_limits, dtype=float)

    def accel_limit_array(self) -> NDArray[np.float64]:
        """Joint acceleration limits (n,) rad/s^2."""
        return np.array(self.accel_limits, dtype=float)

    def range_array(self) -> NDArray[np.float64]:
        """Joint ranges (n, 2) rad, ``[lower, upper]`` per joint."""
        return np.array(self.joint_ranges, dtype=float)

    def position_limits(self) -> NDArray[np.float64]:
        """Enforced position limits (n, 2) rad: the ranges, +-inf for unlimited joints."""
        return np.where(np.array(self.limited)[:, None], self.range_array(), [[-np.inf, np.inf]])

    def home_tag_pose_array(self) -> NDArray[np.float64]:
        """:attr:`home_tag_pose` as a (4, 4) array ``T_world_tag``."""
        return np.array(self.home_tag_pose, dtype=float)

    # ------------------------------------------------------------------ indices in a model

    def joint_ids(self, model: mujoco.MjModel) -> NDArray[np.intp]:
        """Ids (n,) of the arm's joints in a compiled model."""
        return np.array([model.joint(j).id for j in self.joint_names], dtype=np.intp)

    def qpos_indices(self, model: mujoco.MjModel) -> NDArray[np.intp]:
        """Indices (n,) of the arm's joints in ``data.qpos``."""
        return np.array([model.joint(j).qposadr[0] for j in self.joint_names], dtype=np.intp)

    def dof_indices(self, model: mujoco.MjModel) -> NDArray[np.intp]:
        """Indices (n,) of the arm's joints in ``data.qvel`` (and every dof-sized array)."""
        return np.array([model.joint(j).dofadr[0] for j in self.joint_names], dtype=np.intp)

    def effort_limits(self, model: mujoco.MjModel) -> NDArray[np.float64]:
        """Joint effort limits (n,) N m: the upper actuator force bound of each joint."""
        return np.array(model.jnt_actfrcrange[self.joint_ids(model), 1], dtype=float)

    def actuator_indices(self, model: mujoco.MjModel) -> NDArray[np.intp]:
        """Indices (n,) of the velocity actuators in ``data.ctrl``, in joint order.

        Raises:
            ConfigError: A joint has no actuator, or more than one.
        """
        out = []
        for jid, name in zip(self.joint_ids(model), self.joint_names, strict=True):
            hits = np.flatnonzero(
                (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
                & (model.actuator_trnid[:, 0] == jid)
            )
            if hits.size != 1:
                raise ConfigError(f"joint {name!r} needs exactly one actuator, found {hits.size}")
            out.append(int(hits[0]))
        return np.array(out, dtype=np.intp)


#: The bodies and sites every shipped arm's MJCF names alike (``tools/make_arm_mjcf.py``).
_MOUNT_NAMES: dict[str, str] = {
    "base_body": "base",
    "flange_site": "flange_site",
    "camera_body": "camera_mount",
    "camera_site": "camera_site",
}


def _ur3() -> RobotSpec:
    two_pi = 6.283185307179586
    pi = 3.141592653589793
    return RobotSpec(
        name="ur3",
        label="UR3",
        mjcf="ur3.xml",
        joint_names=("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"),
        joint_ranges=((-two_pi, two_pi),) * 6,
        limited=(True, True, True, True, True, False),
        speed_limits=(pi, pi, pi, two_pi, two_pi, two_pi),
        accel_limits=(15.0,) * 6,
        **_MOUNT_NAMES,
        q_seed=(0.05, -1.93, -1.86, -0.34, 1.84, 0.19),
        # the wrist camera looks straight down at the default tag from 0.32 m above its face,
        # tag centred on the principal point and upright (R_tag_cam = diag(1, -1, -1)), elbow
        # up; a 0.10 m tag then fills the paper's desired 120 px square (solved on the DH
        # camera pose, ur3_dh.fk_camera)
        home_q=(
            2.962961755342,
            -1.579387595244,
            1.243151122636,
            -1.234559854188,
            -1.570796326795,
            -1.749427225042,
        ),
        # lying face up on the table (the 4 mm plate rests on z = 0), marker top toward +y
        home_tag_pose=tuple(map(tuple, make_T(np.eye(3), [0.30, 0.10, 0.004]))),
        clearance_bodies=("forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link", "flange"),
        camera_kinematics=ur3_dh.fk_camera,
        camera_lever_arms=ur3_dh.camera_lever_arms,
    )


def _ur5e() -> RobotSpec:
    t = dh_tables
    return RobotSpec(
        name="ur5e",
        label="UR5e",
        mjcf="ur5e.xml",
        joint_names=("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"),
        joint_ranges=t.UR5E_RANGES,
        limited=(True,) * 6,
        speed_limits=t.UR5E_SPEEDS,
        accel_limits=(15.0,) * 6,
        **_MOUNT_NAMES,
        q_seed=UR5E_Q_SEED,
        home_q=UR5E_HOME_Q,
        home_tag_pose=tuple(map(tuple, make_T(np.eye(3), UR5E_HOME_TAG))),
        target_position_m=UR5E_TARGET[0],
        target_rpy_deg=UR5E_TARGET[1],
        clearance_bodies=("link3", "link4", "link5", "link6", "flange"),
        camera_kinematics=t.ur5e_fk_camera,
        camera_lever_arms=t.UR5E.camera_lever_arms,
        overview_eye=LONG_ARM_OVERVIEW[0],
        overview_target=LONG_ARM_OVERVIEW[1],
    )


def _panda() -> RobotSpec:
    t = dh_tables
    return RobotSpec(
        name="panda",
        label="Panda",
        mjcf="panda.xml",
        joint_names=tuple(f"joint{i}" for i in range(1, 8)),
        joint_ranges=t.PANDA_RANGES,
        limited=(True,) * 7,
        speed_limits=t.PANDA_SPEEDS,
        accel_limits=t.PANDA_ACCELS,
        **_MOUNT_NAMES,
        q_seed=PANDA_Q_SEED,
        home_q=PANDA_HOME_Q,
        home_tag_pose=tuple(map(tuple, make_T(np.eye(3), PANDA_HOME_TAG))),
        target_position_m=PANDA_TARGET[0],
        target_rpy_deg=PANDA_TARGET[1],
        clearance_bodies=("link4", "link5", "link6", "link7", "flange"),
        camera_kinematics=t.panda_fk_camera,
        camera_lever_arms=t.PANDA.camera_lever_arms,
        branch_joints=(("shoulder", 1), ("wrist", 5)),
        overview_eye=LONG_ARM_OVERVIEW[0],
        overview_target=LONG_ARM_OVERVIEW[1],
    )


UR5E_Q_SEED = (1.03, -1.52, -1.83, -2.46, 1.61, 1.23)
# home: the wrist camera 0.32 m straight above the face of a flat tag at HOME_TAG, as on
# the UR3 (solved by setup_pose.solve_joint_angles; the UR5e from the UR3's home, so
# elbow up and wrist down; the Panda from its ready pose, which picks its redundant angle)
UR5E_HOME_Q = (
    2.976128716449,
    -1.675816294115,
    1.937746664994,
    -1.832726697703,
    -1.570796326789,
    -1.736260263933,
)
UR5E_HOME_TAG = (0.45, 0.10, 0.004)
PANDA_Q_SEED = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
PANDA_HOME_Q = (
    0.156860994117,
    -0.22127911317,
    -0.023848064719,
    -2.446756693481,
    -0.006598065822,
    2.225527956122,
    0.137612097527,
)
PANDA_HOME_TAG = (0.45, 0.10, 0.004)
# the UR5e's set-up: tools/choose_setup.py --robot ur5e --maxiter 2 --popsize 4 (48
# placements scored on the workspace envelope); the Panda keeps the UR3's placement with
# its "ready" pose as the seed (the short search's placement left suite starts unreachable)
UR5E_TARGET = ((0.184, 0.0, 0.241), (-34.591, -56.142, -83.392))
PANDA_TARGET = ((0.543, 0.0, 0.042), (31.576, 18.702, -87.951))

# the overview camera further out and higher than the UR3's: it frames the arms' bodies
# at every start of the suite (reach 0.85 m against the UR3's 0.5 m)
LONG_ARM_OVERVIEW = ((1.3, -0.8, 0.8), (0.15, 0.05, 0.3))

#: The shipped robots by name.
ROBOTS: dict[str, RobotSpec] = {"ur3": _ur3(), "ur5e": _ur5e(), "panda": _panda()}
#: The robot of a scenario that names none.
DEFAULT_ROBOT = "ur3"


def robot_spec(robot: str | RobotSpec = DEFAULT_ROBOT) -> RobotSpec:
    """The spec of a robot given by name (a spec is returned as it is).

    Raises:
        ConfigError: The name is not in :data:`ROBOTS` (the message lists those that are).
    """
    if isinstance(robot, RobotSpec):
        return robot
    try:
        return ROBOTS[robot]
    except (KeyError, TypeError):
        raise ConfigError(f"robot {robot!r} is unknown; valid: {', '.join(ROBOTS)}") from None


__all__ = ["DEFAULT_ROBOT", "ROBOTS", "CameraKinematics", "RobotSpec", "robot_spec"]
