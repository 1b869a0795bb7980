"""The loop's parts: the plants, the hooks that observe a run, the fault stage.

Oracles: exact SE(3) integration for the free-flying camera; the arm's camera poses
before and after a period (the measured twist) and its Jacobian (the realized twist); the
loop run without hooks or stages (the same trajectory, bit for bit).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import body_twist_between, make_T
from ibvs_sim.experiment.faults import Fault, inject_faults
from ibvs_sim.experiment.freeflyer import FreeFlyingCamera, paper_scenario
from ibvs_sim.experiment.loop_hooks import LoopHook
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.step_record import StepRecord
from ibvs_sim.experiment.trajectory import STEP_FIELDS, Trajectory
from ibvs_sim.plant.arm_plant import ArmPlant
from ibvs_sim.plant.plant import Plant

TS = 0.04


def _scenario(latency: int = 2):
    sc = load_scenario("test1")
    sensor = dataclasses.replace(
        sc.sensor, latency_steps=latency, drop_probability=0.15, pixel_noise_px=0.5
    )
    return sc.replace(sensor=sensor)


def _same(a: Trajectory, b: Trajectory) -> None:
    for name in STEP_FIELDS:
        if name != "solve_time_s":
            x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def test_both_plants_are_plants_and_the_free_camera_integrates_exactly() -> None:
    cam = paper_scenario("test1")
    assert isinstance(cam, Plant) and cam.arm_state() is None
    T0 = cam.camera_pose()
    xi = np.array([0.02, -0.01, 0.03, 0.1, -0.2, 0.05])
    a = cam.act(xi, TS)
    twist_hat = np.zeros((4, 4))
    twist_hat[:3, :3], twist_hat[:3, 3] = _skew(xi[3:]), xi[:3]
    np.testing.assert_allclose(cam.camera_pose(), T0 @ expm(twist_hat * TS), atol=1e-12)
    assert np.array_equal(a.twist_measured, xi) and a.qdot.shape == (0,) and not a.scaled
    with ServoLoop(load_scenario("test1"), "ibvs", oracle=True) as loop:
        assert isinstance(loop.plant, ArmPlant) and isinstance(loop.plant, Plant)
    assert isinstance(FreeFlyingCamera(np.zeros((4, 3)), np.eye(4)), Plant)


def test_the_arm_plant_reports_what_a_period_did() -> None:
    with ServoLoop(load_scenario("test1"), "ibvs", oracle=True) as loop:
        plant = loop.plant
        arm = plant.arm_state()
        assert arm.jacobian.shape == (6, plant.robot.n_joints)
        assert arm.joint_velocity.shape == arm.speed_limits.shape == (plant.robot.n_joints,)
        xi = np.array([0.01, 0.0, -0.01, 0.0, 0.05, 0.0])
        T0, q0 = plant.camera_pose(), plant.q
        a = plant.act(xi, TS)
        assert np.array_equal(a.twist_measured, body_twist_between(T0, plant.camera_pose(), TS))
        np.testing.assert_allclose(a.twist_realized, arm.jacobian @ a.qdot, atol=1e-12)
        assert a.scale == 1.0 and a.limiting_joint == -1 and np.isfinite(a.manipulability)
        # from rest the servo ramps the new set-point in over 6 ms of the 40 ms; once it
        # moves, the camera follows the command over the whole period
        assert np.abs(plant.q - q0 - a.qdot * TS).max() < 0.1 * np.abs(a.qdot * TS).max()
        held = plant.act(xi, TS)
        np.testing.assert_allclose(held.twist_measured, xi, atol=5e-3 * np.linalg.norm(xi))
        # far beyond the joints' limits: scaled down uniformly, the direction kept
        fast = plant.act(20 * xi, TS)
        assert fast.scaled and fast.limiting_joint >= 0
        cos = fast.twist_realized @ xi / np.linalg.norm(fast.twist_realized) / np.linalg.norm(xi)
        assert cos > 0.999
        plant.reset(loop.q0, loop.T_world_tag0)
        np.testing.assert_allclose(plant.q, loop.q0)
        np.testing.assert_allclose(plant.target_pose(), loop.T_world_tag0, atol=1e-12)


class Watcher(LoopHook):
    """Logs what a hook sees, without touching the loop."""

    def __init__(self) -> None:
        self.fresh: list = []
        self.delivered: list = []
        self.q_before_act: list[np.ndarray] = []
        self.rows: list[StepRecord] = []
        self.calls: list[str] = []

    def on_measure(self, loop, measurement) -> None:  # type: ignore[no-untyped-def]
        self.calls.append("measure")
        self.fresh.append(measurement)

    def before_act(self, loop) -> None:  # type: ignore[no-untyped-def]
        self.calls.append("act")
        self.q_before_act.append(loop.plant.q)
        self.delivered.append(loop.last_measurement)

    def on_step(self, loop, k) -> None:  # type: ignore[no-untyped-def]
        self.calls.append("step")
        self.rows.append(loop.last_row)


@pytest.mark.parametrize("oracle", [True, False])
def test_a_hook_sees_every_frame_and_changes_nothing(oracle: bool) -> None:
    sc = _scenario(latency=2)
    dur = 2.0 if oracle else 0.8
    with ServoLoop(sc, "fampc", oracle=oracle) as loop:
        plain = loop.run(dur)
        watcher = Watcher()
        loop.add_hook(watcher)
        with pytest.raises(ConfigError, match="already"):
            loop.add_hook(watcher)
        assert not loop.renders_ahead()
        watched = loop.run(dur)
        loop.remove_hook(watcher)
        assert loop.renders_ahead() == (not oracle)
        # nothing was replaced on the loop or its source
        assert "measure" not in vars(loop.source) and "act" not in vars(loop)
    _same(plain, watched)
    n = len(watched.t)
    assert watcher.calls == ["measure", "act", "step"] * n
    # the measurement used at step k is the one taken at step k - 2 (the first at the start)
    for k in range(n):
        assert watcher.delivered[k] is watcher.fresh[max(0, k - 2)]
    statuses = [f.status for f in watcher.fresh]
    assert "dropped" in statuses and list(watched.detection_status[2:]) == statuses[:-2]
    for k, row in enumerate(watcher.rows):
        assert row["t"] == watched.t[k] and set(row) == set(STEP_FIELDS)
        assert np.array_equal(watcher.q_before_act[k], watched.q[k])


def test_step_records_hold_the_trajectory_fields() -> None:
    from dataclasses import fields

    assert tuple(f.name for f in fields(StepRecord)) == STEP_FIELDS


@pytest.mark.parametrize("oracle", [True, False])
def test_faults_are_a_stage_that_comes_off_again(oracle: bool) -> None:
    sc = _scenario(latency=1)
    faults = [
        Fault("occlusion", 0.2, 0.4),
        Fault("tag_shift", 0.4, 0.6, shift_m=(0.02, 0.0, 0.0)),
        Fault("qp_failure", 0.6, 0.7),
    ]
    with ServoLoop(sc, "fampc", oracle=oracle) as loop:
        plain = loop.run(0.8)
        injector = inject_faults(loop, faults)
        assert loop.sensor.stages == (injector,) and not loop.renders_ahead()
        faulty = loop.run(0.8)
        injector.remove()
        assert loop.sensor.stages == () and loop.renders_ahead() == (not oracle)
        again = loop.run(0.8)
    lost = (faulty.t > 0.2 + 0.04) & (faulty.t < 0.4)
    assert set(faulty.detection_status[lost]) <= {"not_found", "dropped"}
    assert "fallback" in set(faulty.control_status)
    assert [e["event"] for e in faulty.meta["faults"]][:2] == ["start", "end"]
    _same(plain, again)
    assert not np.array_equal(plain.features, faulty.features, equal_nan=True)


def test_the_tag_is_where_the_arm_sees_it() -> None:
    with ServoLoop(load_scenario("test1"), "ibvs", oracle=True) as loop:
        plant = loop.plant
        T = make_T(np.eye(3), [0.3, 0.05, 0.01])
        plant.set_target_pose(T)
        np.testing.assert_allclose(plant.target_pose(), T, atol=1e-12)
        det = loop.source.measure(loop.data)
        P = plant.exact_corners()
        if det.status == "ok":
            np.testing.assert_allclose(det.corners_px, loop.scenario.intrinsics.project(P))
