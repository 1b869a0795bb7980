"""``ibvs-sim render``: a scenario's start from either camera, depth with a metric colour bar."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import pytest

from ibvs_sim.cli import main
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.plots.snapshot import depth_figure, depth_log_scale, depth_range_m
from ibvs_sim.vision import detect_tag


def _render(tmp_path: Path, capsys, *args: str) -> dict:
    assert main(["render", "--out", str(tmp_path), "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_render_scenario_shows_its_initial_features(tmp_path: Path, capsys) -> None:
    sc = load_scenario("test2")
    info = _render(tmp_path, capsys, "--scenario", "test2")
    assert info["scenario"] == "test2" and info["view"] == "wrist"
    # the scenario's integer pixels are not exactly a square's projection: PnP leaves ~1 px
    np.testing.assert_allclose(info["tag_corners_px"], sc.initial_px, atol=1.5)
    rgb = cv2.cvtColor(cv2.imread(info["rgb_png"]), cv2.COLOR_BGR2RGB)
    det = detect_tag(rgb, None, Intrinsics(**info["intrinsics"]))
    assert det.corners_px is not None
    np.testing.assert_allclose(det.corners_px, info["tag_corners_px"], atol=1.0)


@pytest.mark.parametrize("robot", ["ur5e", "panda"])
def test_render_a_scenario_on_another_robot(tmp_path: Path, capsys, robot: str) -> None:
    """--robot puts the task's start on that arm: its wrist camera sees the task's features."""
    sc = load_scenario("test2")
    info = _render(tmp_path, capsys, "--scenario", "test2", "--robot", robot)
    assert info["robot"] == robot and info["scenario"] == "test2"
    np.testing.assert_allclose(info["tag_corners_px"], sc.initial_px, atol=1.5)
    rgb = cv2.cvtColor(cv2.imread(info["rgb_png"]), cv2.COLOR_BGR2RGB)
    det = detect_tag(rgb, None, Intrinsics(**info["intrinsics"]))
    assert det.corners_px is not None
    np.testing.assert_allclose(det.corners_px, info["tag_corners_px"], atol=1.0)


@pytest.mark.parametrize("robot", ["ur3", "ur5e", "panda"])
def test_render_a_robots_default_scene(tmp_path: Path, capsys, robot: str) -> None:
    """Without a scenario, --robot renders the arm at its home posture, which looks straight
    down at its default tag: a square tag centred on the principal point."""
    info = _render(tmp_path, capsys, "--robot", robot)
    assert info["robot"] == robot and info["scenario"] is None
    px = np.asarray(info["tag_corners_px"])
    k = info["intrinsics"]
    np.testing.assert_allclose(px.mean(axis=0), [k["cx"], k["cy"]], atol=1.0)
    sides = np.linalg.norm(px - np.roll(px, 1, axis=0), axis=1)
    np.testing.assert_allclose(sides, sides.mean(), rtol=1e-3)
    rgb = cv2.cvtColor(cv2.imread(info["rgb_png"]), cv2.COLOR_BGR2RGB)
    det = detect_tag(rgb, None, Intrinsics(**k))
    assert det.corners_px is not None
    np.testing.assert_allclose(det.corners_px, px, atol=1.0)


def test_render_a_moving_camera_on_another_robot(tmp_path: Path, capsys) -> None:
    """The formed (moving-camera) view takes --robot too: the Panda's default scene with
    the camera still through the exposure shows the still view's corners."""
    still = _render(tmp_path / "still", capsys, "--robot", "panda")
    info = _render(tmp_path / "formed", capsys, "--robot", "panda", "--camera-twist",
                   "0", "0", "0", "0", "0", "0")  # fmt: skip
    assert info["robot"] == "panda" and "depth_npy" in info
    np.testing.assert_allclose(info["tag_corners_px"], still["tag_corners_px"], atol=1e-6)


