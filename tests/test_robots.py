"""Robots as values: the registry, a scenario's ``[robot] model``, the spec against its MJCF.

Oracles: the independent DH forward kinematics (:mod:`ibvs_sim.sim.ur3_dh`) against MuJoCo's
flange and camera sites over random joint angles; the MJCF's own limits.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.frames import make_T
from ibvs_sim.experiment.scenario import RobotConfig, load_scenario, loads_scenario
from ibvs_sim.experiment.setup_pose import camera_kinematics, initial_state, solve_joint_angles
from ibvs_sim.sim import ur3_dh
from ibvs_sim.sim.robots import DEFAULT_ROBOT, ROBOTS, RobotSpec, robot_spec
from ibvs_sim.sim.scene import build_scene, set_joint_positions

UR3 = ROBOTS["ur3"]
TEST1 = (Path(__file__).resolve().parents[1] / "scenarios" / "test1.toml").read_text()


def _site(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    sid = model.site(name).id
    return make_T(data.site_xmat[sid].reshape(3, 3), data.site_xpos[sid])


def test_dh_oracle_equals_mujoco_flange_and_camera_poses_to_1e9() -> None:
    model = build_scene(robot="ur3")
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2024)
    for q in rng.uniform(-2 * np.pi, 2 * np.pi, size=(200, 6)):
        set_joint_positions(model, data, q, robot=UR3)
        assert np.abs(_site(model, data, UR3.flange_site) - ur3_dh.fk_flange(q)).max() < 1e-9
        assert np.abs(_site(model, data, UR3.camera_site) - ur3_dh.fk_camera(q)).max() < 1e-9


def test_the_registry_names_its_robots_and_refuses_others_in_one_line() -> None:
    assert DEFAULT_ROBOT in ROBOTS and robot_spec() is ROBOTS[DEFAULT_ROBOT]
    assert robot_spec(UR3) is UR3
    with pytest.raises(ConfigError) as info:
        robot_spec("ur5")
    msg = str(info.value)
    assert "'ur5'" in msg and "ur3" in msg and "\n" not in msg
    for name, spec in ROBOTS.items():
        assert spec.name == name and spec.n_joints == len(spec.joint_names)


def test_a_spec_checks_its_own_shape() -> None:
    with pytest.raises(ConfigError, match="speed_limits must have 6"):
        dataclasses.replace(UR3, speed_limits=(1.0,) * 5)
    with pytest.raises(ConfigError, match="> 0"):
        dataclasses.replace(UR3, accel_limits=(0.0,) * 6)


def test_a_scenario_picks_its_robot_by_name() -> None:
    sc = load_scenario("test1")
    assert sc.robot.model == "ur3" and len(sc.robot.q_seed) == UR3.n_joints
    text = TEST1.replace("[robot]", '[robot]\nmodel = "ur3"', 1)
    assert loads_scenario(text).robot == sc.robot
    # without q_seed, the robot's default seed
    assert RobotConfig().q_seed == UR3.q_seed and RobotConfig(q_seed=(1.0,) * 6).q_seed[0] == 1.0


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ('model = "ur5"', ["robot.model", "'ur5'", "allowed: ur3"]),
        ("model = 3", ["robot.model", "3", "allowed: ur3"]),
        ("q_seed = [0.0, 1.0]", ["robot.q_seed", "6 numbers"]),
        ('arm = "ur3"', ["robot.arm", "model"]),
    ],
)
def test_a_bad_robot_table_is_one_line_naming_the_key(line: str, words: list[str]) -> None:
    own = "\n".join(ln for ln in TEST1.splitlines() if not ln.startswith("q_seed")) + "\n"
    text = own.replace("[robot]", f"[robot]\n{line}", 1)
    with pytest.raises(ScenarioError) as info:
        loads_scenario(text, where="bad.toml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("bad.toml:")
    for w in words:
        assert w in msg, msg
    with pytest.raises(ConfigError, match="unknown; valid: ur3"):
        RobotConfig(model="ur5")


def test_the_cli_reports_an_unknown_robot_in_one_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(TEST1.replace("[robot]", '[robot]\nmodel = "ur9"', 1))
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "run", str(p), "--oracle"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "robot.model" in lines[0] and "ur3" in lines[0], r.stderr


def test_the_set_up_uses_mujoco_kinematics_for_a_robot_without_closed_form_ones() -> None:
    """A spec without ``camera_kinematics`` is solved on MuJoCo's kinematics of its MJCF:
    the same joint angles as the closed-form (DH) solution, to solver precision."""
    bare = dataclasses.replace(UR3, name="ur3-mjcf", camera_kinematics=None)
    fk = camera_kinematics(bare)
    q = np.array(UR3.home_q)
    assert np.abs(fk(q, None) - ur3_dh.fk_camera(q)).max() < 1e-12
    sc = load_scenario("test1")
    _, q0 = initial_state(sc)
    T_world_cam = ur3_dh.fk_camera(q0)
    q_mj = solve_joint_angles(T_world_cam, np.asarray(sc.robot.q_seed), robot=bare)
    assert np.abs(ur3_dh.fk_camera(q_mj) - T_world_cam).max() < 1e-9
    assert isinstance(bare, RobotSpec) and bare.camera_kinematics is None
