"""Faults: tag leaving the image, occluded corners, invalid depth, no tag, bad inputs.

The invariant checked everywhere: a corner flagged as trusted is within 0.8 px of the
true projection, so an "ok" status never carries a wrong corner.
"""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import itertools

import numpy as np
import pytest
from vision_scenes import (
    OCCLUDER,
    OCCLUDER_AWAY,
    SIDE,
    corner_hidden,
    place_occluder,
    random_views,
    truth,
    view_pose,
)

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sim.freecam_scene import set_camera_pose
from ibvs_sim.vision import DetectorOptions, TagDetector, detect_tag

TRUSTED_TOL_PX = 0.8


@pytest.fixture
def clear(occluder_scene):
    """The scene with the occluder out of the way."""
    model, data, renderer = occluder_scene
    place_occluder(model, data, OCCLUDER_AWAY)
    return model, data, renderer


def assert_trusted_corners_right(det, px_true):
    err = np.linalg.norm(det.corners_px - px_true, axis=1)
    bad = det.corner_ok & ~(err < TRUSTED_TOL_PX)
    assert not bad.any(), (det.status, err, det.corner_ok, det.detail)


@pytest.mark.parametrize("roll_deg", [0.0, 30.0])
def test_tag_sliding_out_of_the_image(clear, roll_deg):
    """ok while inside, "partial" near or across the border, never a wrong trusted corner."""
    model, data, renderer = clear
    K = renderer.intrinsics
    seen = set()
    R = view_pose(0.35, roll_deg=roll_deg)[:3, :3]
    for dx in np.arange(0.20, 0.275, 0.003):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, [-dx, 0.0, 0.35]  # the tag moves right in the image
        set_camera_pose(model, data, T)
        det = detect_tag(*renderer.render(data), K, tag_side_m=SIDE)
        px, _ = truth(model, data, renderer)
        seen.add(det.status)
        assert det.status in {"ok", "partial", "not_found"}
        assert_trusted_corners_right(det, px)
        if det.ok:
            assert K.in_image(px, margin=2.5).all()
        if not K.in_image(px).all():
            assert det.status in {"partial", "not_found"}
            if det.status == "partial":
                assert not det.corner_ok[~K.in_image(px)].any()
    assert {"ok", "partial", "not_found"} <= seen


def test_corner_outside_the_image_is_partial_with_the_other_corners_trusted(clear):
    """A tag with one corner just beyond the border is decoded; that corner is flagged."""
    model, data, renderer = clear
    K = renderer.intrinsics
    T = view_pose(0.35, roll_deg=30.0)
    T[:3, 3] = [-0.26, 0.0, 0.35]
    set_camera_pose(model, data, T)
    det = detect_tag(*renderer.render(data), K)
    px, _ = truth(model, data, renderer)
    out = ~K.in_image(px)
    assert out.sum() == 1
    assert det.status == "partial"
    np.testing.assert_array_equal(det.corner_ok, ~out)
    assert_trusted_corners_right(det, px)
    assert "outside the image" in det.detail


COLOURS = [(0.1, 0.1, 0.1, 1.0), (0.9, 0.9, 0.9, 1.0), (0.5, 0.5, 0.5, 1.0)]
VIEWS = [{"dist": 0.35}, {"dist": 0.4, "tilt_deg": 30.0, "roll_deg": 20.0}]


def test_occluders_near_a_corner(occluder_scene):
    """Boxes of three shades floating over corner p1: hidden corners are never trusted."""
    model, data, renderer = occluder_scene
    K = renderer.intrinsics
    gid = model.geom(OCCLUDER).id
    counts: dict[tuple[str, bool], int] = {}
    try:
        for rgba, view in itertools.product(COLOURS, VIEWS):
            model.geom_rgba[gid] = rgba
            set_camera_pose(model, data, view_pose(**view))
            for x, y, z in itertools.product((0.03, 0.05, 0.07), (0.03, 0.05, 0.07), (0.01, 0.05)):
                place_occluder(model, data, (x, -y, z))  # p1 is the tag's (+x, -y) corner
                det = detect_tag(*renderer.render(data), K, tag_side_m=SIDE)
                px, _ = truth(model, data, renderer)
                hidden = corner_hidden(model, data, renderer)
                assert_trusted_corners_right(det, px)
                assert not (det.corner_ok & hidden).any(), det.detail
                if hidden.any():
                    assert det.status in {"partial", "not_found"}
                key = (det.status, bool(hidden.any()))
                counts[key] = counts.get(key, 0) + 1
    finally:
        model.geom_rgba[gid] = COLOURS[0]
        place_occluder(model, data, OCCLUDER_AWAY)
    # The status does say "partial" for hidden corners (not only "not_found").
    assert counts.get(("partial", True), 0) >= 10, counts
    assert counts.get(("ok", False), 0) >= 10, counts


