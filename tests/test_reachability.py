"""The reach check before an episode (:mod:`ibvs_sim.experiment.reachability`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.cli.main import main
from ibvs_sim.control.arm import POSITION_MARGIN
from ibvs_sim.core.errors import OutOfReachError
from ibvs_sim.core.frames import rotation_error
from ibvs_sim.experiment.reachability import (
    ArmReach,
    camera_path,
    plan_start,
    start_postures,
    task_poses,
)
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.setup_pose import REACH_TOL, initial_state
from ibvs_sim.sim import dh_tables, ur3_dh
from ibvs_sim.sim.robots import ROBOTS, RobotSpec
from ibvs_sim.studies.suite import error_row, format_suite_table, row_from_metrics, suite_files

ROOT = Path(__file__).resolve().parents[1]


def _ur3_with_wrist3_upper(upper_rad: float) -> RobotSpec:
    """The UR3 with its last joint limited to [-2 pi, upper] (it has no end otherwise)."""
    ur3 = ROBOTS["ur3"]
    ranges = (*ur3.joint_ranges[:5], (-2 * np.pi, upper_rad))
    return dataclasses.replace(ur3, joint_ranges=ranges, limited=(True,) * 6)


def test_the_camera_path_runs_straight_in_small_steps() -> None:
    T0 = ur3_dh.fk_camera(np.array(ROBOTS["ur3"].home_q))
    T1 = ur3_dh.fk_camera(np.array(ROBOTS["ur3"].home_q) + 0.3)
    P = camera_path(T0, T1, 0.005, 1.0)
    np.testing.assert_allclose(P[0], T0, atol=1e-12)
    np.testing.assert_allclose(P[-1], T1, atol=1e-12)
    d = P[1:, :3, 3] - P[:-1, :3, 3]
    assert np.linalg.norm(d, axis=1).max() <= 0.005 + 1e-12
    steps = [rotation_error(P[k, :3, :3], P[k + 1, :3, :3]) for k in range(len(P) - 1)]
    assert max(steps) <= np.radians(1.0) + 1e-12
    # the centre on the segment: every step parallel to the whole displacement
    u = (T1[:3, 3] - T0[:3, 3]) / np.linalg.norm(T1[:3, 3] - T0[:3, 3])
    unit = d / np.linalg.norm(d, axis=1)[:, None]
    np.testing.assert_allclose(unit, np.tile(u, (len(d), 1)), atol=1e-9)


@pytest.mark.parametrize("theta_deg", [60.0, 120.0])
def test_a_turn_of_the_last_joint_past_its_limit_is_refused_with_the_angle_it_needs(
    theta_deg: float,
) -> None:
    # the goal is the start turned about the flange axis: on the start's branch the only
    # solution is the start with wrist 3 turned by theta (the others unchanged)
    q0 = np.array(ROBOTS["ur3"].home_q)
    theta = np.radians(theta_deg)
    q_goal = q0 + theta * np.eye(6)[5]
    T0, T1 = ur3_dh.fk_camera(q0), ur3_dh.fk_camera(q_goal)
    poses = camera_path(T0, T1, 0.005, 1.0)
    # out: the range ends 10 deg short of the needed angle, and just inside the end (less
    # than POSITION_MARGIN to spare) is out too
    reach = ArmReach(_ur3_with_wrist3_upper(q_goal[5] + 0.5 * POSITION_MARGIN))
    assert not reach.follow(q0, poses).reached
    reach = ArmReach(_ur3_with_wrist3_upper(q_goal[5] - np.radians(10.0)))
    r = reach.follow(q0, poses)
    assert not r.reached and r.joint == 5 and r.contact is None
    assert r.needed_rad == pytest.approx(q_goal[5], abs=1e-5)
    # just inside: 2 deg to spare inside the usable range (the controllers' position
    # dampers stop POSITION_MARGIN short of the end), and the path ends on the
    # hand-computed angles
    reach = ArmReach(_ur3_with_wrist3_upper(q_goal[5] + POSITION_MARGIN + np.radians(2.0)))
    r = reach.follow(q0, poses)
    assert r.reached and r.joint == -1
    np.testing.assert_allclose(r.q[-1], q_goal, atol=1e-5)
    assert r.min_margin_rad == pytest.approx(np.radians(2.0), abs=1e-5)


def test_a_camera_path_into_the_table_is_refused_and_one_that_stops_short_is_not() -> None:
    reach = ArmReach("ur3")
    q0 = np.array(ROBOTS["ur3"].home_q)  # the camera 0.32 m above the table, looking down
    T0 = ur3_dh.fk_camera(q0)
    assert T0[2, 3] == pytest.approx(0.324, abs=1e-3)
    down = np.eye(4)
    down[2, 3] = -0.33  # the camera's centre below the table top
    r = reach.follow(q0, camera_path(T0, down @ T0, 0.005, 1.0))
    assert not r.reached and r.contact is not None and r.contact[1] == "table_top"
    # the camera housing is larger than its clearance: it meets the table before its
    # centre gets there
    assert 0.5 < r.fraction < 0.33 / 0.33
    assert r.q[-1].shape == (6,)
    down[2, 3] = -0.2  # 12 cm above the table
    assert reach.follow(q0, camera_path(T0, down @ T0, 0.005, 1.0)).reached


def test_every_suite_task_is_within_the_ur3s_reach_from_its_usual_start() -> None:
    # the UR3's suite is unchanged by the check: nothing refused, the start kept
    for f in suite_files():
        sc = load_scenario(f)
        plan = plan_start(sc)
        _, q_ls = initial_state(sc)
        assert plan.postures == 1 and np.array_equal(plan.q0, q_ls), f.stem


def test_the_pandas_start_postures_all_put_the_camera_at_the_start() -> None:
    sc = load_scenario(ROOT / "scenarios" / "suite" / "rot_p135.toml", robot="panda")
    T0, _ = task_poses(sc)
    _, q_ls = initial_state(sc)
    from ibvs_sim.experiment.reachability import arm_reach

    tried = list(start_postures(sc, arm_reach("panda"), q_ls, T0))
    assert len(tried) > 10
    rng = ROBOTS["panda"].range_array()
    spread = np.ptp(np.array(tried), axis=0)
    assert spread.max() > 1.0  # different postures, not one
    for q in tried:
        T = dh_tables.panda_fk_camera(q)  # Franka's DH table, not the MuJoCo model
        assert np.linalg.norm(T[:3, 3] - T0[:3, 3]) < REACH_TOL
        assert rotation_error(T[:3, :3], T0[:3, :3]) < REACH_TOL
        assert np.all(q >= rng[:, 0]) and np.all(q <= rng[:, 1])


def _far_task(tmp_path: Path, x: float) -> Path:
    text = (ROOT / "scenarios" / "suite" / "tilt_m120_25.toml").read_text()
    text = text.replace(
        "side_m = 0.065", f"side_m = 0.065\nposition_m = [{x}, 0.0, 0.02]\nrpy_deg = [0, 0, 0]"
    )
    p = tmp_path / f"far_{int(x * 100)}.toml"
    p.write_text(text)
    return p


def test_a_goal_beyond_the_pandas_reach_is_refused_in_one_line_and_one_inside_is_not(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the start is reachable in both; the goal's tilted view 0.85 m out stretches the
    # elbow (joint 4) to its limit, at 0.80 m it does not
    far = load_scenario(_far_task(tmp_path, 0.85), robot="panda")
    initial_state(far)  # the start alone is within reach
    with pytest.raises(OutOfReachError) as exc:
        plan_start(far)
    msg = str(exc.value)
    assert "\n" not in msg and "out of the Panda's reach" in msg and "joint 4" in msg
    plan = plan_start(load_scenario(_far_task(tmp_path, 0.80), robot="panda"))
    assert plan.path.reached and plan.path.min_margin_rad > 0
    # the command line: the one line, exit status 2
    assert main(["run", str(_far_task(tmp_path, 0.85)), "--robot", "panda", "--oracle"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "out of the Panda's reach" in err[0]


def test_the_suite_lists_out_of_reach_rows_apart_and_counts_neither_way() -> None:
    ok = row_from_metrics(
        task="a",
        controller="fampc",
        final_error_px=0.1,
        settle_s=1.0,
        violation_px=0.0,
        speeds=(0.1, 0.1),
        accels=(0.1, 0.1),
        bounds=(0.3, 0.3, 0.6, 0.6),
        stall=False,
    )
    refused = error_row("b", "fampc", "b is out of the Panda's reach: ...", out_of_reach=True)
    failed = error_row("c", "fampc", "something else")
    lines = format_suite_table([ok, refused, failed]).splitlines()
    assert lines[-1] == "1 of 2 runs pass; 1 out of reach"
    assert any(line.startswith("c ") and "not run" in line for line in lines)
    apart = lines.index("out of the arm's reach (not run, neither passed nor failed):")
    assert "b is out of the Panda's reach" in lines[apart + 1]


def test_a_half_turn_about_the_optical_axis_is_beyond_the_pandas_last_joint() -> None:
    # rot_p180: every start posture's straight path needs joint 7 past its range
    sc = load_scenario(ROOT / "scenarios" / "suite" / "rot_p180.toml", robot="panda")
    with pytest.raises(OutOfReachError) as exc:
        plan_start(sc)
    msg = str(exc.value)
    assert msg.startswith("rot_p180 is out of the Panda's reach") and "joint 7 at" in msg
    needed = float(msg.split("joint 7 at ")[1].split(" deg")[0])
    assert abs(needed) > 166.0


@pytest.mark.parametrize(
    ("field", "value"),
    [("step_m", 0.0), ("postures", 2.5), ("centring", -1.0), ("iterations", "9")],
)
def test_settings_a_check_cannot_run_with_are_refused_in_one_line(field, value):
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.experiment.reachability import ArmReach, ReachSettings

    with pytest.raises(ConfigError, match=rf"^ReachSettings\.{field}="):
        ArmReach("ur3", ReachSettings(**{field: value}))
