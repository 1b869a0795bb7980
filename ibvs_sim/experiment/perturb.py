"""Random initial conditions around a scenario, from a documented distribution.

The initial camera pose of a scenario (the one that sees its ``initial_px``) is moved by
a random body-frame displacement ``T_tag_cam0 @ exp([dp; dr])`` with every component of
``dp`` ~ N(0, sigma_t^2) (m) and of ``dr`` ~ N(0, sigma_r^2) (rad). A draw is kept when
all four corners project at least ``margin_px`` inside the output bounds and the arm can
reach the pose; otherwise it is drawn again. The result is a new set of initial features,
so a perturbed scenario is an ordinary scenario.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.frames import inv_T, se3_exp, transform_points
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.arm_bounds import camera_reach_m
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.setup_pose import camera_pose_for_features, solve_joint_angles, target_pose
from ibvs_sim.sim.robots import DEFAULT_ROBOT, robot_spec


@dataclass(frozen=True)
class PoseNoise:
    """Distribution of the initial camera pose around a scenario's.

    Attributes:
        sigma_t_m: Standard deviation of each translation component (m).
        sigma_r_deg: Standard deviation of each rotation-vector component (deg).
        margin_px: Features must start this far inside the output bounds (px).
        max_tries: Draws before giving up.
    """

    sigma_t_m: float = 0.03
    sigma_r_deg: float = 5.0
    margin_px: float = 10.0
    max_tries: int = 100

    def __post_init__(self) -> None:
        check_fields("PoseNoise", self, ("sigma_t_m", "sigma_r_deg", "margin_px"), ">= 0")
        check_fields("PoseNoise", self, ("max_tries",), "int >= 1")
        arm = robot_spec(DEFAULT_ROBOT)  # the scenarios' robot unless they name another
        reach = camera_reach_m(arm)
        if self.sigma_t_m > reach:
            raise ConfigError(
                f"PoseNoise.sigma_t_m={self.sigma_t_m!r} m exceeds the {arm.label}'s whole reach "
                f"({reach:.2f} m): nearly every draw would put the camera out of it"
            )
        if self.sigma_r_deg > 180.0:
            raise ConfigError(
                f"PoseNoise.sigma_r_deg={self.sigma_r_deg!r} must be <= 180 (a rotation "
                "turns by at most 180 deg)"
            )


def sample_initial_features(
    scenario: Scenario, rng: np.random.Generator, noise: PoseNoise | None = None
) -> NDArray[np.float64]:
    """Initial features (4, 2) px of a random camera pose around the scenario's.

    Raises:
        ScenarioError: No acceptable pose in ``noise.max_tries`` draws.
    """
    noise = noise or PoseNoise()
    c = scenario.controller
    K = scenario.intrinsics
    T_tag_cam0 = camera_pose_for_features(scenario, scenario.initial_px)
    T_world_tag = target_pose(scenario.target)
    corners = corners_in_tag(scenario.target.side_m)
    m = noise.margin_px
    for _ in range(noise.max_tries):
        xi = np.concatenate(
            [rng.normal(0.0, noise.sigma_t_m, 3), np.radians(rng.normal(0.0, noise.sigma_r_deg, 3))]
        )
        T_tag_cam = T_tag_cam0 @ se3_exp(xi)
        P = transform_points(inv_T(T_tag_cam), corners)
        if np.any(P[:, 2] <= 0.05):
            continue
        px = K.project(P)
        inside = (
            (px[:, 0] >= c.u_min_px + m)
            & (px[:, 0] <= c.u_max_px - m)
            & (px[:, 1] >= c.v_min_px + m)
            & (px[:, 1] <= c.v_max_px - m)
        )
        if not inside.all():
            continue
        try:
            solve_joint_angles(
                T_world_tag @ T_tag_cam,
                np.asarray(scenario.robot.q_seed),
                robot=scenario.robot.model,
            )
        except ScenarioError:
            continue
        return px
    raise ScenarioError(
        f"no reachable initial pose with the features inside the bounds in {noise.max_tries} "
        f"draws around scenario {scenario.name!r}; reduce the pose noise"
    )


def perturbed_scenario(
    scenario: Scenario, rng: np.random.Generator, noise: PoseNoise | None = None
) -> Scenario:
    """The scenario with random initial features (see :func:`sample_initial_features`)."""
    return scenario.replace(initial_px=sample_initial_features(scenario, rng, noise))
