"""Scripted faults in the loop: no crash, bounded commands, logged events, recovery."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.faults import Fault, inject_faults
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.setup_pose import target_pose

TS = 0.04
DU = 0.6 * TS


def _run(faults: list[Fault], *, oracle: bool = True, controller: str = "fampc", dur: float = 5.0):
    sc = load_scenario("test2")
    with ServoLoop(sc, controller, oracle=oracle, seed=1) as loop:
        inject_faults(loop, faults)
        return loop.run(dur)


def _assert_bounded(tr) -> None:
    assert np.all(np.isfinite(tr.twist_cmd))
    assert np.abs(tr.twist_cmd).max() <= 0.3 + 1e-9
    assert np.abs(np.diff(tr.twist_cmd, axis=0)).max() <= DU + 1e-9
    assert np.all(np.abs(tr.qdot) <= joint_speed_limits_default() + 1e-9)


def joint_speed_limits_default() -> np.ndarray:
    sc = load_scenario("test2")
    with ServoLoop(sc, "ibvs", oracle=True) as loop:
        return loop.robot.speed_limit_array()


def _window(tr, f: Fault, latency: int = 1) -> np.ndarray:
    """Steps whose (delayed) measurement was taken while the fault was on."""
    taken = tr.t - latency * TS
    return (taken >= f.start_s - 1e-9) & (taken < f.end_s - 1e-9)


def _events(tr, kind: str) -> list[tuple[float, str]]:
    return [(e["t"], e["event"]) for e in tr.meta["faults"] if e["kind"] == kind]


@pytest.mark.parametrize("oracle", [True, False])
def test_occlusion_decelerates_then_servoing_resumes(oracle: bool) -> None:
    f = Fault("occlusion", 1.0, 1.4)
    tr = _run([f], oracle=oracle)
    w = _window(tr, f)
    assert np.all(tr.detection_status[w] == "not_found")
    assert np.all(tr.control_status[w] == "fallback")
    _assert_bounded(tr)
    assert _events(tr, "occlusion") == [(1.0, "start"), (1.4, "end")]
    assert tr.metrics().final_error_px < 1.0


@pytest.mark.parametrize(("kind", "oracle"), [("nan_depth", False), ("zero_depth", True)])
def test_invalid_depth_is_reported_and_recovered(kind: str, oracle: bool) -> None:
    f = Fault(kind, 0.8, 1.2)
    tr = _run([f], oracle=oracle)
    w = _window(tr, f)
    assert np.all(tr.detection_status[w] == "depth_invalid")
    assert np.all(tr.control_status[w] == "fallback")
    assert np.all(np.isnan(tr.depths[w]))
    _assert_bounded(tr)
    assert tr.metrics().final_error_px < 1.0


def test_tag_leaving_the_image_and_coming_back() -> None:
    # 0.25 m along the tag's own x axis, in its plane: ~480 px at the goal's 0.2 m depth
    shift = target_pose(load_scenario("test2").target)[:3, :3] @ np.array([0.25, 0.0, 0.0])
    f = Fault("tag_shift", 1.0, 1.6, shift_m=tuple(shift))
    tr = _run([f], dur=6.0)
    w = _window(tr, f)
    assert np.all(tr.detection_status[w] != "ok")
    # the exact projection shows the tag really left the image
    on = (tr.t >= f.start_s - 1e-9) & (tr.t < f.end_s - 1e-9)
    f_true = tr.features_true[on]
    u, v = f_true[..., 0], f_true[..., 1]
    assert np.all((u < 0) | (u > 640) | (v < 0) | (v > 480))
    _assert_bounded(tr)
    assert tr.metrics().final_error_px < 1.0


def test_qp_failure_gives_the_reported_safe_fallback() -> None:
    f = Fault("qp_failure", 1.0, 1.3)
    sc = load_scenario("test2")
    with ServoLoop(sc, "mpc-l", oracle=True, seed=1) as loop:
        inj = inject_faults(loop, [f])
        outs = []
        tr = loop.run(4.0, on_step=lambda lp, k: outs.append(lp.last_output))
    failed = [o for o, t in zip(outs, tr.t, strict=True) if 1.0 <= t < 1.3]
    assert failed and all(o.status == "fallback" for o in failed)
    assert all("injected" in o.solver_status for o in failed)
    _assert_bounded(tr)
    assert inj.events[0] == {"t": 1.0, "kind": "qp_failure", "event": "start"}
    assert tr.metrics().final_error_px < 1.0


def test_qp_failure_needs_a_qp_controller() -> None:
    sc = load_scenario("test2")
    with ServoLoop(sc, "ibvs", oracle=True) as loop, pytest.raises(ConfigError, match="QP"):
        inject_faults(loop, [Fault("qp_failure", 0.0, 1.0)])


def test_bad_fault_definitions_are_rejected() -> None:
    with pytest.raises(ConfigError, match="valid"):
        Fault("earthquake", 0.0, 1.0)
    with pytest.raises(ConfigError, match="end_s"):
        Fault("occlusion", 2.0, 1.0)


def test_arm_driven_into_a_wrist_singularity_and_a_joint_limit() -> None:
    sc = load_scenario("test2")
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        vmax = loop.robot.speed_limit_array()
        lo, hi = loop.robot.range_array().T
        # near the wrist singularity: wrist_2 at 0.05 rad, then a twist that straightens it
        q = loop.q0.copy()
        q[4] = -0.05
        loop.reset(q0=q)
        for _ in range(50):
            qd, _ = loop.act(np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0]))
            assert np.all(np.isfinite(qd)) and np.all(np.abs(qd) <= vmax + 1e-9)
        # near a joint limit: wrist_1 0.02 rad from its upper limit, pushed toward it by
        # the camera twist that turns wrist_1 alone (the tool joint, wrist_3, has no limit)
        q = loop.q0.copy()
        q[3] = hi[3] - 0.02
        loop.reset(q0=q)
        e = np.zeros(6)
        e[3] = 0.5
        for _ in range(50):
            qd, _ = loop.act(loop.arm_state().jacobian @ e)
            assert np.all(np.abs(qd) <= vmax + 1e-9)
        assert loop.plant.q[3] <= hi[3] + 1e-6 and np.all(loop.plant.q[:5] >= lo[:5] - 1e-6)


def test_fault_events_and_statuses_reach_the_recording(tmp_path: Path) -> None:
    from ibvs_sim.record.recording import Recording
    from ibvs_sim.record.replay import read_recording

    f = Fault("occlusion", 0.4, 0.8)
    sc = load_scenario("test2")
    path = tmp_path / "fault.rrd"
    with ServoLoop(sc, "fampc", oracle=True, seed=1) as loop:
        inject_faults(loop, [f])
        with Recording(path, ["fampc"]) as rec:
            tr = rec.record(loop, 1.5)
    got = read_recording(path).episodes["fampc"].trajectory
    np.testing.assert_array_equal(got.detection_status, tr.detection_status)
    assert "not_found" in set(got.detection_status)
    assert got.meta["faults"] == tr.meta["faults"]
