"""The realistic camera away from the defaults: other control periods, tag sizes and frame
rates (the frame clock's timing, convergence judged on the exact projection)."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import resolve_scenario_path, scenario_from_table

with resolve_scenario_path("test1").open("rb") as fh:
    TEST1 = tomllib.load(fh)


def _scenario(Ts: float, side_m: float, frame_rate_hz: float, duration_s: float):
    raw = copy.deepcopy(TEST1)
    raw["duration_s"] = duration_s
    raw["controller"]["Ts"] = Ts
    raw["target"]["side_m"] = side_m
    raw["camera"] = {"profile": "realsense", "frame_rate_hz": frame_rate_hz}
    return scenario_from_table(raw, "test1 variant", default_name="test1_variant")


@pytest.mark.parametrize(
    ("Ts", "side_m", "rate", "oracle"),
    [
        (0.02, 0.065, 30.0, True),  # control twice as fast as the paper's, frames slower
        (0.05, 0.08, 25.0, True),  # a larger tag, one frame per 0.04 s under 0.05 s control
        (0.04, 0.05, 30.0, False),  # rendered: a small tag at the paper's period
    ],
)
def test_frames_keep_their_clock_and_the_task_converges(Ts, side_m, rate, oracle):
    sc = _scenario(Ts, side_m, rate, duration_s=8.0 if oracle else 5.0)
    tr = run_scenario(sc, "fampc", oracle=oracle)
    period, latency = 1.0 / rate, sc.sensor.latency_steps * Ts
    ft, age = np.asarray(tr.frame_time_s), np.asarray(tr.frame_age_s)
    used = np.isfinite(ft)
    assert used.mean() > 0.9
    # a frame starts its exposure at a multiple of the camera's period and stands for its
    # exposure middle; the controller gets the newest frame complete (exposure and
    # readout over) ``latency`` before the step: never from the future, at most a frame
    # period older than that
    half = 0.5 * (sc.camera.exposure_s + sc.camera.readout_s)
    k = (ft[used] - half) / period
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    assert np.all(age[used] >= latency + half - 1e-9)
    assert np.all(age[used] <= latency + half + period + 1e-9)
    # and not older than needed: the age spans the frame period (the clocks drift apart)
    assert np.ptp(age[used]) > 0.5 * min(period, Ts)
    # convergence on the exact projection, not the noisy measurement
    err = np.linalg.norm(np.asarray(tr.features_true) - np.asarray(sc.desired_px), axis=-1)
    assert err[-1].mean() < 1.0
    speed = np.abs(np.asarray(tr.twist_measured)[:, :3]).max()
    assert speed <= sc.controller.v_max * 1.02


def test_a_readout_longer_than_the_frame_period_is_refused():
    """The profile's 15 ms rolling-shutter readout cannot repeat every 10 ms (100 fps); at
    60 fps it fits (a rolling shutter exposes the next frame's first rows meanwhile)."""
    with pytest.raises(ConfigError, match=r"camera\.readout_s = 0\.015 is invalid: longer than"):
        _scenario(0.01, 0.065, 100.0, duration_s=1.0)
    _scenario(0.02, 0.065, 60.0, duration_s=1.0)
