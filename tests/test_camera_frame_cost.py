"""The cheap frame formation against the plain one it replaces: whole renders at every
subframe, each remapped through the lens, summed row by row (the model's definition), and
the normals it draws against the normal distribution."""

from __future__ import annotations

import cv2
import mujoco
import numpy as np
import pytest
from scipy import stats
from vision_scenes import R_UPRIGHT, view_pose

import ibvs_sim.sensor.camera.exposure as ex
from ibvs_sim.core.frames import make_T
from ibvs_sim.core.lens import remap_depth
from ibvs_sim.sensor.camera import FrameFormer
from ibvs_sim.sensor.camera.gaussian import BLOCK_ROWS, keyed_rows, standard_normal
from ibvs_sim.sensor.camera.moving import moving_scene
from ibvs_sim.sensor.camera.stereo import stereo_depth
from ibvs_sim.sensor.camera_config import CameraConfig, DepthConfig
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.sim.render import RgbdRenderer, model_with_camera


@pytest.fixture(scope="module")
def scene() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = build_freecam_model()
    return model, mujoco.MjData(model)


def _moving(model, data, twist=(0.25, -0.1, 0.05, 0.2, -0.3, 0.3)):
    T0 = view_pose(0.32, tilt_deg=20.0, tilt_azimuth_deg=40.0, roll_deg=15.0)
    return moving_scene(data, lambda d, T: set_camera_pose(model, d, T), T0, np.asarray(twist))


def test_a_band_of_rows_is_the_full_renders_rows(scene) -> None:
    model, data = scene
    set_camera_pose(model, data, view_pose(0.3, tilt_deg=25.0, roll_deg=17.0))
    r = RgbdRenderer(model, CAMERA)
    rgb, depth = r.render(data)
    for v0, v1 in [(0, 480), (100, 220), (0, 37), (400, 480), (239, 240)]:
        band, zband = r.render_rows(data, v0, v1)
        assert band.shape == (v1 - v0, 640, 3)
        differ = np.abs(band.astype(int) - rgb[v0:v1]) > 0
        # the same pixel centres: at most a level where an edge meets a centre
        assert np.abs(band.astype(int) - rgb[v0:v1]).max() <= 1
        assert differ.mean() < 1e-3
        z = zband.full()  # type: ignore[union-attr]
        finite = np.isfinite(depth[v0:v1])
        assert (np.isfinite(z) == finite).all()
        np.testing.assert_allclose(z[finite], depth[v0:v1][finite], rtol=2e-5)
    r.close()


def _plain_frame(model, data, former: FrameFormer, scene_at, t0: float):
    """The model's definition, with whole renders: each subframe rendered in full,
    remapped through the lens (RGB bilinear in floats, depth nearest), each image row the
    weighted sum of the remapped renders, each depth row the nearest subframe's."""
    c = former.camera
    wide = model_with_camera(model, CAMERA, former.render_intrinsics)
    r = RgbdRenderer(wide, CAMERA)
    times = former.times(t0)
    rgbs, depths = [], []
    for t in times:
        rgb, depth = r.render(scene_at(float(t)))
        rgbs.append(cv2.remap(rgb.astype(np.float32), *former.maps, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE))  # fmt: skip
        depths.append(remap_depth(depth, former.maps))
    r.close()
    H = former.intrinsics.height
    w = ex.row_weights(H, c.exposure_s, c.readout_s, times, t0)
    linear = ex.integrate_rows(rgbs, w)
    depth = ex.pick_rows(depths, ex.depth_subframe(H, c.exposure_s, c.readout_s, times, t0))
    return linear, depth


def test_the_frame_is_the_whole_renders_summed_row_by_row(scene) -> None:
    model, data = scene
    cam = CameraConfig(
        distortion=(-0.15, 0.03, 0.001, -0.001, 0.0), exposure_s=0.01, readout_s=0.02, subframes=6
    )
    former = FrameFormer(model, CAMERA, cam)
    scene_at = _moving(model, data)
    frame = former.form(scene_at, 0.0)
    linear, depth = _plain_frame(model, data, former, scene_at, 0.0)
    expected = np.clip(np.rint(linear), 0, 255)
    diff = frame.rgb.astype(np.float64) - expected
    # The renders are summed in the render's pixels, each weighted at the image row the
    # lens puts it, then remapped once: a render pixel and the image row that reads it
    # are less than two rows apart, 2 / 480 of the 20 ms readout against 4 ms between
    # subframes, so a pixel can move by at most 1 % of its change between two subframes:
    # a level at a moving edge, where the rounding to 8 bits tips.
    assert np.abs(diff).max() <= 1.0
    assert (diff != 0).mean() < 0.005
    assert abs(diff.mean()) < 0.001  # no bias
    z = frame.depth.full()  # type: ignore[union-attr]
    finite = np.isfinite(depth)
    assert (np.isfinite(z) == finite).all()
    # a band's projection rounds differently: a step of the float32 z-buffer at most
    np.testing.assert_allclose(z[finite], depth[finite], rtol=2e-5)
    former.close()


