"""The ``[camera]`` and ``[calibration]`` tables: profiles, overrides, one-line errors."""

from __future__ import annotations

import dataclasses

import pytest

from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.experiment.scenario import load_scenario, loads_scenario, resolve_scenario_path
from ibvs_sim.sensor.camera_config import REALSENSE, CalibrationConfig, CameraConfig

TEST1 = resolve_scenario_path("test1").read_text()


def _load(extra: str):
    return loads_scenario(TEST1 + "\n" + extra, where="t.toml")


def test_default_camera_is_ideal_and_calibration_exact() -> None:
    sc = load_scenario("test1")
    assert sc.camera.is_ideal and sc.calibration.is_exact
    assert sc.calibration.believed_intrinsics(sc.intrinsics) is sc.intrinsics


def test_realsense_profile_keeps_paper_intrinsics_and_keys_override_it() -> None:
    sc = _load('[camera]\nprofile = "realsense"\nexposure_s = 0.02\n[camera.depth]\nmin_m = 0.2\n')
    assert sc.intrinsics == PAPER_INTRINSICS
    assert sc.camera.exposure_s == 0.02
    assert sc.camera.depth.min_m == 0.2
    # every other value is the profile's
    assert sc.camera.depth.model == REALSENSE.depth.model == "stereo"
    assert sc.camera.frame_rate_hz == REALSENSE.frame_rate_hz == 30.0
    assert sc.camera.distortion == REALSENSE.distortion
    assert not sc.camera.is_ideal


def test_believed_intrinsics_and_distortion() -> None:
    sc = _load("[calibration]\nintrinsics_scale = [1.2, 0.8]\nprincipal_offset_px = [5, -3]\n")
    K, Kb = sc.intrinsics, sc.calibration.believed_intrinsics(sc.intrinsics)
    assert (Kb.fx, Kb.fy, Kb.cx, Kb.cy) == pytest.approx(
        (1.2 * K.fx, 0.8 * K.fy, K.cx + 5, K.cy - 3)
    )
    cam = dataclasses.replace(CameraConfig(), distortion=(0.1, 0.0, 0.0, 0.0, 0.0))
    assert sc.calibration.believed_distortion(cam) == cam.distortion
    cal = CalibrationConfig(distortion=(0.0, 0.0, 0.0, 0.0, 0.0))
    assert cal.believed_distortion(cam) == (0.0,) * 5


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ("[camera]\nexposure_s = -0.001\n", "camera.exposure_s"),
        ("[camera]\nreadout_s = 0.05\n", "camera.readout_s"),
        ('[camera]\nprofile = "realsense"\nreadout_s = 0.034\n', "camera.readout_s"),
        ("[camera]\nframe_rate_hz = 0\n", "camera.frame_rate_hz"),
        ("[camera]\ndistortion = [1.01, 0, 0, 0, 0]\n", "k1"),
        ("[camera]\ndistortion = [0, 0, 0]\n", "camera.distortion"),
        ('[camera]\nprofile = "fisheye"\n', "camera.profile"),
        ("[camera]\nillumination = 0\n", "camera.illumination"),
        ("[camera]\nsubframes = 0\n", "camera.subframes"),
        ('[camera.depth]\nmodel = "tof"\n', "camera.depth.model"),
        ("[camera.depth]\nmin_m = 2\nmax_m = 1\n", "camera.depth.max_m"),
        ("[camera.depth]\nbaseline_m = 0\n", "camera.depth.baseline_m"),
        ("[calibration]\nintrinsics_scale = [1, 0]\n", "calibration.intrinsics_scale[1]"),
        ("[calibration]\nintrinsics_scale = [-0.5, 1]\n", "calibration.intrinsics_scale[0]"),
        ("[calibration]\ndistortion = [0, 0, 0.2, 0, 0]\n", "p1"),
        ("[calibration]\nhand_eye_rpy_deg = [1, 2]\n", "calibration.hand_eye_rpy_deg"),
        ("[camera]\nshutter = 1\n", "camera.shutter"),
    ],
)
def test_bad_values_are_one_line_errors_naming_the_key(extra: str, key: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        _load(extra)
    msg = str(exc.value)
    assert "\n" not in msg and key in msg and "t.toml" in msg


def test_the_command_line_camera_profiles_are_the_shipped_ones() -> None:
    from ibvs_sim.cli.args import CAMERA_PROFILES
    from ibvs_sim.sensor.camera_config import PROFILE_NAMES

    assert CAMERA_PROFILES == PROFILE_NAMES


def test_a_camera_profile_replaces_the_files_camera_table(tmp_path) -> None:
    f = tmp_path / "t.toml"
    f.write_text(TEST1 + "\n[camera]\nexposure_s = 0.02\n")
    assert load_scenario(f).camera.exposure_s == 0.02
    sc = load_scenario(f, camera="realsense")
    assert sc.camera == REALSENSE
    assert load_scenario(f, camera="ideal").camera.is_ideal
