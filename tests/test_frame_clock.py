"""The camera's own frame clock: frame times, ages, the state history, the delay compensation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from ibvs_sim.control.delay_compensator import DelayCompensator
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import T_world_cv_from_mjcam
from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.sensor.camera_config import CameraConfig
from ibvs_sim.sensor.frame_clock import FrameClock

FPS = 30.0
NO_NOISE = {"pixel_noise_px": 0.0, "depth_noise_k_per_m": 0.0, "drop_probability": 0.0}


def _scenario(latency: int = 1, **camera: object):
    sc = load_scenario("test1")
    return sc.replace(
        camera=CameraConfig(**camera),  # type: ignore[arg-type]
        sensor=dataclasses.replace(sc.sensor, latency_steps=latency, **NO_NOISE),
    )


@pytest.mark.parametrize("latency", [0, 2])
def test_frames_at_30_hz_under_25_hz_control_are_on_their_grid_and_never_from_the_future(
    latency: int,
) -> None:
    exposure, readout = 0.008, 0.012
    sc = _scenario(latency, frame_rate_hz=FPS, exposure_s=exposure, readout_s=readout)
    assert sc.controller.Ts == pytest.approx(0.04)  # 25 Hz control
    tr = run_scenario(sc, "fampc", oracle=True, duration_s=1.2)
    half = (exposure + readout) / 2
    # every used frame's exposure middle sits on the camera's own 1/30 s grid
    n = (tr.frame_time_s - half) * FPS
    np.testing.assert_allclose(n, np.round(n), atol=1e-9)
    used = np.unique(np.round(n))
    # consecutive steps use the next frame or skip one (30 frames/s, 25 steps/s)
    assert set(np.diff(used)) <= {1.0, 2.0}
    assert np.isin(np.diff(used), 1.0).mean() > 0.7
    # a frame's completion is never after the step's time less the latency
    complete = tr.frame_time_s + half
    lat_s = latency * sc.controller.Ts
    assert np.all(complete <= tr.t - lat_s + 1e-9)
    # the age is the latency, half the frame's span, and at most one frame period more
    np.testing.assert_allclose(tr.frame_age_s, tr.t - tr.frame_time_s)
    assert np.all(tr.frame_age_s >= lat_s + half - 1e-9)
    assert np.all(tr.frame_age_s <= lat_s + half + 1 / FPS + 1e-9)
    # it is the newest one: the next frame was not complete yet
    assert np.all(complete + 1 / FPS > tr.t - lat_s)


def test_frame_clock_newest_frame_by_hand() -> None:
    c = FrameClock(period_s=1 / 30, exposure_s=0.01, readout_s=0.02, latency_s=0.04)
    # frame 3 starts at 0.1 s and is complete at 0.13 s, usable from 0.17 s
    assert c.newest(0.17) == 3
    assert c.newest(0.1699) == 2
    assert c.middle(3) == pytest.approx(0.115)
    assert c.newest(0.0) < 0  # before the run: frames of the camera at rest
    with pytest.raises(ConfigError, match="frame period"):
        FrameClock(period_s=0.0)


def test_the_used_oracle_frame_is_the_exact_projection_at_the_frame_time() -> None:
    """Frames whose exposure middle falls on a control step (every 0.2 s at 30 Hz and
    25 Hz, exposure 0) are the exact projection of that step's true corners."""
    sc = _scenario(1, frame_rate_hz=FPS)
    tr = run_scenario(sc, "mpc-l", oracle=True, duration_s=1.6)
    step_of = {round(t, 9): k for k, t in enumerate(tr.t)}
    checked = 0
    for k, tf in enumerate(tr.frame_time_s):
        j = step_of.get(round(float(tf), 9))
        if j is None or tf <= 0:
            continue
        np.testing.assert_allclose(tr.features[k], tr.features_true[j], atol=1e-9)
        checked += 1
    assert checked >= 6
    # and frames between steps lie between the projections of the steps around them
    # (the camera moves smoothly): within the motion of one period
    k = int(np.argmax((tr.frame_time_s % sc.controller.Ts > 0.01) & (tr.frame_time_s > 0.2)))
    tf = tr.frame_time_s[k]
    j = math.floor(tf / sc.controller.Ts)
    lo, hi = tr.features_true[j], tr.features_true[j + 1]
    assert np.all(np.minimum(lo, hi) - 0.05 <= tr.features[k])
    assert np.all(tr.features[k] <= np.maximum(lo, hi) + 0.05)
    assert not np.allclose(tr.features[k], lo, atol=1e-3)


def test_scene_at_a_step_time_is_the_simulated_state_of_that_step() -> None:
    sc = _scenario(1, frame_rate_hz=FPS)
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        tr = loop.run(0.8)
        history = loop.plant.history
        assert history is not None
        cam_id = loop.source.cam_id
        for k in (0, 5, 13, 19):
            d = history.scene_at(tr.t[k])
            T = T_world_cv_from_mjcam(d.cam_xpos[cam_id], d.cam_xmat[cam_id])
            np.testing.assert_allclose(T, tr.T_world_cam[k], atol=1e-12)
        # before the run the arm rested at its initial joints
        np.testing.assert_array_equal(history.joints_at(-0.5), history.joints_at(0.0))
        with pytest.raises(ConfigError, match="no state at"):
            history.scene_at(history.newest_s + 0.01)


