"""Near a singularity: the drift rows keep the measured camera motion within its bounds.

The start of ``tilt_m120_25`` lies where the UR3's manipulability is below the damper's
floor; the image-space path retreats the camera and stretches the elbow, so holding a
twist needs fast-growing joint velocities. Without the drift rows the IK has to cut the
twist, and the measured acceleration reaches several times its bound; with them it stays
within the suite's 1.15x.
"""

from __future__ import annotations

import dataclasses

import pytest

from ibvs_sim.runner import ServoLoop
from ibvs_sim.scenario import load_scenario
from ibvs_sim.suite import builtin_suite_dir


def _run(drift: bool) -> tuple[float, float]:
    sc = load_scenario(builtin_suite_dir() / "tilt_m120_25.toml")
    loop = ServoLoop(sc, "fampc", oracle=True)
    if not drift:
        plain = loop.arm_state
        loop.arm_state = lambda: dataclasses.replace(plain(), jacobian_ahead=None)  # type: ignore[method-assign]
    with loop:
        tr = loop.run()
    m = tr.metrics()
    c = sc.controller
    accel = max(m.max_linear_accel / c.a_lin_max, m.max_angular_accel / c.a_ang_max)
    speed = max(m.max_linear_speed / c.v_max, m.max_angular_speed / c.w_max)
    return accel, speed


@pytest.mark.parametrize("drift", [True, False])
def test_drift_rows_keep_the_measured_acceleration_near_a_singularity(drift: bool) -> None:
    accel, speed = _run(drift)
    if drift:
        assert accel <= 1.15 and speed <= 1.02
    else:
        assert accel > 1.5  # the mechanism matters: without it the bound is broken
