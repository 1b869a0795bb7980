"""The joints' measured motion against the arm's limits (``run --json``'s ``joints``).

Oracles: joint paths with known speeds, accelerations and margins written by hand; the
simulated run's own commanded joint velocities, which the velocity servo tracks.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.joint_motion import joint_motion
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.summary import joints
from ibvs_sim.sim.robots import ROBOTS

TS = 0.04


@pytest.mark.parametrize("robot", ["ur3", "panda"])
def test_known_speeds_accelerations_and_margins(robot: str) -> None:
    arm = ROBOTS[robot]
    n = arm.n_joints
    vmax, amax = arm.speed_limit_array(), arm.accel_limit_array()
    rng_ = arm.range_array()
    mid = rng_.mean(axis=1)
    K = 30
    t = np.arange(K) * TS
    speed = np.zeros((K - 1, n))
    j_fast, j_acc = 1, n - 1
    speed[:, j_fast] = 0.5 * vmax[j_fast]
    speed[15:, j_fast] = 0.8 * vmax[j_fast]  # one step of 0.3 vmax in one period
    speed[:, j_acc] = np.where(np.arange(K - 1) < 20, 0.0, 0.1)  # one step of 0.1 rad/s
    q = mid + np.vstack([np.zeros(n), np.cumsum(speed * TS, axis=0)])
    jm = joint_motion(q, t, robot)
    assert jm.speed_ratio == pytest.approx(0.8)
    assert jm.speed_joint == arm.joint_names[j_fast]
    acc = {j_fast: 0.3 * vmax[j_fast] / TS / amax[j_fast], j_acc: 0.1 / TS / amax[j_acc]}
    best = max(acc, key=acc.get)
    assert jm.accel_ratio == pytest.approx(acc[best])
    assert jm.accel_joint == arm.joint_names[best]
    room = np.minimum(q - rng_[:, 0], rng_[:, 1] - q)
    j = int(np.argmin(room.min(axis=0)))
    assert jm.margin_deg == pytest.approx(math.degrees(room[:, j].min()))
    assert jm.margin_joint == arm.joint_names[j]


def test_bad_input_is_refused_in_one_line() -> None:
    t = np.arange(5) * TS
    with pytest.raises(ConfigError, match="6 finite joint angles"):
        joint_motion(np.zeros((5, 7)), t, "ur3")
    with pytest.raises(ConfigError, match="increasing"):
        joint_motion(np.zeros((5, 6)), t[::-1], "ur3")


def test_a_run_s_measured_joint_speeds_follow_its_commands_within_the_limits() -> None:
    """On the UR3 (test1, oracle): the measured period-average joint speeds are the
    commanded ones to the servo's tracking error, and below the speed limits."""
    sc = load_scenario("test1")
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        tr = loop.run(4.0)
    jm = joints(tr)
    assert jm is not None
    vmax = ROBOTS["ur3"].speed_limit_array()
    measured = np.diff(tr.q, axis=0) / TS
    assert np.allclose(measured, tr.qdot[:-1], rtol=0, atol=0.02 * vmax.max())
    assert 0.05 < jm.speed_ratio <= 1.0
    cmd_ratio = float(np.max(np.abs(tr.qdot[:-1]) / vmax))
    assert jm.speed_ratio == pytest.approx(cmd_ratio, abs=0.02)


def test_run_json_reports_the_joints() -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ibvs_sim.cli",
            "run",
            "test1",
            "--oracle",
            "--json",
            "--duration",
            "1",
            "--robot",
            "panda",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)["joints"]
    assert set(out) == {
        "speed_ratio",
        "speed_joint",
        "accel_ratio",
        "accel_joint",
        "margin_deg",
        "margin_joint",
    }
    assert out["speed_joint"] in ROBOTS["panda"].joint_names
    assert 0 < out["speed_ratio"] <= 1.0 and 0 < out["margin_deg"] < 360


def test_a_suite_row_carries_the_runs_joint_motion() -> None:
    from pathlib import Path

    from ibvs_sim.experiment.runner import run_scenario
    from ibvs_sim.studies.suite import run_task

    path = Path(__file__).resolve().parents[1] / "scenarios" / "suite" / "scale_160.toml"
    row = run_task(str(path), "fampc", True, duration_s=2.0, robot="ur5e")
    tr = run_scenario(load_scenario(str(path), robot="ur5e"), "fampc", oracle=True, duration_s=2.0)
    jm = joint_motion(tr.q, tr.t, "ur5e")
    assert row["joint_speed_ratio"] == jm.speed_ratio > 0
    assert row["joint_accel_ratio"] == jm.accel_ratio
    assert row["joint_margin_deg"] == jm.margin_deg
