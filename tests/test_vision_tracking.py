"""Tracking: the windowed search gives the full-frame result, and falls back when it must.

Oracle: the same detector run on the full frame of the same rendered images (and the
exact projection of the tag's corners).
"""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import cv2
import mujoco
import numpy as np
import pytest
from vision_scenes import (
    OCCLUDER_AWAY,
    SIDE,
    build_occluder_model,
    place_occluder,
    truth,
    view_pose,
)

from ibvs_sim.sim.freecam_scene import CAMERA, set_camera_pose
from ibvs_sim.sim.render import RgbdRenderer, ZBufferDepth
from ibvs_sim.vision import DetectorOptions, TagDetector, TagTracker
from ibvs_sim.vision.backends import OpenCvFinder

K_SHAPE = (480, 640)


@pytest.fixture
def pair():
    """A tracker and an independent full-frame detector with the same options."""
    opts = DetectorOptions(tag_side_m=SIDE)
    return TagTracker(TagDetector(opts)), TagDetector(opts)


def run_path(occluder_scene, pair, poses, occluder=None):
    """Detect along camera poses with both; return (tracked, full, truths) lists."""
    model, data, renderer = occluder_scene
    tracker, full = pair
    K = renderer.intrinsics
    out = []
    for k, T in enumerate(poses):
        place_occluder(model, data, OCCLUDER_AWAY if occluder is None else occluder(k))
        set_camera_pose(model, data, T)
        rgb, depth = renderer.render_lazy(data)
        out.append(
            (
                tracker.detect(rgb, depth, K),
                full.detect(rgb, depth.full(), K),
                truth(model, data, renderer)[0],
            )
        )
    place_occluder(model, data, OCCLUDER_AWAY)
    return out


def assert_same(tracked, full):
    assert tracked.status == full.status, (tracked.detail, full.detail)
    assert np.array_equal(tracked.corner_ok, full.corner_ok)
    if np.isfinite(full.corners_px).all():
        assert np.abs(tracked.corners_px - full.corners_px).max() < 0.02
        assert np.allclose(tracked.depths, full.depths, rtol=1e-4, equal_nan=True)


def test_smooth_path_is_tracked_in_the_window(occluder_scene, pair):
    """A camera gliding and turning: every frame after the first is found in the window."""
    poses = [
        view_pose(
            0.3 + 0.004 * k, tilt_deg=10 + 0.5 * k, roll_deg=3.0 * k, look_at=(0.002 * k, 0.0)
        )
        for k in range(20)
    ]
    for tracked, full, px in run_path(occluder_scene, pair, poses):
        assert_same(tracked, full)
        assert tracked.ok and np.abs(tracked.corners_px - px).max() < 0.3
    tracker = pair[0]
    assert (tracker.windowed, tracker.full_frame) == (19, 1)


def test_jump_falls_back_to_the_full_frame(occluder_scene, pair):
    """When the tag jumps far from the prediction the full frame finds it."""
    poses = [view_pose(0.35, look_at=(0.0, 0.0))] * 3 + [view_pose(0.35, look_at=(0.09, 0.05))]
    results = run_path(occluder_scene, pair, poses)
    for tracked, full, px in results:
        assert_same(tracked, full)
        assert tracked.ok and np.abs(tracked.corners_px - px).max() < 0.3
    assert pair[0].full_frame == 2  # the first frame and the jump


def test_tag_leaving_the_image_matches_full_frame(occluder_scene, pair):
    """Sliding out of the image: the same statuses and trusted corners as the full frame."""
    R = view_pose(0.35, roll_deg=30.0)[:3, :3]
    poses = []
    for dx in np.arange(0.18, 0.275, 0.0025):  # the tag moves right, out of the image
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, [-dx, 0.0, 0.35]
        poses.append(T)
    statuses = set()
    for tracked, full, _ in run_path(occluder_scene, pair, poses):
        assert_same(tracked, full)
        statuses.add(full.status)
    assert {"ok", "partial", "not_found"} <= statuses
    assert pair[0].windowed >= len(poses) // 2