def test_without_a_frame_rate_one_frame_per_step_and_no_clock() -> None:
    sc = _scenario(2)
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        assert loop.clock is None and loop.plant.history is None
        assert loop.plant.servo.on_substep is None
        tr = loop.run(0.6)
    np.testing.assert_allclose(tr.frame_time_s, np.maximum(0.0, tr.t - 2 * 0.04), atol=1e-12)


def test_a_clock_at_the_control_rate_gives_the_per_step_trajectory() -> None:
    """25 frames/s with no exposure: the same frames as one per step, through the clock,
    the state history and the age-based delay compensation."""
    for latency in (0, 2):
        plain = run_scenario(_scenario(latency), "fampc", oracle=True, duration_s=3.0)
        clocked = run_scenario(
            _scenario(latency, frame_rate_hz=25.0), "fampc", oracle=True, duration_s=3.0
        )
        np.testing.assert_allclose(clocked.features, plain.features, atol=1e-6)
        np.testing.assert_allclose(clocked.twist_cmd, plain.twist_cmd, atol=1e-6)
        np.testing.assert_allclose(clocked.q, plain.q, atol=1e-7)


def _exact_motion(u: np.ndarray, s: float) -> np.ndarray:
    """``T_cam(t+s)_cam(t)`` under the body twist ``u`` held for ``s`` (matrix exponential)."""
    X = np.zeros((4, 4))
    w = u[3:]
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = u[:3]
    return np.linalg.inv(expm(X * s))


def test_delay_compensation_by_a_fractional_age_is_exact_for_a_held_twist() -> None:
    K, Ts = PAPER_INTRINSICS, 0.04
    u = np.array([0.05, -0.03, 0.04, 0.1, -0.2, 0.15])
    P = np.array(
        [[0.03, 0.02, 0.3], [-0.03, 0.02, 0.32], [-0.03, -0.02, 0.31], [0.02, -0.03, 0.29]]
    )
    comp = DelayCompensator(K, Ts, 0, max_age_s=0.1)
    p, Z = K.project(P), P[:, 2]
    for k in range(6):
        age = 0.0517 if k >= 3 else 0.0
        out, Zo = comp.step(p, Z, u, age_s=age)
    # at step 5 the frame is 0.0517 s old, all of it under the held twist u
    T = _exact_motion(u, 0.0517)
    P_now = P @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(out, K.project(P_now), atol=1e-9)
    np.testing.assert_allclose(Zo, P_now[:, 2], atol=1e-12)


def test_delay_compensation_by_whole_periods_matches_the_latency_steps_one() -> None:
    K, Ts = PAPER_INTRINSICS, 0.04
    rng = np.random.default_rng(0)
    a, b = DelayCompensator(K, Ts, 2), DelayCompensator(K, Ts, 2, max_age_s=0.2)
    p = np.array([[300.0, 200.0], [360.0, 205.0], [355.0, 260.0], [298.0, 255.0]])
    Z = np.full(4, 0.3)
    for k in range(8):
        u = rng.normal(scale=0.1, size=6)
        ra = a.step(p, Z, u)
        rb = b.step(p, Z, u, age_s=min(k, 2) * Ts)
        np.testing.assert_allclose(rb[0], ra[0], atol=1e-9)
    # a frame from before the run: the camera was at rest then
    c = DelayCompensator(K, Ts, 0, max_age_s=0.2)
    out, _ = c.step(p, Z, np.zeros(6), age_s=0.07)
    np.testing.assert_array_equal(out, p)
    with pytest.raises(ConfigError, match="outside"):
        c.step(p, Z, np.zeros(6), age_s=0.5)


def test_a_rendered_frame_integrates_the_scene_over_its_own_exposure_and_readout() -> None:
    """The loop announces each frame's span to a camera whose frame spans time: the frame
    is formed from the state history at the subframe instants of that frame (not from a
    still scene at its middle), and its time is the clock's."""
    exposure, readout = 0.008, 0.012
    sc = _scenario(1, frame_rate_hz=FPS, exposure_s=exposure, readout_s=readout, subframes=3)
    clock = FrameClock(1.0 / FPS, exposure, readout)
    with ServoLoop(sc, "fampc") as loop:
        for _ in range(6):
            loop.observe()
            formed = loop.sensor.source.last_formed
            n = loop.frame_index
            assert formed is not None
            np.testing.assert_allclose(
                formed.times, np.linspace(clock.start(n), clock.complete(n), 3), atol=1e-12
            )
            assert formed.frame_time_s == pytest.approx(clock.middle(n), abs=1e-12)
            assert loop.frame_time_s == pytest.approx(clock.middle(n), abs=1e-12)
            loop.act(np.array([0.02, -0.01, 0.0, 0.0, 0.0, 0.05]))
