"""Near a singularity: the drift rows keep the measured camera motion within its bounds,
and the damper's speed-dependent floor lets the arm reach a goal below its full floor.

The start of ``tilt_m120_25`` lies where the UR3's manipulability is below the damper's
floor; the image-space path retreats the camera and stretches the elbow, so holding a
twist needs fast-growing joint velocities. Without the drift rows the IK has to cut the
twist, and the measured acceleration reaches several times its bound; with them it stays
within the suite's 1.15x.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.studies.suite import builtin_suite_dir, task_row


def _run(task: str, **change: object) -> Trajectory:
    """Run a suite task (FAMPC, exact features) with ``change`` made to every ArmState."""
    sc = load_scenario(builtin_suite_dir() / f"{task}.toml")
    loop = ServoLoop(sc, "fampc", oracle=True)
    if change:
        plain = loop.arm_state
        loop.arm_state = lambda: dataclasses.replace(plain(), **change)  # type: ignore[method-assign]
    with loop:
        return loop.run()


def _bound_ratios(tr: Trajectory, task: str) -> tuple[float, float]:
    """Measured (acceleration, speed) as the largest ratio to their bounds (the suite's)."""
    row = task_row(tr, load_scenario(builtin_suite_dir() / f"{task}.toml"), task)
    accel = max(row["accel_ratio_linear"], row["accel_ratio_angular"])
    speed = max(row["speed_ratio_linear"], row["speed_ratio_angular"])
    return accel, speed


@pytest.mark.parametrize("drift", [True, False])
def test_drift_rows_keep_the_measured_acceleration_near_a_singularity(drift: bool) -> None:
    tr = _run("tilt_m120_25") if drift else _run("tilt_m120_25", jacobian_ahead=None)
    accel, speed = _bound_ratios(tr, "tilt_m120_25")
    if drift:
        assert accel <= 1.15 and speed <= 1.02
    else:
        assert accel > 1.5  # the mechanism matters: without it the bound is broken


@pytest.mark.parametrize("speed_floor", [True, False])
def test_a_goal_below_the_full_floor_is_reached_with_the_speed_dependent_floor(
    speed_floor: bool,
) -> None:
    """``goal_perspective_close``: the goal pose's manipulability is about 0.007, below the
    damper's full floor (0.0125) but above its floor at rest (the IK's threshold, 0.005)."""
    task = "goal_perspective_close"
    tr = _run(task) if speed_floor else _run(task, manipulability_min_at_rest=None)
    final = float(np.linalg.norm(tr.features_true[-1] - tr.desired, axis=1).mean())
    if speed_floor:
        assert final < 1.0 and not tr.stalled
        assert float(tr.manipulability[-1]) < 0.0125  # the goal does lie below the full floor
        accel, speed = _bound_ratios(tr, task)
        assert accel <= 1.15 and speed <= 1.02
    else:
        assert final > 1.0 and tr.stalled  # the full floor holds the arm short of the goal