def test_occluder_crossing_a_corner_matches_full_frame(occluder_scene, pair):
    """An occluder sweeping over p1: the tracker flags the same corners as the full frame."""
    poses = [view_pose(0.35, tilt_deg=15.0)] * 24

    def occluder(k):
        return (0.02 + 0.004 * k, -0.04, 0.012)  # along the tag's -y side, through p1

    statuses = []
    for tracked, full, _ in run_path(occluder_scene, pair, poses, occluder):
        assert_same(tracked, full)
        statuses.append(full.status)
    assert {"ok", "partial"} <= set(statuses)
    # Clean frames come from the window; flagged ones are judged on the full frame.
    assert pair[0].windowed >= statuses.count("ok") - 2 >= 4


def test_dropped_frames_and_loss_reset(occluder_scene, pair):
    """After skipped frames the prediction goes further; after a loss the window is off."""
    tracker, _ = pair
    model, data, renderer = occluder_scene
    K = renderer.intrinsics
    set_camera_pose(model, data, view_pose(0.35))
    rgb, depth = renderer.render(data)
    assert tracker.detect(rgb, depth, K).ok and tracker.predict() is not None
    tracker.skip()
    assert tracker.detect(rgb, depth, K).ok
    tracker.detect(np.full_like(rgb, 255), depth, K)  # nothing to see
    assert tracker.predict() is None


def test_lazy_depth_reads_the_same_values(occluder_scene):
    """Depth converted only where indexed equals the full conversion, bit for bit."""
    model, data, renderer = occluder_scene
    set_camera_pose(model, data, view_pose(0.5, tilt_deg=40.0))  # tag and floor
    rgb_full, depth_full = renderer.render(data)
    rgb, lazy = renderer.render_lazy(data)
    assert np.array_equal(rgb, rgb_full)
    rng = np.random.default_rng(0)
    v = rng.integers(0, depth_full.shape[0], size=(7, 50))
    u = rng.integers(0, depth_full.shape[1], size=(7, 50))
    assert np.array_equal(lazy[v, u], depth_full[v, u])
    assert np.array_equal(np.asarray(lazy), depth_full)
    assert lazy.shape == depth_full.shape
    # Nothing hit (z-buffer 0) reads inf either way; rows are flipped from GL's order.
    zbuf = np.array([[0.0, 0.5], [0.25, 0.0]], dtype=np.float32)
    z = ZBufferDepth(zbuf, c=0.1, d=0.2)
    full = z.full()
    assert np.isinf(full[1, 0]) and np.isinf(full[0, 1])
    assert full[0, 0] == np.float32(0.2 / (0.25 + 0.1)) and full[1, 1] == np.float32(0.2 / 0.6)
    fresh = ZBufferDepth(zbuf, 0.1, 0.2)  # nothing converted yet
    assert np.array_equal(fresh[np.array([0, 1]), np.array([0, 0])], full[:, 0])


def test_lazy_depth_is_read_back_only_near_the_tag(occluder_scene):
    """The detector reads back only a rectangle around the tag, and measures exactly what
    it measures on the full depth image."""
    model, data, renderer = occluder_scene
    K = renderer.intrinsics
    set_camera_pose(model, data, view_pose(0.4, tilt_deg=25.0, roll_deg=40.0))
    rgb, lazy = renderer.render_lazy(data)
    assert lazy.box is None  # nothing read back yet
    detector = TagDetector(DetectorOptions(tag_side_m=SIDE))
    det = detector.detect(rgb, lazy, K)
    v0, v1, u0, u1 = lazy.box
    assert det.ok and (v1 - v0) * (u1 - u0) < 0.25 * K.width * K.height
    ref = detector.detect(rgb, renderer.render(data)[1], K)
    assert np.array_equal(det.corners_px, ref.corners_px)
    assert np.array_equal(det.depths, ref.depths)


