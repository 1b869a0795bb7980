"""The UR5e and the Panda beside the UR3: kinematics, limits, redundancy, set-up, suite.

Oracles: roboticstoolbox-python's DH models (the UR5e built with ``rtb.DHRobot`` from UR's
published table, since the toolbox's ``UR5`` is the CB3 arm; its ``Panda`` as shipped)
against MuJoCo's flange and camera sites over random joint vectors; the makers' published
limits written out here; numpy's pseudo-inverse and the Jacobian's null space for the
7-joint arm's maps.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import roboticstoolbox as rtb
from spatialmath import SE3

from ibvs_sim.control.arm import SPEED_MARGIN, ArmState
from ibvs_sim.core.frames import body_twist_between, make_T
from ibvs_sim.experiment.reachability import plan_start
from ibvs_sim.experiment.scenario import load_scenario, loads_scenario, with_robot
from ibvs_sim.experiment.setup_pose import initial_state
from ibvs_sim.sim.ik import CameraTwistIK, IkConfig
from ibvs_sim.sim.robots import DEFAULT_ROBOT, ROBOTS
from ibvs_sim.sim.scene import build_scene, set_joint_positions
from ibvs_sim.sim.ur3_dh import T_FLANGE_CAM
from ibvs_sim.studies.suite import passes, run_task

ROOT = Path(__file__).resolve().parents[1]
PI = math.pi
#: Franka's published joint position limits (rad).
PANDA_RANGES = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)


def _ur5e_rtb() -> rtb.DHRobot:
    """UR's published UR5e table (standard DH), typed in from the table."""
    a = [0, -0.425, -0.3922, 0, 0, 0]
    d = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996]
    alpha = [PI / 2, 0, 0, PI / 2, -PI / 2, 0]
    return rtb.DHRobot([rtb.RevoluteDH(d=d[i], a=a[i], alpha=alpha[i]) for i in range(6)])


