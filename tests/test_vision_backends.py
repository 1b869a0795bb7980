"""The two detector backends against the exact projection on rendered views, and the
backend option's validation and error when pupil-apriltags is missing."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest
from vision_scenes import SIDE, random_views, truth

from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario, loads_scenario
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.vision import DetectorOptions, detect_tag

REPO = Path(__file__).resolve().parents[1]
N_VIEWS = 16
#: (backend, refinement) pairs compared; "none"/"subpix" are the backends' own corners.
VARIANTS = [
    ("opencv", "edges"),
    ("opencv", "subpix"),
    ("apriltag3", "edges"),
    ("apriltag3", "none"),
]


@pytest.fixture(scope="module")
def errors():
    """Corner errors (N_VIEWS, 4) px of each variant against the exact projection."""
    model = build_freecam_model()
    data = mujoco.MjData(model)
    out: dict[tuple[str, str], list] = {v: [] for v in VARIANTS}
    with RgbdRenderer(model, CAMERA) as renderer:
        K = renderer.intrinsics
        for T in random_views(np.random.default_rng(4242), N_VIEWS, K):
            set_camera_pose(model, data, T)
            rgb, depth = renderer.render(data)
            px, _ = truth(model, data, renderer)
            for backend, refinement in VARIANTS:
                det = detect_tag(
                    rgb, depth, K, backend=backend, refinement=refinement, tag_side_m=SIDE
                )
                assert det.status == "ok", (backend, refinement, det.detail)
                out[backend, refinement].append(np.linalg.norm(det.corners_px - px, axis=1))
    return {k: np.array(v) for k, v in out.items()}


def test_edge_refinement_is_accurate_after_either_backend(errors):
    """With the edge refinement both backends give the same sub-0.05 px corners."""
    for backend in ("opencv", "apriltag3"):
        e = errors[backend, "edges"]
        assert e.mean() < 0.03 and e.max() < 0.2, (backend, e.mean(), e.max())
    assert np.abs(errors["opencv", "edges"] - errors["apriltag3", "edges"]).max() < 0.05


def test_apriltag3_corners_are_in_opencv_pixel_convention(errors):
    """AprilTag 3's own corners, shifted by -0.5 px, are unbiased to well under 0.5 px."""
    e = errors["apriltag3", "none"]
    assert e.mean() < 0.15 and e.max() < 0.5
    assert errors["apriltag3", "edges"].mean() < e.mean()


def test_refinement_must_exist_for_the_backend():
    with pytest.raises(ConfigError, match="backend 'apriltag3'"):
        DetectorOptions(backend="apriltag3", refinement="contour")
    with pytest.raises(ConfigError, match="backend="):
        DetectorOptions(backend="aruco")


def test_missing_pupil_apriltags_is_one_clear_error():
    """Without pupil-apriltags the backend names the package and the extra to install."""
    code = textwrap.dedent(
        """
        import sys
        sys.modules["pupil_apriltags"] = None  # an import of it now fails
        from ibvs_sim.core.errors import ConfigError
        from ibvs_sim.vision import DetectorOptions, TagDetector
        try:
            TagDetector(DetectorOptions(backend="apriltag3"))
        except ConfigError as exc:
            print(exc)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1 and "pupil-apriltags" in lines[0] and "ibvs_sim[apriltag]" in lines[0]
    assert out.stderr == ""


def scenario_text(detector: str) -> str:
    """test1 with a chosen ``[sensor] detector``."""
    text = (REPO / "scenarios" / "test1.toml").read_text()
    return text.replace('source = "rendered"', f'source = "rendered"\ndetector = "{detector}"')


def test_scenario_detector_is_validated():
    assert loads_scenario(scenario_text("apriltag3")).sensor.detector == "apriltag3"
    assert load_scenario("test1").sensor.detector == "opencv"
    with pytest.raises(ScenarioError, match=r"sensor\.detector.*opencv, apriltag3"):
        loads_scenario(scenario_text("aruco"))


def test_apriltag3_scenario_servos():
    """A rendered loop on AprilTag 3 measures what the default backend measures.

    Both runs draw the same sensor noise, so their features differ only by the detectors.
    """
    feats = {}
    for detector in ("apriltag3", "opencv"):
        with ServoLoop(loads_scenario(scenario_text(detector))) as loop:
            assert loop.source.detector.options.backend == detector
            traj = loop.run(duration_s=0.4)
        assert set(traj.detection_status) == {"ok"}
        feats[detector] = traj.features
    assert np.abs(feats["apriltag3"] - feats["opencv"]).max() < 0.05


def test_cli_without_pupil_apriltags_is_one_line(tmp_path):
    path = tmp_path / "at3.toml"
    path.write_text(scenario_text("apriltag3"))
    code = (
        "import sys; sys.modules['pupil_apriltags'] = None\n"
        "from ibvs_sim.cli import main\n"
        f"raise SystemExit(main(['run', {str(path)!r}, '--duration', '0.2']))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ibvs-sim: error:"), out.stderr
    assert "pupil-apriltags" in lines[0]