def test_only_the_renders_a_row_takes_from_are_drawn(scene) -> None:
    model, _ = scene
    cam = CameraConfig(exposure_s=0.002, readout_s=0.03, subframes=16)
    former = FrameFormer(model, CAMERA, cam)
    plan = former.plan(16)
    drawn = sum(r.rows[1] - r.rows[0] for r in plan)
    # A short exposure in a long readout: each row takes from the two or three renders
    # around its own window (16 renders 2 ms apart), not from all 16.
    assert drawn < 0.25 * 16 * 480
    w = ex.row_weights(480, 0.002, 0.03, former.times(0.0), 0.0)
    for r in plan:  # every row that takes from a render is drawn by it
        rows = np.flatnonzero(w[:, r.index] > 0)
        assert r.rows[0] <= rows.min() and rows.max() < r.rows[1]
    former.close()


def test_the_depth_read_pixel_by_pixel_is_the_whole_images(scene) -> None:
    model, data = scene
    cam = CameraConfig(
        distortion=(0.1, -0.02, 0.0, 0.0, 0.0),
        readout_s=0.015,
        subframes=5,
        depth=DepthConfig(model="stereo", subpixel_px=0.3),
    )
    former = FrameFormer(model, CAMERA, cam)
    whole = former.form(_moving(model, data), 0.0, np.random.default_rng(4)).depth
    lazy = former.form(_moving(model, data), 0.0, np.random.default_rng(4)).depth
    full = whole.full()  # type: ignore[union-attr]
    assert (full > 0).mean() > 0.9 and (full == 0).any()  # noisy, and invalid at edges
    rng = np.random.default_rng(0)
    for _ in range(6):  # boxes anywhere, in any order, the image's border included
        v0, u0 = rng.integers(0, 470), rng.integers(0, 630)
        v1, u1 = rng.integers(v0 + 1, 481), rng.integers(u0 + 1, 641)
        v, u = np.mgrid[v0:v1, u0:u1]
        np.testing.assert_array_equal(lazy[v, u], full[v0:v1, u0:u1])
    assert lazy.box != (0, 480, 0, 640)  # ...without the whole image
    former.close()


def test_stereo_depth_of_an_array_is_the_frames(scene) -> None:
    model, data = scene
    T = make_T(R_UPRIGHT, [0.01, 0.02, 0.35])
    set_camera_pose(model, data, T)
    cfg = DepthConfig(model="stereo")
    former = FrameFormer(model, CAMERA, CameraConfig(depth=cfg))
    depth = former.form(lambda _t: data, 0.0, np.random.default_rng(9)).depth
    exact = FrameFormer(model, CAMERA, CameraConfig(), renderer=former.renderer)
    z = exact.form(lambda _t: data, 0.0).depth
    expected = stereo_depth(z, cfg, former.intrinsics.fx, np.random.default_rng(9))
    np.testing.assert_array_equal(np.asarray(depth), expected)
    former.close()


def test_box_muller_normals_are_standard_normal() -> None:
    z = standard_normal(np.random.default_rng(1), (1001, 999)).ravel()
    assert z.dtype == np.float32
    n = z.size
    assert abs(z.mean()) < 4.0 / np.sqrt(n)
    assert z.var() == pytest.approx(1.0, abs=4.0 * np.sqrt(2.0 / n))
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert stats.skew(z) == pytest.approx(0.0, abs=0.02)
    assert stats.kurtosis(z) == pytest.approx(0.0, abs=0.04)
    # the cosine and the sine of one pair are independent (uncorrelated squares too)
    half = n // 2
    assert abs(np.corrcoef(z[:half] ** 2, z[half : 2 * half] ** 2)[0, 1]) < 0.01


def test_keyed_rows_are_the_whole_images_and_independent() -> None:
    key = np.array([3, 7], dtype=np.uint64)
    whole = keyed_rows(key, 0, 100, 64)
    for v0, v1 in [(0, 1), (5, 37), (BLOCK_ROWS, 2 * BLOCK_ROWS), (99, 100), (17, 100)]:
        np.testing.assert_array_equal(keyed_rows(key, v0, v1, 64), whole[v0:v1])
    other = keyed_rows(np.array([3, 8], dtype=np.uint64), 0, 100, 64)
    assert abs(np.corrcoef(whole.ravel(), other.ravel())[0, 1]) < 0.05
    a, b = whole[:BLOCK_ROWS].ravel(), whole[BLOCK_ROWS : 2 * BLOCK_ROWS].ravel()
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.08  # two blocks' streams do not overlap
    big = keyed_rows(key, 0, 480, 640).ravel()
    assert stats.kstest(big, "norm").pvalue > 1e-3
