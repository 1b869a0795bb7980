"""From an image-space task to a robot state: target pose, initial camera pose, initial q.

The scenario gives the features the camera must see at t = 0. The camera pose relative
to the tag that projects the tag corners onto them is found by PnP; the target's world
pose is given; the joint angles that put the wrist camera there are found by
least squares on the arm's kinematics (its closed-form ones where the robot spec has them,
MuJoCo's otherwise), seeded by ``robot.q_seed``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ibvs_sim.core.errors import OutOfReachError, ScenarioError
from ibvs_sim.core.frames import inv_T, make_T, se3_log
from ibvs_sim.core.pose import pose_from_features
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.arm_bounds import camera_reach_m
from ibvs_sim.experiment.scenario import Scenario, TargetConfig
from ibvs_sim.sim.kinematics import arm_kinematics
from ibvs_sim.sim.robots import DEFAULT_ROBOT, CameraKinematics, RobotSpec, robot_spec

#: Largest pose residual (twist norm, m and rad) accepted for the initial configuration.
REACH_TOL = 1e-6


def target_pose(target: TargetConfig) -> NDArray[np.float64]:
    """``T_world_tag`` (4, 4) of a target configuration."""
    R = Rotation.from_euler("xyz", target.rpy_deg, degrees=True).as_matrix()
    return make_T(R, target.position_m)


def camera_pose_for_features(
    scenario: Scenario, features_px: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``T_tag_cam`` (4, 4): the camera pose whose view of the tag best matches the features."""
    T_cam_tag = pose_from_features(
        features_px, corners_in_tag(scenario.target.side_m), scenario.intrinsics
    )
    return inv_T(T_cam_tag)


def camera_kinematics(robot: str | RobotSpec = DEFAULT_ROBOT) -> CameraKinematics:
    """``q -> T_base_cam`` (4, 4) of an arm: its closed-form kinematics, or MuJoCo's."""
    arm = robot_spec(robot)
    if arm.camera_kinematics is not None:
        return arm.camera_kinematics
    chain = arm_kinematics(arm)
    return lambda q, T_world_base=None: chain.camera_poses(np.asarray(q)[None])[0]


def solve_joint_angles(
    T_world_cam: NDArray[np.float64],
    q_seed: NDArray[np.float64],
    T_world_base: NDArray[np.float64] | None = None,
    q_bounds: tuple[float, float] | NDArray[np.float64] | None = None,
    robot: str | RobotSpec = DEFAULT_ROBOT,
) -> NDArray[np.float64]:
    """Joint angles (n,) that put the wrist camera's OpenCV frame at ``T_world_cam``.

    ``q_bounds``: ``(lower, upper)`` of every joint, or (n, 2) per joint (rad); None: the
    robot's joint ranges.

    Raises:
        ScenarioError: If the pose is out of the arm's reach from this seed.
    """
    arm = robot_spec(robot)
    fk_camera = camera_kinematics(arm)
    T_base_cam = T_world_cam if T_world_base is None else inv_T(T_world_base) @ T_world_cam

    def residual(q: NDArray[np.float64]) -> NDArray[np.float64]:
        return se3_log(inv_T(fk_camera(q, None)) @ T_base_cam)

    if q_bounds is None:
        q_bounds = arm.range_array()
    bounds = q_bounds
    if isinstance(q_bounds, np.ndarray) and q_bounds.ndim == 2:
        bounds = (q_bounds[:, 0], q_bounds[:, 1])
    seed = np.clip(np.asarray(q_seed, dtype=float), *bounds)
    sol = least_squares(residual, seed, bounds=bounds, xtol=1e-14, ftol=1e-14)
    err = float(np.linalg.norm(sol.fun))
    if err > REACH_TOL:
        p = np.round(T_world_cam[:3, 3], 3).tolist()
        raise OutOfReachError(
            f"the camera pose at {p} m is out of the {arm.label}'s reach (pose error {err:.3g}); "
            "move the target (target.position_m) or change robot.q_seed"
        )
    return sol.x


def centre_revolutions(
    q: NDArray[np.float64],
    q_bounds: tuple[float | NDArray[np.float64], float | NDArray[np.float64]] = (
        -2 * np.pi,
        2 * np.pi,
    ),
) -> NDArray[np.float64]:
    """``q`` (rad) with each joint turned by whole revolutions (the same arm pose) toward
    the middle of its range, so that it can turn as far one way as the other; a turn that
    would leave the range is not made. ``q_bounds``: ``(lower, upper)``, scalars or one
    per joint (rad)."""
    q = np.asarray(q, dtype=float)
    lo, hi = q_bounds
    out = q - 2 * np.pi * np.round((q - 0.5 * (lo + hi)) / (2 * np.pi))
    return np.where((out >= lo) & (out <= hi), out, q)


def initial_state(scenario: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(T_world_tag, q0)`` that make the wrist camera see the scenario's initial features.

    Of the equivalent joint angles (whole revolutions apart), ``q0`` is the one nearest
    the middle of each joint's own range, inside it (:func:`centre_revolutions`).
    """
    T_world_tag = target_pose(scenario.target)
    T_tag_cam = camera_pose_for_features(scenario, scenario.initial_px)
    T_world_cam = T_world_tag @ T_tag_cam
    try:
        q0 = solve_joint_angles(
            T_world_cam, np.asarray(scenario.robot.q_seed), robot=scenario.robot.model
        )
    except OutOfReachError as exc:
        why = _unreachable(scenario, T_tag_cam, str(exc))
        kind = OutOfReachError if why.endswith(str(exc)) else ScenarioError
        raise kind(why) from exc
    ranges = robot_spec(scenario.robot.model).range_array()
    return T_world_tag, centre_revolutions(q0, (ranges[:, 0], ranges[:, 1]))


def _unreachable(scenario: Scenario, T_tag_cam: NDArray[np.float64], why: str) -> str:
    """The reach error of a scenario's start, with its file, blaming ``target.side_m``
    when the tag's size alone puts the camera beyond the arm's whole reach."""
    where = f"{scenario.path}: " if scenario.path else ""
    distance = float(np.linalg.norm(T_tag_cam[:3, 3]))
    arm = robot_spec(scenario.robot.model)
    reach = camera_reach_m(arm)
    side = scenario.target.side_m
    if distance > reach:
        return (
            f"{where}target.side_m = {side!r} is invalid: to see a tag of that side at "
            f"features.initial_px the camera must be {distance:.2f} m from it, farther than "
            f"the {arm.label} reaches ({reach:.2f} m from its shoulder); side_m is the side of "
            "the tag's black square in metres"
        )
    return f"{where}{why}"
