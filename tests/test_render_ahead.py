"""Rendering the next frame while the loop computes a step changes no result.

With a latency of at least one period the frame taken at step k is first used at step
k + 1, so :meth:`ServoLoop.run` renders and detects it on the renderer's GL thread while
step k's controller, IK and physics run. The sequential loop is the oracle: the same
scenario (with pixel and depth noise and dropped frames, which draw from the generator)
must give the same trajectory, bit for bit, and leave the generator in the same state.
"""

from __future__ import annotations

import dataclasses
import gc
import threading

import mujoco
import numpy as np
import pytest

from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import Scenario, load_scenario
from ibvs_sim.experiment.trajectory import STEP_FIELDS, Trajectory
from ibvs_sim.sensor.render_ahead import RenderAhead
from ibvs_sim.sensor.stage import WrappingStage
from ibvs_sim.sim import render as render_module
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA
from ibvs_sim.vision.tracking import TagTracker


def _scenario(latency: int, drop: float = 0.15) -> Scenario:
    sc = load_scenario("test1")
    sensor = dataclasses.replace(
        sc.sensor,
        latency_steps=latency,
        drop_probability=drop,
        pixel_noise_px=0.5,
        depth_noise_k_per_m=0.01,
    )
    return sc.replace(sensor=sensor)


def _run(sc: Scenario, ahead: bool, duration_s: float) -> tuple[Trajectory, dict, bool]:
    with ServoLoop(sc, "fampc") as loop:
        loop.render_ahead = ahead
        used = loop.renders_ahead()
        traj = loop.run(duration_s)
        return traj, loop.rng.bit_generator.state, used


def _assert_same(a: Trajectory, b: Trajectory) -> None:
    for name in STEP_FIELDS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        if name == "solve_time_s":  # wall-clock time, not a result
            continue
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


@pytest.mark.parametrize("latency", [1, 2])
def test_rendering_ahead_gives_the_sequential_trajectory_bit_for_bit(latency: int) -> None:
    sc = _scenario(latency)
    ahead, state_ahead, used_ahead = _run(sc, True, 3.0)
    seq, state_seq, used_seq = _run(sc, False, 3.0)
    assert used_ahead and not used_seq
    status = list(seq.detection_status)
    # the case exercises drops and detections both (the generator decides both)
    assert "dropped" in status and status.count("ok") > len(status) / 2
    _assert_same(ahead, seq)
    assert state_ahead == state_seq  # the generator was drawn the same number of times


def test_rendering_ahead_with_the_feedforward_on_a_moving_target_is_bit_for_bit() -> None:
    sc = load_scenario("moving")
    sensor = dataclasses.replace(sc.sensor, latency_steps=2, drop_probability=0.15)
    sc = sc.replace(sensor=sensor)
    ahead, state_ahead, used_ahead = _run(sc, True, 4.0)
    seq, state_seq, used_seq = _run(sc, False, 4.0)
    assert used_ahead and not used_seq
    assert ahead.meta["feedforward"] and "dropped" in list(seq.detection_status)
    _assert_same(ahead, seq)
    assert state_ahead == state_seq


def test_latency_zero_runs_sequentially_and_converges() -> None:
    sc = _scenario(0, drop=0.0)
    with ServoLoop(sc, "fampc") as loop:
        assert not loop.renders_ahead()
        traj = loop.run(4.0)
    err = np.abs(np.asarray(traj.features[-1]) - sc.desired_px).max()
    assert err < 2.0  # test1 converges within about 2 s


def test_every_gl_call_runs_on_the_renderers_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    threads: dict[str, set[int]] = {"render": set(), "read": set(), "detect": set()}

    def spy(kind: str, fn):  # type: ignore[no-untyped-def]
        def wrapped(*args, **kwargs):  # type: ignore[no-untyped-def]
            threads[kind].add(threading.get_ident())
            return fn(*args, **kwargs)

        return wrapped

    monkeypatch.setattr(mujoco, "mjr_render", spy("render", mujoco.mjr_render))
    monkeypatch.setattr(mujoco, "mjr_readPixels", spy("read", mujoco.mjr_readPixels))
    monkeypatch.setattr(TagTracker, "detect", spy("detect", TagTracker.detect))
    with ServoLoop(_scenario(1), "fampc") as loop:
        assert loop.renders_ahead()
        loop.run(0.5)
        gl = loop.renderer.gl_thread_id  # type: ignore[union-attr]
        frame = loop.source.last_frame  # full depth read back from the main thread's call
        loop.renderer.render_rgb(loop.data)  # type: ignore[union-attr]
    assert frame is not None and np.isfinite(frame[1]).any()
    assert gl is not None and gl != threading.get_ident()
    # detection runs in the loop's thread while the next frame renders
    assert threads == {"render": {gl}, "read": {gl}, "detect": {threading.get_ident()}}


def test_after_a_run_the_last_frame_is_the_sequential_runs_last_frame() -> None:
    sc = _scenario(1, drop=0.0)
    frames = {}
    for ahead in (True, False):
        with ServoLoop(sc, "fampc") as loop:
            loop.render_ahead = ahead
            loop.run(0.4)
            rgb, depth = loop.source.last_frame  # type: ignore[misc, union-attr]
            frames[ahead] = (rgb.copy(), depth.copy())
    assert np.array_equal(frames[True][0], frames[False][0])
    assert np.array_equal(frames[True][1], frames[False][1])
    assert np.isfinite(frames[True][1]).mean() > 0.5  # a real depth image


