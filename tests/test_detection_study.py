"""The detection-under-motion study on a few views: its reference (the exact projection at
the frame's time), what motion does to the corners, its output and its bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, se3_exp, transform_points
from ibvs_sim.experiment.detection_study import StudyConfig, run_study, sample_views, table
from ibvs_sim.sensor.camera.formation import FrameFormer
from ibvs_sim.sensor.camera.moving import moving_scene
from ibvs_sim.sensor.camera_config import REALSENSE, CameraConfig
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.sim.target import TagSpec, corners_world
from ibvs_sim.vision.detector import DetectorOptions, TagDetector

ROOT = Path(__file__).resolve().parents[1]


def test_a_symmetric_blur_puts_the_corners_at_the_exposure_middle() -> None:
    # A global shutter and a steady motion: the blurred edges are centred where the
    # camera is at mid-exposure, the frame's time the study compares against.
    model = build_freecam_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    side = TagSpec().side_m
    corners = corners_world(model, data, side)
    cam = CameraConfig(exposure_s=0.02, subframes=16)
    former = FrameFormer(model, CAMERA, cam)
    view = sample_views(StudyConfig(views=1, seed=3, margin_px=40.0), former, corners)[0]
    xi = np.array([0.15, -0.1, 0.0, 0.0, 0.0, 0.0])
    t_mid = former.frame_time_s(0.0)
    T0 = view.T_world_cam @ se3_exp(-t_mid * xi)
    place = lambda d, T: set_camera_pose(model, d, T)  # noqa: E731
    frame = former.form(moving_scene(data, place, T0, xi), 0.0)
    det = TagDetector(DetectorOptions(tag_side_m=side)).detect(
        frame.rgb, frame.depth, former.intrinsics
    )
    assert det.ok, det.detail
    K = former.intrinsics

    def error(T) -> float:
        px = K.project(transform_points(inv_T(T), corners))
        return float(np.linalg.norm(det.corners_px - px, axis=1).mean())

    moved_px = error(T0)  # the pose at the exposure's start: half the blur away
    assert error(view.T_world_cam) < 0.15
    assert moved_px > 1.0
    former.close()


@pytest.fixture(scope="module")
def small() -> dict:
    config = StudyConfig(
        views=3,
        seed=1,
        speeds=(0.0, 0.3),
        exposures_s=(0.02,),
        readouts_s=(0.0, 0.03),
        backends=("opencv", "apriltag3"),
        camera=REALSENSE,
    )
    return run_study(config)


def test_a_still_camera_detects_every_view_to_a_tenth_of_a_pixel(small) -> None:
    still = [r for r in small["rows"] if r["speed"] == 0.0]
    assert len(still) == 4  # two backends, two readouts
    for r in still:
        assert r["frames"] == 3 and r["rate"] == 1.0
        assert r["median_px"] < 0.1


def test_a_rolling_shutter_under_motion_moves_the_corners(small) -> None:
    # At 0.3 m/s and 0.3 rad/s a 30 ms readout exposes the tag's top and bottom rows
    # several ms apart: their corners are where the camera was then, a pixel or so off
    # the frame-time projection, much farther than a global shutter's symmetric blur.
    def row(backend, readout, speed):
        (r,) = [
            r
            for r in small["rows"]
            if r["backend"] == backend and r["readout_s"] == readout and r["speed"] == speed
        ]
        return r

    for b in ("opencv", "apriltag3"):
        rolling = row(b, 0.03, 0.3)
        assert rolling["median_px"] > 3.0 * row(b, 0.0, 0.3)["median_px"]
        assert rolling["median_px"] > 5.0 * row(b, 0.03, 0.0)["median_px"]


def test_the_results_are_json_with_a_table(small) -> None:
    text = json.dumps(small)
    back = json.loads(text)
    assert back["config"]["views"] == 3
    assert len(back["rows"]) == 2 * 2 * 2
    assert table(small).count("\n") == 2 + 8 - 1


def test_bad_study_settings_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match="backend 'nope'"):
        StudyConfig(backends=("nope",))
    with pytest.raises(ConfigError, match="exposures_s"):
        StudyConfig(exposures_s=(-0.01,))
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "study_detection.py"), "--views", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "views" in out.stderr