def _site(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    sid = model.site(name).id
    return make_T(data.site_xmat[sid].reshape(3, 3), data.site_xpos[sid])


@pytest.mark.parametrize("name", ["ur5e", "panda"])
def test_flange_and_camera_poses_equal_the_toolbox_dh_model_to_1e6(name: str) -> None:
    oracle = _ur5e_rtb() if name == "ur5e" else rtb.models.DH.Panda()
    oracle.tool = SE3()  # the flange: the Panda model's default tool adds a hand
    spec = ROBOTS[name]
    model = build_scene(robot=name)
    data = mujoco.MjData(model)
    lo, hi = spec.range_array().T
    rng = np.random.default_rng(11)
    for q in rng.uniform(lo, hi, size=(100, spec.n_joints)):
        set_joint_positions(model, data, q, robot=spec)
        T = np.asarray(oracle.fkine(q).A)
        assert np.abs(_site(model, data, spec.flange_site) - T).max() < 1e-6
        assert np.abs(_site(model, data, spec.camera_site) - T @ T_FLANGE_CAM).max() < 1e-6
        assert np.abs(spec.camera_kinematics(q, None) - T @ T_FLANGE_CAM).max() < 1e-6


def test_joint_limits_are_the_makers() -> None:
    ur5e, panda = ROBOTS["ur5e"], ROBOTS["panda"]
    # UR5e data sheet: +-360 deg and 180 deg/s on every joint
    assert np.array_equal(ur5e.range_array(), np.tile([-2 * PI, 2 * PI], (6, 1)))
    assert np.allclose(np.degrees(ur5e.speed_limit_array()), 180.0, rtol=0, atol=1e-12)
    assert all(ur5e.limited)
    # Franka's specification
    assert np.array_equal(panda.range_array(), PANDA_RANGES)
    assert np.array_equal(panda.range_array().T, rtb.models.DH.Panda().qlim)
    assert panda.speed_limits == (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
    assert panda.accel_limits == (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
    for spec in (ur5e, panda):  # the MJCF says the same
        model = mujoco.MjModel.from_xml_path(spec.mjcf_path())
        jid = spec.joint_ids(model)
        assert np.array_equal(model.jnt_range[jid], spec.range_array())
        act = spec.actuator_indices(model)
        assert np.array_equal(model.actuator_ctrlrange[act, 1], spec.speed_limit_array())
        assert np.array_equal(model.numeric("joint_accel_limits").data, spec.accel_limit_array())


def test_the_arm_files_are_what_their_tables_write() -> None:
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "make_arm_mjcf.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr


def _panda_start() -> tuple[mujoco.MjModel, np.ndarray]:
    sc = load_scenario("test1", robot="panda")
    _, q0 = initial_state(sc)
    return build_scene(robot="panda"), q0


def test_the_panda_null_space_centres_its_joints_and_leaves_the_camera_twist() -> None:
    model, q0 = _panda_start()
    spec = ROBOTS["panda"]
    xi = np.array([0.01, -0.006, 0.004, 0.02, -0.01, 0.016])  # no limit binds
    on = CameraTwistIK.for_robot(model, spec)
    off = CameraTwistIK.for_robot(model, spec, IkConfig(nullspace_gain=0.0))
    qd_on, qd_off = on.solve(q0, xi, 0.04), off.solve(q0, xi, 0.04)
    J = on.jacobian_at(q0)
    assert on.last_scale == off.last_scale == 1.0
    fk = spec.camera_kinematics
    for qd in (qd_on, qd_off):  # the camera moves by the twist over the period, both ways
        realized = body_twist_between(fk(q0, None), fk(q0 + qd * 0.04, None), 0.04)
        assert np.allclose(realized, xi, rtol=0, atol=2e-5)
    null = qd_on - qd_off
    assert np.linalg.norm(null) > 0.05  # it moves the joints
    n = np.linalg.svd(J)[2][-1]
    assert np.allclose(null, n * (n @ null), atol=1e-3)  # ... in the null space
    mid = spec.range_array().mean(axis=1)
    # ... toward the middle of the ranges (Liegeois' criterion decreases)
    assert (q0 - mid) @ null < 0
    # within the share of the speed limits the controllers leave
    # (to the 1e-3 rad/s by which the two periods' Newton corrections differ)
    assert np.all(np.abs(null) <= (1 - SPEED_MARGIN) * spec.speed_limit_array() + 1e-3)


def _log_manipulability_gradient(ik: CameraTwistIK, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of ``log sqrt(det(J J^T))`` (numpy's determinant)."""

    def log_m(qq: np.ndarray) -> float:
        J = ik.jacobian_at(qq)
        return 0.5 * math.log(np.linalg.det(J @ J.T))

    return np.array([(log_m(q + h * e) - log_m(q - h * e)) / (2 * h) for e in np.eye(q.size)])


def test_the_panda_null_space_ascends_the_manipulability_and_leaves_the_camera_twist() -> None:
    """With ``nullspace_manipulability_gain`` the null-space velocity is
    ``n n^T k_m grad log M`` (capped), the camera still moves by its twist, and holding
    the camera still the self-motion raises ``M`` at every period."""
    model, q0 = _panda_start()
    spec = ROBOTS["panda"]
    k_m = 0.5
    cfg = IkConfig(nullspace_gain=0.0, nullspace_manipulability_gain=k_m)
    on = CameraTwistIK.for_robot(model, spec, cfg)
    off = CameraTwistIK.for_robot(model, spec, IkConfig(nullspace_gain=0.0))
    xi = np.array([0.01, -0.006, 0.004, 0.02, -0.01, 0.016])
    qd_on, qd_off = on.solve(q0, xi, 0.04), off.solve(q0, xi, 0.04)
    J = on.jacobian_at(q0)
    n = np.linalg.svd(J)[2][-1]
    target = n * (n @ (k_m * _log_manipulability_gradient(on, q0)))
    cap = cfg.nullspace_speed_fraction * spec.speed_limit_array()
    expected = target * min(1.0, float(np.min(cap / np.abs(target))))
    assert np.linalg.norm(expected) > 1e-3
    assert np.allclose(on._posture.velocity, expected, atol=1e-4 * np.abs(expected).max())
    assert np.allclose(n @ (qd_on - qd_off), n @ expected, atol=2e-3)
    fk = spec.camera_kinematics
    realized = body_twist_between(fk(q0, None), fk(q0 + qd_on * 0.04, None), 0.04)
    assert np.allclose(realized, xi, rtol=0, atol=2e-5)
    # the camera held still: the arm moves through its self-motion toward larger M
    q, ms = q0.copy(), []
    T0 = fk(q0, None)
    for _ in range(40):
        q = q + on.solve(q, np.zeros(6), 0.04) * 0.04
        ms.append(on.last_manipulability)
    assert np.all(np.diff(ms) > 0) and ms[-1] > 1.02 * ms[0]
    assert np.linalg.norm(body_twist_between(T0, fk(q, None), 1.0)) < 1e-3


def test_a_six_joint_arm_has_no_null_space_to_ascend() -> None:
    """The UR arms have no self-motion: the gain changes no solve (bit-identical)."""
    for name in ("ur3", "ur5e"):
        spec = ROBOTS[name]
        model = build_scene(robot=spec)
        on = CameraTwistIK.for_robot(model, spec, IkConfig(nullspace_manipulability_gain=2.0))
        off = CameraTwistIK.for_robot(model, spec)
        rng = np.random.default_rng(3)
        for _ in range(10):
            q = np.asarray(spec.home_q) + rng.uniform(-0.3, 0.3, 6)
            xi = rng.uniform(-0.2, 0.2, 6)
            assert np.array_equal(on.solve(q, xi, 0.04), off.solve(q, xi, 0.04))


def test_the_joint_rows_map_is_the_pseudo_inverse_and_bounds_the_ik_joint_speeds() -> None:
    """The MPC and NMPC rows map a twist to the Panda's joints by the damped
    pseudo-inverse (numpy's minimum-norm one to 1e-6); the IK adds only a null-space
    share, so a twist the rows allow needs at most the speed limits."""
    model, q0 = _panda_start()
    spec = ROBOTS["panda"]
    ik = CameraTwistIK.for_robot(model, spec)
    J = ik.jacobian_at(q0)
    vmax = spec.speed_limit_array()
    K = ArmState(J, np.zeros(7), vmax, spec.accel_limit_array()).inverse()
    assert np.allclose(K, np.linalg.pinv(J), rtol=1e-6, atol=1e-9)
    xi = np.array([0.3, 0.1, -0.2, 0.3, 0.1, -0.3])  # at the scenarios' camera bounds
    assert np.all(np.abs(K @ xi) <= SPEED_MARGIN * vmax)  # the rows allow it
    ik.reset(K @ xi)  # already moving so: the acceleration limits leave it alone
    qd = ik.solve(q0, xi, 0.04)
    assert ik.last_scale == 1.0 and np.all(np.abs(qd) <= vmax)
    fk = spec.camera_kinematics
    realized = body_twist_between(fk(q0, None), fk(q0 + qd * 0.04, None), 0.04)
    assert np.allclose(realized, xi, rtol=0, atol=1e-3)  # the O(dt^2) the IK leaves
    n = np.linalg.svd(J)[2][-1]
    null = n * (n @ qd)  # what the IK adds to the rows' map: the centring's share
    assert np.linalg.norm(null) > 0.01
    assert np.all(np.abs(null) <= (1 - SPEED_MARGIN) * vmax + 1e-6)


def test_a_scenario_moved_onto_another_robot_takes_its_set_up() -> None:
    for name, spec in ROBOTS.items():
        sc = load_scenario("rot_p045", robot=name)  # the suite's tasks name no robot
        assert sc.robot.model == name and sc.robot.q_seed == spec.q_seed
        assert sc.target.position_m == spec.target_position_m
        assert sc.target.rpy_deg == spec.target_rpy_deg
    # test1 writes the UR3's set-up out: on the Panda it is the Panda's
    assert load_scenario("test1", robot="panda").target.position_m == (
        ROBOTS["panda"].target_position_m
    )
    # a target pose of its own stays where it is
    raw = {"robot": {"model": "ur3"}, "target": {"position_m": [0.4, 0.1, 0.0]}}
    assert with_robot(raw, "ur5e")["target"]["position_m"] == [0.4, 0.1, 0.0]
    # a scenario file naming a robot and no set-up gets the robot's
    text = (ROOT / "scenarios" / "suite" / "rot_p045.toml").read_text()
    text += '\n[robot]\nmodel = "panda"\n'
    assert loads_scenario(text).target.rpy_deg == ROBOTS["panda"].target_rpy_deg
    assert load_scenario("test1").robot.model == DEFAULT_ROBOT


def test_a_task_out_of_the_robots_reach_is_refused_in_one_line_naming_it(
    tmp_path: Path,
) -> None:
    text = (ROOT / "scenarios" / "suite" / "rot_p045.toml").read_text()
    text = text.replace("side_m = 0.065", "side_m = 0.065\nposition_m = [1.9, 0.0, 0.0]")
    p = tmp_path / "far.toml"
    p.write_text(text)
    for name, spec in ROBOTS.items():
        row = run_task(str(p), "fampc", True, robot=name)
        assert not row["passed"]
        assert spec.label in row["error"] and "reach" in row["error"]
        assert "\n" not in row["error"]


@pytest.mark.parametrize("name", ["ur5e", "panda"])
@pytest.mark.parametrize("task", ["rot_p090", "scale_050"])
def test_suite_tasks_pass_on_each_robot(name: str, task: str) -> None:
    """A cheap subset of ``ibvs-sim suite --robot R`` (oracle features, FAMPC)."""
    path = ROOT / "scenarios" / "suite" / f"{task}.toml"
    row = run_task(str(path), "fampc", True, robot=name)
    assert passes(row), row


def test_the_command_line_takes_a_robot_and_refuses_an_unknown_one() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "run", "test1", "--oracle", "--robot", "ur9"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()
    assert len(line) == 1 and "'ur9'" in line[0] and "panda" in line[0], r.stderr


# ----------------------------------------------------------------------------- the scene


def _oracle_flange(name: str, q: np.ndarray) -> np.ndarray:
    """``T_base_flange`` (4, 4) of the toolbox model of a robot (the UR3: its ``UR3``)."""
    if name == "ur3":
        oracle = rtb.models.DH.UR3()
    elif name == "ur5e":
        oracle = _ur5e_rtb()
    else:
        oracle = rtb.models.DH.Panda()
    oracle.tool = SE3()
    return np.asarray(oracle.fkine(q).A)


LOOK_DOWN_0P32 = make_T(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.32])


@pytest.mark.parametrize("name", ["ur3", "ur5e", "panda"])
def test_home_q_puts_the_camera_0p32_m_straight_above_the_home_tag(name: str) -> None:
    """``home_q`` is solved, not a placeholder: the toolbox model puts the camera upright
    and centred 0.32 m above the home tag's face, and the arm touches nothing."""
    spec = ROBOTS[name]
    q = np.array(spec.home_q)
    T_cam = _oracle_flange(name, q) @ T_FLANGE_CAM
    assert np.abs(T_cam - spec.home_tag_pose_array() @ LOOK_DOWN_0P32).max() < 1e-8
    model = build_scene(robot=name)
    data = mujoco.MjData(model)
    set_joint_positions(model, data, q, robot=spec)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    lo, hi = spec.range_array().T
    assert np.all((q > lo) & (q < hi))


@pytest.mark.parametrize("name", ["ur5e", "panda"])
def test_the_link_on_the_base_joint_never_touches_the_table(name: str) -> None:
    """The link that only turns about the base axis stands clear of the table top at
    every pan angle (a link rubbing the table holds the base joint by friction)."""
    spec = ROBOTS[name]
    model = build_scene(robot=name)
    data = mujoco.MjData(model)
    link = model.jnt_bodyid[spec.joint_ids(model)[0]]
    lo, hi = spec.range_array().T
    for q in np.random.default_rng(3).uniform(lo, hi, size=(200, spec.n_joints)):
        set_joint_positions(model, data, q, robot=spec)
        mujoco.mj_forward(model, data)
        bodies = model.geom_bodyid[[c.geom1 for c in data.contact[: data.ncon]]].tolist()
        bodies += model.geom_bodyid[[c.geom2 for c in data.contact[: data.ncon]]].tolist()
        assert link not in bodies


def _overview_box(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Pixel box ``[u_min, v_min, u_max, v_max]`` of the bounding spheres of every geom on
    a moving body, seen by the overview camera (pinhole of the paper's intrinsics)."""
    from ibvs_sim.core.camera import PAPER_INTRINSICS as K
    from ibvs_sim.sim.scene import OVERVIEW_CAMERA

    cid = model.camera(OVERVIEW_CAMERA).id
    R, p = data.cam_xmat[cid].reshape(3, 3), data.cam_xpos[cid]
    geoms = np.flatnonzero(model.body_weldid[model.geom_bodyid] != 0)
    x = (data.geom_xpos[geoms] - p) @ R  # MuJoCo camera axes: x right, y up, -z ahead
    z = -x[:, 2]
    assert np.all(z > 0)
    r = K.fx * model.geom_rbound[geoms] / z
    u, v = K.fx * x[:, 0] / z + K.cx, -K.fy * x[:, 1] / z + K.cy
    return np.array([(u - r).min(), (v - r).min(), (u + r).max(), (v + r).max()])


@pytest.mark.parametrize("name", ["ur3", "ur5e", "panda"])
def test_the_overview_camera_frames_the_arm_at_the_suites_starts(name: str) -> None:
    spec = ROBOTS[name]
    for task in ("test1", "rot_p090", "near_top", "tilt_060_30", "scale_160"):
        sc = load_scenario(task, robot=name)
        start = plan_start(sc)  # the episode's start (a posture of the Panda's choosing)
        T_tag, q0 = start.T_world_tag, start.q0
        model = build_scene(None, T_tag, robot=name)
        data = mujoco.MjData(model)
        set_joint_positions(model, data, q0, robot=spec)
        mujoco.mj_forward(model, data)
        u0, v0, u1, v1 = _overview_box(model, data)
        # inside the 640 x 480 image, and big enough to see (a third of its height)
        assert u0 > 0 and v0 > 0 and u1 < 640 and v1 < 480, (task, u0, v0, u1, v1)
        assert max(u1 - u0, v1 - v0) > 160


def _sign_words(label: str) -> list[str]:
    return label.split()[1:]


def test_branch_labels_name_each_robots_own_branch_joints() -> None:
    """A label reads the joints that pick the robot's branch: on the Panda, moving along
    its self-motion (same camera pose, joint 3 from - to +) keeps the branch's words,
    while bending the wrist through pi (joint 6) changes them."""
    from ibvs_sim.experiment.setup_pose import solve_joint_angles
    from ibvs_sim.experiment.workspace import branch_label

    ur3 = np.array(ROBOTS["ur3"].home_q)  # elbow 1.24 rad, wrist 2 -pi/2
    assert branch_label(ur3) == branch_label(ur3, "ur3") == "q1=+2.96 elbow+ wrist-"
    spec = ROBOTS["panda"]
    q0 = np.array(spec.home_q)
    T = spec.camera_kinematics(q0, None)
    seed = q0.copy()
    seed[2] = 0.6
    q1 = solve_joint_angles(T, seed, robot=spec)
    assert np.abs(spec.camera_kinematics(q1, None) - T).max() < 1e-6
    assert q0[2] < 0 < q1[2]  # joint 3 changed sign on the way
    assert _sign_words(branch_label(q0, spec)) == _sign_words(branch_label(q1, spec))
    assert _sign_words(branch_label(q0, spec)) == ["shoulder-", "wrist+"]
    flipped = q0.copy()
    flipped[5] = 3.5  # joint 6 past pi
    assert _sign_words(branch_label(flipped, spec)) == ["shoulder-", "wrist-"]


# ----------------------------------------------------------------------------- everywhere


def _toolbox_camera(name: str, q: np.ndarray) -> np.ndarray:
    return _oracle_flange(name, q) @ T_FLANGE_CAM


def test_the_gym_env_with_robot_runs_that_arm() -> None:
    import gymnasium as gym

    from ibvs_sim.gym.registration import ARM_ENV_ID, register_envs

    register_envs()
    env = gym.make(ARM_ENV_ID, robot="panda")
    try:
        env.reset(seed=0)
        loop = env.unwrapped.loop
        spec = ROBOTS["panda"]
        model = loop.plant.model
        jid = spec.joint_ids(model)
        assert model.njnt == 7 == jid.size  # the arm's hinges (the tag is a mocap body)
        assert np.array_equal(model.jnt_range[jid], PANDA_RANGES)
        act = spec.actuator_indices(model)
        assert np.array_equal(model.actuator_ctrlrange[act, 1], [2.175] * 4 + [2.61] * 3)
        q_start = loop.plant.q.copy()
        for _ in range(3):
            env.step(np.array([0.5, 0.0, 0.3, 0.0, 0.2, 0.4], dtype=np.float32))
        q = loop.plant.q
        assert q.shape == (7,) and np.abs(q - q_start).max() > 1e-3
        # the camera the env sees is where Franka's kinematics put it
        assert np.abs(loop.camera_pose() - _toolbox_camera("panda", q)).max() < 1e-6
        assert env.unwrapped.scenario.target.position_m == spec.target_position_m
    finally:
        env.close()


def test_a_sweep_grid_over_the_robot_runs_each_cells_arm(monkeypatch: pytest.MonkeyPatch) -> None:
    import ibvs_sim.experiment.runner as runner
    from ibvs_sim.sweep.run import plan_episodes, run_episode
    from ibvs_sim.sweep.spec import loads_sweep_spec

    spec = loads_sweep_spec(
        'name = "arms"\nscenarios = ["test1"]\ncontrollers = ["fampc"]\nposes = 1\n'
        'seeds = [0]\nduration_s = 0.12\nfeatures = "oracle"\n'
        '[grid]\n"robot.model" = ["ur3", "ur5e", "panda"]\n'
    )
    runs = []
    real = runner.run_scenario

    def spy(*args, **kwargs):
        tr = real(*args, **kwargs)
        runs.append(tr)
        return tr

    monkeypatch.setattr(runner, "run_scenario", spy)
    eps = plan_episodes(spec)
    assert [dict(ep.params)["robot.model"] for ep in eps] == ["ur3", "ur5e", "panda"]
    for ep in eps:
        row = run_episode(ep)
        assert row["error"] is None and row["robot.model"] == ep.scenario.robot.model
    for ep, tr in zip(eps, runs, strict=True):
        name = ep.scenario.robot.model
        assert tr.meta["robot"] == name and tr.q.shape[1] == ROBOTS[name].n_joints
        for k in (0, len(tr.t) - 1):  # the camera is where that arm's kinematics put it
            assert np.abs(tr.T_world_cam[k] - _toolbox_camera(name, tr.q[k])).max() < 1e-6
        assert np.allclose(tr.T_world_tag[0][:3, 3], ROBOTS[name].target_position_m)


def test_a_recording_and_its_replay_video_show_the_runs_arm(tmp_path: Path) -> None:
    import rerun as rr

    from ibvs_sim.cli import main
    from ibvs_sim.record.replay import read_recording
    from ibvs_sim.video.replay import _StateRenderer

    rrd = tmp_path / "panda.rrd"
    argv = ["run", "test1", "--robot", "panda", "--oracle", "--duration", "0.2"]
    assert main([*argv, "--record", str(rrd)]) == 0
    ep = read_recording(rrd).episodes["fampc"]
    tr = ep.trajectory
    assert ep.setup["robot"] == "panda" and tr.q.shape == (5, 7)
    # the logged flange poses are Franka's kinematics of the logged joint angles
    flange = []
    for ch in rr.chunk.RrdReader(str(rrd)).stream():
        entities = ch.entity_path
        if entities == "/fampc/world/robot/flange" and not ch.is_static:
            rb = ch.to_record_batch()
            if "Transform3D:translation" in rb.schema.names:
                steps = rb.column("step").to_pylist()
                flange += zip(steps, rb.column("Transform3D:translation").to_pylist(), strict=True)
    assert sorted(s for s, _ in flange) == list(range(5))
    for k, t in flange:
        assert np.allclose(
            np.asarray(t).ravel(), _oracle_flange("panda", tr.q[k])[:3, 3], atol=1e-6
        )
    # the replay's scene is the Panda in the recorded state
    scene = _StateRenderer(ep)
    try:
        spec = ROBOTS["panda"]
        assert spec.joint_ids(scene.model).size == 7
        scene.set_state(tr.q[-1], tr.T_world_tag[-1])
        mujoco.mj_forward(scene.model, scene.data)
        cam = _site(scene.model, scene.data, spec.camera_site)
        assert np.abs(cam - _toolbox_camera("panda", tr.q[-1])).max() < 1e-6
    finally:
        scene.close()


def test_the_command_line_names_exactly_the_shipped_robots() -> None:
    from ibvs_sim.cli.args import ROBOT_NAMES
    from ibvs_sim.sim.robots import ROBOTS

    assert tuple(ROBOTS) == ROBOT_NAMES


@pytest.mark.parametrize("robot", ["ur3", "ur5e", "panda"])
def test_every_suite_start_lies_inside_the_robots_joint_ranges(robot: str) -> None:
    """The start configuration's joint angles, turned by whole revolutions toward the
    middle of each joint's range, stay inside that joint's own range (a Panda joint 6
    turned toward the middle of +-2 pi left its [-1 deg, 215 deg] range, and the joint
    limit threw the arm at the first step)."""
    from ibvs_sim.core.errors import ScenarioError
    from ibvs_sim.experiment.scenario import suite_scenarios

    lo, hi = ROBOTS[robot].range_array().T
    checked = 0
    for path in suite_scenarios().values():
        sc = load_scenario(path, robot=robot)
        try:
            q0 = plan_start(sc).q0  # the episode's start
        except ScenarioError:  # out of this arm's reach: refused, not started
            continue
        assert np.all(q0 >= lo - 1e-9) and np.all(q0 <= hi + 1e-9), (path.stem, q0)
        checked += 1
    assert checked >= 20


def test_the_pandas_direct_qp_is_minks_qp_bit_for_bit() -> None:
    """With the null-space term the Panda's IK calls DAQP directly, as the UR arms' does;
    its joint velocities are mink's own path's to the last bit, near singularities (the
    manipulability term on) and away from them, with and without the opt-in terms."""
    spec = ROBOTS["panda"]
    model = build_scene(robot=spec)
    rng = np.random.default_rng(21)
    lo, hi = spec.range_array().T
    configs = [
        IkConfig(),
        IkConfig(joint_limit_weighting=True),
        IkConfig(nullspace_manipulability_gain=0.5),
        IkConfig(manipulability_threshold=0.05),  # the manipulability term often on
    ]
    singular = 0
    for cfg in configs:
        direct = CameraTwistIK.for_robot(model, spec, cfg)
        through_mink = CameraTwistIK.for_robot(model, spec, cfg)
        through_mink._direct = None
        assert direct._direct is not None
        for _ in range(15):
            q = lo + (hi - lo) * rng.uniform(0.05, 0.95, 7)
            xi = rng.uniform(-0.3, 0.3, 6)
            qd = direct.solve(q, xi, 0.04)
            assert np.array_equal(qd, through_mink.solve(q, xi, 0.04))
            assert direct.last_scale == through_mink.last_scale
            singular += direct.last_term_weight > 0
    assert singular > 0  # some draws had the manipulability term on