def test_a_sequential_run_renders_in_the_loops_own_thread() -> None:
    with ServoLoop(_scenario(1), "fampc") as loop:
        loop.render_ahead = False
        loop.run(0.2)
        assert loop.renderer.gl_thread_id == threading.get_ident()  # type: ignore[union-attr]
        # a renderer opened without a thread still renders ahead, one frame at a time
        loop.render_ahead = True
        ahead = loop.run(1.0)
    _assert_same(ahead, _run(_scenario(1), False, 1.0)[0])


def test_a_step_hook_keeps_the_sequential_path() -> None:
    with ServoLoop(_scenario(1), "fampc") as loop:
        assert loop.renders_ahead(None)
        assert not loop.renders_ahead(lambda lp, k: None)


def test_close_with_a_frame_in_flight_finishes_it_and_frees_the_context() -> None:
    before = RgbdRenderer.live_contexts
    loop = ServoLoop(_scenario(1, drop=0.0), "fampc")
    loop.renderer.open(threaded=True)  # type: ignore[union-attr]
    ahead = loop._ahead = RenderAhead(loop.sensor)
    ahead.take(0, loop.data, loop.rng)  # the first step measures its own frame
    ahead.take(1, loop.data, loop.rng)  # the second leaves its frame in flight
    assert ahead.inflight is not None
    frame = ahead.inflight[1]
    gl = loop.renderer.gl_thread_id  # type: ignore[union-attr]
    loop.close()
    assert RgbdRenderer.live_contexts == before
    assert frame.done()
    rgb, depth = frame.result()  # the frame outlives its renderer
    assert rgb.shape == (*depth.shape, 3) and np.isfinite(depth.full()).mean() > 0.5
    assert all(t.ident != gl for t in threading.enumerate())  # the GL thread has ended


def test_an_interrupted_run_leaves_no_frame_in_flight_and_runs_again() -> None:
    sc = _scenario(1)

    def interrupt(done: int, total: int) -> None:  # a progress callback: still renders ahead
        if done == 5:
            raise KeyboardInterrupt

    with ServoLoop(sc, "fampc") as loop:
        with pytest.raises(KeyboardInterrupt):
            loop.run(1.0, progress=interrupt)
        assert loop._ahead is not None and loop._ahead.inflight is None
        again = loop.run(1.0)
    fresh, _, _ = _run(sc, False, 1.0)
    _assert_same(again, fresh)


def test_a_wrapping_stage_or_a_frame_filter_keeps_the_sequential_path() -> None:
    with ServoLoop(_scenario(1), "fampc") as loop:
        assert loop.renders_ahead()
        stage = loop.sensor.wrap(WrappingStage())
        assert not loop.renders_ahead()
        loop.sensor.unwrap(stage)
        assert loop.renders_ahead()
        loop.source.frame_filters.append(lambda rgb, depth: (rgb, depth))  # type: ignore[attr-defined]
        assert not loop.renders_ahead()


def test_a_loop_renders_ahead_again_once_its_recording_is_done(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A recording hooks into the loop for its episode only: the same loop, run again,
    renders ahead again (and gives the sequential trajectory)."""
    from ibvs_sim.record.recording import Recording

    sc = _scenario(1)
    with ServoLoop(sc, "fampc") as loop:
        with Recording(tmp_path / "a.rrd", ["fampc"]) as rec:
            recorded = rec.record(loop, 0.6)
            assert loop._ahead is None  # the recorded episode measured frame by frame
        assert not loop.hooks and loop.renders_ahead()
        again = loop.run(0.6)
        assert loop._ahead is not None  # this one rendered ahead
    _assert_same(recorded, again)


def test_a_renderer_collected_on_another_renderers_gl_thread_spares_that_context() -> None:
    sc = _scenario(1)
    with ServoLoop(sc, "fampc") as loop:
        loop.renderer.open(threaded=True)  # type: ignore[union-attr]
        threaded = loop.renderer
        before = threaded.render(loop.data)[0]  # type: ignore[union-attr]
        count = RgbdRenderer.live_contexts
        direct = RgbdRenderer(loop.model, "overview" if _has_camera(loop.model) else CAMERA)
        direct.render(loop.data)  # its context is current in this thread
        assert RgbdRenderer.live_contexts == count + 1
        ref = [direct]
        del direct
        # the last reference goes, and the renderer is closed, on the other GL thread
        threaded.call(lambda: ref.clear())  # type: ignore[union-attr]
        gc.collect()
        after = threaded.render(loop.data)[0]  # type: ignore[union-attr]
        assert np.array_equal(before, after)  # the threaded renderer's GL objects are intact
        assert RgbdRenderer.live_contexts == count
        # freed by its own thread at this thread's next GL call of a direct renderer
        with RgbdRenderer(loop.model, CAMERA) as other:
            other.render(loop.data)
        assert not [d for d in render_module._DEFERRED if d[0] == threading.get_ident()]


def _has_camera(model: mujoco.MjModel) -> bool:
    try:
        model.camera("overview")
    except KeyError:
        return False
    return True