def test_random_occluders_never_give_wrong_trusted_corners(occluder_scene):
    """300 seeded random boxes (size, shade, height, place) over random views."""
    model, data, renderer = occluder_scene
    K = renderer.intrinsics
    gid = model.geom(OCCLUDER).id
    size0 = model.geom_size[gid].copy()
    rng = np.random.default_rng(2024)
    views = random_views(rng, 60, K)
    seen = set()
    try:
        for i in range(300):
            g = rng.uniform(0.05, 0.95)
            model.geom_rgba[gid] = (g, g, g, 1.0)
            model.geom_size[gid] = (*rng.uniform(0.003, 0.03, size=2), 0.003)
            set_camera_pose(model, data, views[i % len(views)])
            pos = (*rng.uniform(-0.08, 0.08, size=2), rng.uniform(0.004, 0.12))
            place_occluder(model, data, pos)
            det = detect_tag(*renderer.render(data), K, tag_side_m=SIDE)
            px, z = truth(model, data, renderer)
            hidden = corner_hidden(model, data, renderer)
            assert_trusted_corners_right(det, px)
            assert not (det.corner_ok & hidden).any(), (i, det.detail)
            if det.ok:
                assert np.abs(det.depths - z).max() < 2e-3
            seen.add(det.status)
    finally:
        model.geom_rgba[gid] = COLOURS[0]
        model.geom_size[gid] = size0
        place_occluder(model, data, OCCLUDER_AWAY)
    assert {"ok", "partial", "not_found"} <= seen


def test_dark_occluder_over_a_corner_is_reported(occluder_scene):
    """A dark box just above corner p2 leaves the tag decodable: "partial", p2 flagged."""
    model, data, renderer = occluder_scene
    K = renderer.intrinsics
    set_camera_pose(model, data, view_pose(0.35))
    try:
        place_occluder(model, data, (0.05, 0.05, 0.01))
        det = detect_tag(*renderer.render(data), K, tag_side_m=SIDE)
    finally:
        place_occluder(model, data, OCCLUDER_AWAY)
    assert det.status == "partial", det.detail
    assert not det.corner_ok[1]
    assert "occluded" in det.detail


@pytest.fixture
def clean_frame(clear):
    model, data, renderer = clear
    set_camera_pose(model, data, view_pose(0.4, tilt_deg=25.0, tilt_azimuth_deg=30, roll_deg=70))
    rgb, depth = renderer.render(data)
    px, z = truth(model, data, renderer)
    return rgb, depth, renderer.intrinsics, px, z


def tag_region(depth_shape, px, grow=1.3):
    """Mask of the tag quadrilateral grown about its centre (covers the white margin)."""
    c = px.mean(axis=0)
    q = c + grow * (px - c)
    vv, uu = np.mgrid[: depth_shape[0], : depth_shape[1]]
    inside = np.ones(depth_shape, dtype=bool)
    for k in range(4):
        a, b = q[k], q[(k + 1) % 4]
        cross = (b[0] - a[0]) * (vv - a[1]) - (b[1] - a[1]) * (uu - a[0])
        side = np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        inside &= side * cross >= 0
    return inside


@pytest.mark.parametrize("bad_value", [np.nan, 0.0, np.inf, -0.3])
def test_no_valid_depth_in_the_tag_is_depth_invalid(clean_frame, bad_value):
    rgb, depth, K, px, _ = clean_frame
    depth = depth.copy()
    depth[tag_region(depth.shape, px)] = bad_value
    det = detect_tag(rgb, depth, K)
    assert det.status == "depth_invalid", det.detail
    assert det.corner_ok.all()
    assert np.isnan(det.depths).all()
    assert "valid" in det.detail
    assert np.linalg.norm(det.corners_px - px, axis=1).max() < TRUSTED_TOL_PX


