"""Rendered (detected) and oracle (projected) feature sources: one interface, same answers."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import weakref

import numpy as np
import pytest
from vision_scenes import SIDE, random_views, truth, view_pose

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T
from ibvs_sim.sensor.corruption import SensorCorruption
from ibvs_sim.sensor.feature_source import FeatureSource
from ibvs_sim.sensor.oracle_source import OracleFeatureSource
from ibvs_sim.sensor.rendered_source import RenderedFeatureSource
from ibvs_sim.sim.freecam_scene import CAMERA, set_camera_pose
from ibvs_sim.vision import DetectorOptions, NoiseConfig, TagDetection


@pytest.fixture(scope="module")
def sources(scene):
    model, _, renderer = scene
    return RenderedFeatureSource(renderer, SIDE), OracleFeatureSource(model, CAMERA, SIDE)


def test_both_satisfy_the_interface(sources):
    for src in sources:
        assert isinstance(src, FeatureSource)


def test_oracle_agrees_with_rendered_detection(scene, sources):
    """On the same states: corners within 0.5 px and depths within 2 mm."""
    model, data, renderer = scene
    rendered, oracle = sources
    for T in random_views(np.random.default_rng(99), 20, renderer.intrinsics):
        set_camera_pose(model, data, T)
        a, b = rendered.measure(data), oracle.measure(data)
        assert isinstance(a, TagDetection) and isinstance(b, TagDetection)
        assert a.status == b.status == "ok", a.detail
        assert np.linalg.norm(a.corners_px - b.corners_px, axis=1).max() < 0.5
        assert np.abs(a.depths - b.depths).max() < 2e-3


def test_oracle_is_the_ground_truth(scene, sources):
    model, data, renderer = scene
    set_camera_pose(model, data, view_pose(0.5, tilt_deg=40.0, roll_deg=123.0))
    det = sources[1].measure(data)
    px, z = truth(model, data, renderer)
    np.testing.assert_allclose(det.corners_px, px, atol=1e-9)
    np.testing.assert_allclose(det.depths, z, atol=1e-12)
    assert det.corner_ok.all() and det.detail == ""


def test_oracle_partial_when_a_corner_leaves_the_image(scene, sources):
    model, data, renderer = scene
    K = renderer.intrinsics
    T = view_pose(0.35, roll_deg=30.0)
    T[:3, 3] = [-0.26, 0.0, 0.35]
    set_camera_pose(model, data, T)
    det = sources[1].measure(data)
    px, _ = truth(model, data, renderer)
    assert det.status == "partial"
    np.testing.assert_array_equal(det.corner_ok, K.in_image(px, margin=3.0))
    assert not det.corner_ok.all()
    # The projected corner is still reported, outside the image.
    np.testing.assert_allclose(det.corners_px, px, atol=1e-9)
    # The detector agrees on the status and on which corners are trusted.
    rendered = sources[0].measure(data)
    assert rendered.status == "partial"
    np.testing.assert_array_equal(rendered.corner_ok, det.corner_ok)


def test_oracle_partial_when_a_corner_is_behind_the_camera(scene, sources):
    """A camera 5 cm above the tag's centre, pitched 30 degrees down toward world +x, has
    p1 and p2 (x = +0.05) in view and p3 and p4 (x = -0.05) behind it."""
    model, data, _ = scene
    a = np.radians(30.0)
    forward = np.array([np.cos(a), 0.0, -np.sin(a)])
    right = np.array([0.0, -1.0, 0.0])
    R_world_cv = np.column_stack([right, np.cross(forward, right), forward])
    set_camera_pose(model, data, make_T(R_world_cv, [0.0, 0.0, 0.05]))
    det = sources[1].measure(data)
    assert det.status == "partial"
    assert det.corner_ok[:2].all() and not det.corner_ok[2:].any()
    assert np.isnan(det.corners_px[2:]).all() and np.isnan(det.depths[2:]).all()
    assert (det.depths[:2] > 0).all()
    assert "behind the camera" in det.detail


def test_oracle_not_found_from_behind_the_tag(scene, sources):
    model, data, _ = scene
    set_camera_pose(model, data, make_T(np.eye(3), [0.0, 0.0, -0.3]))  # below, looking up
    assert sources[1].measure(data).status == "not_found"


def test_same_seed_same_drops_and_noise_in_both_sources(scene):
    """Both sources draw noise the same way: with one seed they drop the same frames and
    their noisy features differ only by the (sub-pixel) clean difference."""
    model, data, renderer = scene
    noise = NoiseConfig(pixel_sigma_px=1.0, depth_k_per_m=0.01, drop_prob=0.3)
    source = RenderedFeatureSource(renderer, SIDE)
    rendered = SensorCorruption(source, noise)
    oracle = SensorCorruption(OracleFeatureSource(model, CAMERA, SIDE), noise)
    rng_a, rng_b = np.random.default_rng(42), np.random.default_rng(42)
    statuses = []
    for T in random_views(np.random.default_rng(5), 16, renderer.intrinsics):
        set_camera_pose(model, data, T)
        a, b = rendered.measure(data, rng_a), oracle.measure(data, rng_b)
        assert a.status == b.status
        statuses.append(a.status)
        if a.status == "dropped":
            assert source.last_frame is None
            assert np.isnan(a.corners_px).all() and not a.corner_ok.any()
            continue
        assert np.linalg.norm(a.corners_px - b.corners_px, axis=1).max() < 0.5
        assert np.abs(a.depths - b.depths).max() < 2e-3
        px, _ = truth(model, data, renderer)
        assert np.abs(b.corners_px - px).max() > 0.01  # the noise is there
    assert "dropped" in statuses and "ok" in statuses


def test_rendered_source_options_and_last_frame(scene):
    model, data, renderer = scene
    src = RenderedFeatureSource(renderer, None, options=DetectorOptions(refinement="subpix"))
    assert src.detector.options.tag_side_m is None
    set_camera_pose(model, data, view_pose(0.4))
    det = src.measure(data)
    assert det.ok
    rgb, depth = src.last_frame
    assert rgb.shape == (480, 640, 3) and depth.shape == (480, 640)
    assert src.intrinsics == renderer.intrinsics
    src2 = RenderedFeatureSource(renderer, SIDE, options=DetectorOptions(tag_side_m=0.2))
    assert src2.detector.options.tag_side_m == SIDE


def test_noisy_source_needs_a_generator(scene, sources):
    model, data, _ = scene
    noisy = SensorCorruption(sources[1], NoiseConfig(pixel_sigma_px=0.5))
    set_camera_pose(model, data, view_pose(0.4))
    with pytest.raises(ConfigError):
        noisy.measure(data, None)
    assert SensorCorruption(sources[1]).measure(data, None).ok  # an ideal sensor needs none


def test_rendered_source_reads_back_depth_only_near_the_tag(scene):
    """A frame nobody else holds is let go before the next one is drawn (so its depth is
    never read back in full); the last frame still gives the full depth image."""
    model, data, renderer = scene
    src = RenderedFeatureSource(renderer, SIDE)
    set_camera_pose(model, data, view_pose(0.4, tilt_deg=20.0))
    assert src.measure(data).ok
    depth = src._frame[1]
    v0, v1, u0, u1 = depth.box
    assert (v1 - v0) * (u1 - u0) < 0.25 * 480 * 640
    first = weakref.ref(depth)
    del depth
    set_camera_pose(model, data, view_pose(0.41, tilt_deg=20.0))
    assert src.measure(data).ok
    assert first() is None  # freed, not read back in full
    _, depth = src.last_frame
    assert np.array_equal(depth, renderer.render(data)[1])