def test_render_overview_camera_and_bad_camera(tmp_path: Path, capsys) -> None:
    info = _render(tmp_path, capsys, "--camera", "overview")
    assert info["camera"] == "overview" and Path(info["rgb_png"]).name == "overview_rgb.png"
    assert Path(info["depth_png"]).name == "overview_depth.png"
    with pytest.raises(SystemExit) as exc:
        main(["render", "--camera", "nope"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_depth_figure_has_a_colour_bar_in_metres() -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 0.9, (48, 64)).astype(np.float32)
    depth[:5] = np.inf  # no surface
    lo, hi = depth_range_m(depth)
    fig = depth_figure(depth)
    try:
        (bar_ax,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
        assert bar_ax.get_ylabel().startswith("depth (m)")
        assert bar_ax.get_ylim() == pytest.approx((lo, hi))
        img = fig.axes[0].get_images()[0]
        assert img.get_clim() == pytest.approx((lo, hi))
        assert np.ma.is_masked(img.get_array()[:5])  # drawn in the "bad" colour
    finally:
        plt.close(fig)


def _default_view_depths() -> np.ndarray:
    """The default wrist view's surfaces, as shares of a 640 x 480 image: the table at
    0.324 m (91.5 %), the tag's face at 0.320 m (7.3 %), the robot's base plate at 0.314 m
    (0.8 %) and the rim of its housing from 0.306 to 0.314 m (0.1 %)."""
    n = 640 * 480
    parts = [
        np.full(int(0.915 * n), 0.324),
        np.full(int(0.073 * n), 0.320),
        np.full(int(0.008 * n), 0.314),
        np.linspace(0.306, 0.314, int(0.001 * n)),
    ]
    d = np.concatenate(parts)
    return np.concatenate([d, np.full(n - d.size, np.inf)]).reshape(480, 640)


def test_depth_scale_clips_no_surface_of_the_view() -> None:
    depth = _default_view_depths()
    lo, hi = depth_range_m(depth)
    # every surface, the far table and the near base plate included, lies strictly inside
    assert lo < 0.314 and hi > 0.324
    valid = depth[np.isfinite(depth)]
    assert np.mean((valid < lo) | (valid > hi)) <= 2e-4  # at most a sliver of the rim
    assert hi - lo < 0.05  # and the scale still resolves the 4 mm between tag and table
    assert not depth_log_scale(lo, hi)


def test_depth_scale_ignores_stray_pixels_and_goes_log_over_a_wide_range() -> None:
    depth = _default_view_depths()
    depth[0, :3] = 25.0  # three stray far pixels
    lo, hi = depth_range_m(depth)
    assert hi < 0.33  # they do not stretch the scale ...
    fig = depth_figure(depth)
    try:
        # ... and the bar's far end is an arrow: something lies beyond it
        assert fig.axes[0].get_images()[0].colorbar.extend in ("max", "both")
    finally:
        plt.close(fig)
    # the table seen from 0.1 m with the floor 4 m behind it: both ends inside, log scale
    wide = np.concatenate([np.linspace(0.1, 0.5, 9000), np.linspace(1.0, 4.0, 1000)])
    lo, hi = depth_range_m(wide.reshape(100, 100))
    assert lo < 0.1 and hi > 4.0 and depth_log_scale(lo, hi)
    fig = depth_figure(wide.reshape(100, 100))
    try:
        assert "log" in fig.axes[0].get_images()[0].norm.__class__.__name__.lower()
    finally:
        plt.close(fig)


def test_render_rgb_is_the_rgb_of_render_and_scales_the_same_view() -> None:
    import cv2
    import mujoco

    from ibvs_sim.sim.render import RgbdRenderer
    from ibvs_sim.sim.scene import OVERVIEW_CAMERA, build_scene, reset_scene

    model = build_scene()
    data = mujoco.MjData(model)
    reset_scene(model, data)
    with RgbdRenderer(model, OVERVIEW_CAMERA) as r:
        assert not r.has_context  # created by the first frame
        full = r.render(data)[0]
        assert r.has_context
        np.testing.assert_array_equal(r.render_rgb(data), full)
        half = r.render_rgb(data, 0.5)
        with pytest.raises(Exception, match="scale"):
            r.render_rgb(data, 0.0)
    assert half.shape == (240, 320, 3)
    down = cv2.resize(full, (320, 240), interpolation=cv2.INTER_AREA)
    assert np.abs(down.astype(int) - half.astype(int)).mean() < 2.0  # the same view