def test_sparse_invalid_and_outlier_depth_is_recovered(clean_frame):
    """60 % of the tag's depth pixels NaN/zero/inf and 10 % spikes: depths still < 2 mm."""
    rgb, depth, K, px, z = clean_frame
    rng = np.random.default_rng(3)
    depth = depth.copy()
    region = tag_region(depth.shape, px)
    r = rng.random(depth.shape)
    depth[region & (r < 0.2)] = np.nan
    depth[region & (r >= 0.2) & (r < 0.4)] = 0.0
    depth[region & (r >= 0.4) & (r < 0.6)] = np.inf
    spikes = region & (r >= 0.6) & (r < 0.7)
    depth[spikes] += rng.choice([-0.05, 0.05], size=int(spikes.sum())).astype(np.float32)
    det = detect_tag(rgb, depth, K)
    assert det.status == "ok", det.detail
    assert np.abs(det.depths - z).max() < 2e-3


def test_clustered_hole_in_depth_is_recovered(clean_frame):
    """A hole over 40 % of the tag (one side of it) still leaves a good plane."""
    rgb, depth, K, px, z = clean_frame
    depth = depth.copy()
    c = px.mean(axis=0)
    vv, uu = np.mgrid[: depth.shape[0], : depth.shape[1]]
    direction = (px[0] + px[1]) / 2 - c
    along = (uu - c[0]) * direction[0] + (vv - c[1]) * direction[1]
    inner = tag_region(depth.shape, px, grow=0.85)
    depth[inner & (along > 0.2 * float(direction @ direction))] = np.nan
    det = detect_tag(rgb, depth, K)
    assert det.status == "ok", det.detail
    assert np.abs(det.depths - z).max() < 2e-3


def test_no_depth_image(clean_frame):
    rgb, _, K, _, _ = clean_frame
    det = TagDetector().detect(rgb, None, K)
    assert det.status == "depth_invalid"
    assert det.corner_ok.all()
    assert "no depth" in det.detail


def test_wrong_tag_side_makes_corners_untrusted(clean_frame):
    """The 3D side check: corners and depths of a 10 cm tag do not make a 20 cm square."""
    rgb, depth, K, _, _ = clean_frame
    det = detect_tag(rgb, depth, K, tag_side_m=2 * SIDE)
    assert det.status == "partial"
    assert not det.corner_ok.any()
    assert "in 3D" in det.detail
    assert detect_tag(rgb, depth, K, tag_side_m=SIDE).ok


def test_grayscale_input(clean_frame):
    rgb, depth, K, px, _ = clean_frame
    gray = (rgb.astype(float) @ [0.299, 0.587, 0.114]).round().astype(np.uint8)
    det = detect_tag(gray, depth, K)
    assert det.ok
    assert np.linalg.norm(det.corners_px - px, axis=1).max() < TRUSTED_TOL_PX


def test_no_tag_in_view(clear):
    model, data, renderer = clear
    set_camera_pose(model, data, view_pose(0.4, look_at=(0.6, 0.6)))
    det = detect_tag(*renderer.render(data), renderer.intrinsics)
    assert det.status == "not_found"
    assert np.isnan(det.corners_px).all() and np.isnan(det.depths).all()
    assert not det.corner_ok.any()


def test_other_tag_id_is_not_found(clean_frame):
    rgb, depth, K, _, _ = clean_frame
    det = detect_tag(rgb, depth, K, tag_id=5)
    assert det.status == "not_found"
    assert det.tag_id == 5
    assert "5" in det.detail


def test_bad_inputs_raise_config_errors(clean_frame):
    rgb, depth, K, _, _ = clean_frame
    with pytest.raises(ConfigError, match="unknown detector option"):
        detect_tag(rgb, depth, K, refine="edges")
    with pytest.raises(ConfigError, match="refinement"):
        detect_tag(rgb, depth, K, refinement="best")
    with pytest.raises(ConfigError, match="tag_id"):
        DetectorOptions(tag_id=-1)
    with pytest.raises(ConfigError, match="shape"):
        detect_tag(rgb[:-1], depth, K)
    with pytest.raises(ConfigError, match="depth image shape"):
        detect_tag(rgb, depth[:, :-1], K)
    with pytest.raises(ConfigError, match="uint8"):
        detect_tag(rgb.astype(np.float32), depth, K)