def test_lazy_depth_outlives_the_next_frame_and_the_renderer():
    """A lazily read frame that is still held is read back in full before the renderer
    draws again or closes, so its values stay those of its own frame."""
    model = build_occluder_model()
    data = mujoco.MjData(model)
    renderer = RgbdRenderer(model, CAMERA)
    poses = [view_pose(0.3), view_pose(0.5, tilt_deg=30.0), view_pose(0.45, roll_deg=50.0)]
    full = []
    for T in poses:
        set_camera_pose(model, data, T)
        full.append(renderer.render(data)[1])
    lazy = []
    for k, T in enumerate(poses):
        set_camera_pose(model, data, T)
        lazy.append(renderer.render_lazy(data)[1])
        if k == 0:
            lazy[0].prefetch((100, 140, 200, 260))  # partly read back, then kept
    renderer.close()  # the last frame is still pending here
    v = np.array([[0, 120, 479], [5, 240, 300]])
    u = np.array([[0, 230, 639], [600, 320, 10]])
    for got, want in zip(lazy, full, strict=True):
        assert got.box == (0, K_SHAPE[0], 0, K_SHAPE[1])  # read back in full
        assert np.array_equal(got[v, u], want[v, u])
        assert np.array_equal(np.asarray(got), want)
    assert not np.array_equal(full[0], full[1])


def test_zbuffer_depth_reads_back_what_it_needs():
    """Reads grow the held rectangle; values match a full conversion; bad input fails."""
    rng = np.random.default_rng(3)
    zbuf = rng.uniform(0.0, 1.0, size=(40, 50)).astype(np.float32)
    zbuf[rng.random(zbuf.shape) < 0.1] = 0.0  # nothing hit
    boxes = []

    def reader(box):
        boxes.append(box)
        v0, v1, u0, u1 = box
        return zbuf[40 - v1 : 40 - v0, u0:u1].copy()  # GL rows: bottom first

    whole = ZBufferDepth(zbuf, 0.1, 0.2).full()
    lazy = ZBufferDepth(None, 0.1, 0.2, shape=(40, 50), reader=reader)
    v, u = rng.integers(10, 20, size=30), rng.integers(5, 15, size=30)
    assert np.array_equal(lazy[v, u], whole[v, u])
    lazy.prefetch((-5, 12, 40, 80))  # clipped to the image, merged with what is held
    assert lazy.box == (0, max(12, int(v.max()) + 1), int(u.min()), 50)
    assert np.array_equal(lazy[np.array([0, 11]), np.array([49, 40])], whole[[0, 11], [49, 40]])
    assert len(boxes) == 2
    assert np.array_equal(np.asarray(lazy), whole)
    with pytest.raises(ValueError, match="z-buffer"):
        ZBufferDepth(None, 0.1, 0.2)


def test_window_decoding_skips_only_contours_that_cannot_be_the_tag(occluder_scene):
    """The window decoder ignores contours shorter than the tag's side: on rendered views
    at every in-plane angle (45 degrees included) it decodes exactly the quad that the
    same decoder with OpenCV's default length limit decodes."""
    model, data, renderer = occluder_scene
    finder = OpenCvFinder(0, "edges", 5, 0.3, 30, 0.01)
    default_rate = cv2.aruco.DetectorParameters().minMarkerPerimeterRate
    place_occluder(model, data, OCCLUDER_AWAY)
    found = 0
    for k, roll in enumerate(np.arange(0.0, 360.0, 22.5)):
        set_camera_pose(model, data, view_pose(0.25 + 0.03 * (k % 8), 20.0, roll))
        rgb, _ = renderer.render(data)
        px = truth(model, data, renderer)[0]
        side = float(np.linalg.norm(px - np.roll(px, -1, axis=0), axis=1).min())
        (u0, v0), (u1, v1) = np.floor(px.min(axis=0) - 30), np.ceil(px.max(axis=0) + 30)
        crop = np.ascontiguousarray(rgb[int(v0) : int(v1), int(u0) : int(u1)])
        gray = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY)
        step = max(1, int(side // 48.0))
        small = gray[::step, ::step]
        thresh = min(23, max(5, 2 * round(side / step / 8.0) + 1))
        rate = side / step / max(small.shape)  # what find_window uses
        quads = [
            finder._pick(*finder._window_aruco(thresh, r).detectMarkers(small)[:2])
            for r in (default_rate, rate)
        ]
        assert rate > 5 * default_rate
        assert (quads[0] is None) == (quads[1] is None)
        if quads[0] is not None:
            assert np.array_equal(quads[0], quads[1])
            found += 1
    assert found >= 14
