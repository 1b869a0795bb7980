"""The MJCF UR3 against its published data and an independent DH forward kinematics."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before mujoco is imported)

# isort: split
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import T_world_cv_from_mjcam, inv_T, make_T, rotation_error
from ibvs_sim.sim import scene, ur3_dh
from ibvs_sim.sim.render import intrinsics_from_model
from ibvs_sim.sim.robots import robot_spec
from ibvs_sim.sim.target import corners_in_tag, corners_world

UR3 = robot_spec("ur3")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return scene.build_scene()


def _site_T(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    sid = model.site(name).id
    return make_T(data.site_xmat[sid].reshape(3, 3), data.site_xpos[sid])


def _random_base(rng: np.random.Generator) -> np.ndarray:
    R = Rotation.from_rotvec(rng.normal(size=3) * 0.5).as_matrix()
    return make_T(R, rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.2]))


def test_published_masses_limits_and_efforts(model: mujoco.MjModel) -> None:
    link_bodies = ["shoulder_link", "upper_arm_link", "forearm_link"]
    link_bodies += ["wrist_1_link", "wrist_2_link", "wrist_3_link"]
    masses = [model.body(b).mass[0] for b in link_bodies]
    np.testing.assert_allclose(masses, [2.0, 3.42, 1.26, 0.8, 0.8, 0.35])
    deg = np.pi / 180
    speed = [180 * deg] * 3 + [360 * deg] * 3
    np.testing.assert_allclose(model.numeric("joint_speed_limits").data, speed)
    np.testing.assert_allclose(UR3.effort_limits(model), [56, 56, 28, 12, 12, 12])
    np.testing.assert_allclose(model.jnt_range[UR3.joint_ids(model)], [[-2 * np.pi, 2 * np.pi]] * 6)
    act = UR3.actuator_indices(model)
    np.testing.assert_allclose(model.actuator_forcerange[act, 1], [56, 56, 28, 12, 12, 12])
    np.testing.assert_allclose(model.actuator_ctrlrange[act, 1], speed)
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    moving = [model.body(b).id for b in link_bodies]
    np.testing.assert_array_equal(model.body_gravcomp[moving], 1.0)
    jids = [model.joint(n).id for n in UR3.joint_names]
    assert all(model.jnt_actgravcomp[jids])


def test_the_robot_spec_holds_the_mjcf_s_limits_exactly(model: mujoco.MjModel) -> None:
    """The spec's values are the ones the simulation's model is compiled with, bit for bit."""
    jids = UR3.joint_ids(model)
    assert np.array_equal(UR3.speed_limit_array(), model.numeric("joint_speed_limits").data)
    assert np.array_equal(UR3.accel_limit_array(), model.numeric("joint_accel_limits").data)
    assert np.array_equal(UR3.range_array(), model.jnt_range[jids])
    assert np.array_equal(np.array(UR3.limited), model.jnt_limited[jids].astype(bool))
    # the velocity actuators clamp their commands at the speed limits
    act = UR3.actuator_indices(model)
    assert np.array_equal(model.actuator_ctrlrange[act, 1], UR3.speed_limit_array())
    lims = UR3.position_limits()
    assert np.isinf(lims[~np.array(UR3.limited)]).all() and np.isfinite(lims[:5]).all()


def test_dh_transform_matches_its_factored_definition() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, d, alpha, theta = rng.normal(size=4)
        Rz = make_T(Rotation.from_euler("z", theta).as_matrix(), [0, 0, 0])
        Rx = make_T(Rotation.from_euler("x", alpha).as_matrix(), [0, 0, 0])
        expected = Rz @ make_T(np.eye(3), [0, 0, d]) @ make_T(np.eye(3), [a, 0, 0]) @ Rx
        np.testing.assert_allclose(ur3_dh.dh_transform(a, d, alpha, theta), expected, atol=1e-12)


def test_dh_zero_pose_is_the_stretched_arm() -> None:
    # All joints at zero: the arm lies along the base -x at shoulder height, the flange
    # points along the base -y after the wrist offsets (UR convention).
    T = ur3_dh.fk_flange(np.zeros(6))
    a2, a3, d1, d4, d5, d6 = 0.24365, 0.21325, 0.1519, 0.11235, 0.08535, 0.0819
    np.testing.assert_allclose(T[:3, 3], [-(a2 + a3), -(d4 + d6), d1 - d5], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("base_seed", [None, 7])
def test_mjcf_camera_and_flange_equal_dh_fk_for_random_configurations(base_seed) -> None:
    rng = np.random.default_rng(123 if base_seed is None else base_seed)
    T_world_base = np.eye(4) if base_seed is None else _random_base(rng)
    model = scene.build_scene(T_world_base=T_world_base)
    np.testing.assert_allclose(scene.base_pose(model), T_world_base, atol=1e-12)
    data = mujoco.MjData(model)
    cam_id = model.camera(scene.CAMERA).id
    for _ in range(60):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, size=6)
        scene.set_joint_positions(model, data, q)
        T_cam_dh = ur3_dh.fk_camera(q, T_world_base)
        T_flange_dh = ur3_dh.fk_flange(q, T_world_base)
        for T_mj, T_dh in [
            (_site_T(model, data, UR3.flange_site), T_flange_dh),
            (_site_T(model, data, UR3.camera_site), T_cam_dh),
            (T_world_cv_from_mjcam(data.cam_xpos[cam_id], data.cam_xmat[cam_id]), T_cam_dh),
        ]:
            assert np.linalg.norm(T_mj[:3, 3] - T_dh[:3, 3]) < 1e-6
            assert rotation_error(T_mj[:3, :3], T_dh[:3, :3]) < 1e-6


def test_camera_offset_in_the_model_is_the_documented_one(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    scene.set_joint_positions(model, data, scene.DEFAULT_Q)
    T_flange_cam = inv_T(_site_T(model, data, UR3.flange_site)) @ _site_T(
        model, data, UR3.camera_site
    )
    np.testing.assert_allclose(T_flange_cam, ur3_dh.T_FLANGE_CAM, atol=1e-12)
    np.testing.assert_allclose(ur3_dh.P_FLANGE_CAM, [0.0, -0.04, 0.06])


def test_compiled_intrinsics_are_the_papers(model: mujoco.MjModel) -> None:
    for cam in (scene.CAMERA, scene.OVERVIEW_CAMERA):
        got = intrinsics_from_model(model, cam)
        # MuJoCo stores the camera parameters in float32 (about 1e-5 px here).
        for f in ("fx", "fy", "cx", "cy"):
            assert getattr(got, f) == pytest.approx(getattr(PAPER_INTRINSICS, f), abs=1e-4)
        assert (got.width, got.height) == (640, 480)
    other = Intrinsics(fx=300.0, fy=310.0, cx=150.5, cy=118.0, width=320, height=240)
    got = intrinsics_from_model(scene.build_scene(intrinsics=other), scene.CAMERA)
    np.testing.assert_allclose(
        [got.fx, got.fy, got.cx, got.cy, got.width, got.height],
        [300, 310, 150.5, 118, 320, 240],
        atol=1e-4,
    )


def test_default_pose_sees_the_tag_upright_and_centred_on_the_desired_square() -> None:
    # Oracle: DH camera pose and the tag's own corner geometry, no MuJoCo.
    T_world_cam = ur3_dh.fk_camera(scene.DEFAULT_Q)
    T_cam_tag = inv_T(T_world_cam) @ scene.DEFAULT_T_WORLD_TAG
    np.testing.assert_allclose(T_cam_tag[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-9)
    np.testing.assert_allclose(T_cam_tag[:3, 3], [0.0, 0.0, 0.32], atol=1e-9)
    corners_cam = corners_in_tag(0.10) @ T_cam_tag[:3, :3].T + T_cam_tag[:3, 3]
    px = PAPER_INTRINSICS.project(corners_cam)
    # The paper's desired features: bottom-right, top-right, top-left, bottom-left.
    # (fx * 0.10 / 0.32 = 119.87 px across, so within 0.07 px of the 120 px square.)
    np.testing.assert_allclose(px, [[380, 300], [380, 180], [260, 180], [260, 300]], atol=0.1)


def test_default_pose_is_collision_free_and_clear_of_limits(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    scene.reset_scene(model, data)
    assert data.ncon == 0
    lim = UR3.range_array()
    margin = np.minimum(scene.DEFAULT_Q - lim[:, 0], lim[:, 1] - scene.DEFAULT_Q)
    assert np.all(margin > 1.0)
    # Not near a singularity: the smallest singular value of the camera Jacobian is sizeable.
    J = np.zeros((6, model.nv))
    sid = model.site(UR3.camera_site).id
    mujoco.mj_jacSite(model, data, J[:3], J[3:], sid)
    assert np.linalg.svd(J[:, UR3.dof_indices(model)], compute_uv=False).min() > 0.05


def test_tag_moves_at_run_time(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    scene.reset_scene(model, data)
    np.testing.assert_allclose(scene.tag_pose(model, data), scene.DEFAULT_T_WORLD_TAG, atol=1e-12)
    T_new = make_T(Rotation.from_euler("xyz", [0.2, -0.1, 0.7]).as_matrix(), [0.25, 0.05, 0.1])
    scene.set_tag_pose(model, data, T_new)
    np.testing.assert_allclose(scene.tag_pose(model, data), T_new, atol=1e-12)
    expected = corners_in_tag(0.10) @ T_new[:3, :3].T + T_new[:3, 3]
    np.testing.assert_allclose(corners_world(model, data, 0.10), expected, atol=1e-12)
    # The arm did not move.
    np.testing.assert_allclose(scene.joint_positions(model, data), scene.DEFAULT_Q)


def test_bad_inputs_raise_config_errors(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    with pytest.raises(ConfigError, match="6 finite"):
        scene.set_joint_positions(model, data, np.zeros(5))
    with pytest.raises(ConfigError, match="T_world_tag"):
        scene.set_tag_pose(model, data, np.eye(3))
    with pytest.raises(ConfigError, match="proper rotation"):
        scene.build_scene(T_world_base=np.diag([1.0, 1.0, -1.0, 1.0]))
    static = scene.build_scene(tag_mocap=False)
    with pytest.raises(ConfigError, match="mocap"):
        scene.set_tag_pose(static, mujoco.MjData(static), np.eye(4))
    with pytest.raises(ValueError, match="6 entries"):
        ur3_dh.fk_camera(np.zeros(7))
