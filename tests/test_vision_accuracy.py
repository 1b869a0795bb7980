"""Corner and depth accuracy of the detector on clean rendered views, against ground truth."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import numpy as np
import pytest
from vision_scenes import SIDE, random_views, truth, view_pose

from ibvs_sim.sim.freecam_scene import set_camera_pose
from ibvs_sim.vision import detect_tag

N_VIEWS = 36


@pytest.fixture(scope="module")
def clean_views(scene):
    """(detection, true pixels, true depths) for seeded random views of the whole tag."""
    model, data, renderer = scene
    K = renderer.intrinsics
    out = []
    for T in random_views(np.random.default_rng(20240603), N_VIEWS, K):
        set_camera_pose(model, data, T)
        rgb, depth = renderer.render(data)
        out.append((detect_tag(rgb, depth, K, tag_side_m=SIDE), *truth(model, data, renderer)))
    return out


def test_views_cover_the_required_range(scene, clean_views):
    """The random views span 0.25-0.6 m, tilts up to 45 degrees and all in-plane angles."""
    _, _, renderer = scene
    poses = random_views(np.random.default_rng(20240603), N_VIEWS, renderer.intrinsics)
    dist = np.array([np.linalg.norm(T[:3, 3]) for T in poses])
    tilt = np.degrees(np.arccos(np.clip([-T[2, 2] for T in poses], -1.0, 1.0)))
    roll = np.array([np.degrees(np.arctan2(T[1, 0], T[0, 0])) % 360 for T in poses])
    assert dist.min() < 0.3 and dist.max() > 0.5
    assert tilt.max() > 30.0 and tilt.max() <= 45.0 + 1e-6
    assert np.histogram(roll, bins=4, range=(0, 360))[0].min() > 0


def test_every_clean_view_is_ok(clean_views):
    statuses = [det.status for det, _, _ in clean_views]
    assert statuses == ["ok"] * N_VIEWS, [d.detail for d, _, _ in clean_views if not d.ok]


def test_corner_pixel_error(clean_views):
    """Mean corner error < 0.25 px and max < 0.8 px over all views and corners."""
    err = np.array([np.linalg.norm(det.corners_px - px, axis=1) for det, px, _ in clean_views])
    assert err.shape == (N_VIEWS, 4)
    assert err.mean() < 0.25, err.mean()
    assert err.max() < 0.8, err.max()


def test_corner_depth_error(clean_views):
    """Every corner depth within 2 mm of the true planar Z."""
    err = np.array([np.abs(det.depths - z) for det, _, z in clean_views])
    assert err.max() < 2e-3, err.max()


def test_desired_view_gives_paper_features(scene):
    """Upright at Z = fx*s/120 over the centre, p1..p4 are the paper's desired features."""
    model, data, renderer = scene
    K = renderer.intrinsics
    set_camera_pose(model, data, view_pose(dist=K.fx * SIDE / 120.0))
    det = detect_tag(*renderer.render(data), K)
    assert det.ok
    desired = np.array([[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]])
    np.testing.assert_allclose(det.corners_px, desired, atol=0.3)
    np.testing.assert_allclose(det.depths, K.fx * SIDE / 120.0, atol=1e-3)


@pytest.mark.parametrize("refinement", ["subpix", "contour", "apriltag", "none"])
def test_opencv_refinements_are_selectable(scene, refinement):
    """Each OpenCV refinement works; the edge-line default is the most accurate."""
    model, data, renderer = scene
    K = renderer.intrinsics
    errs, errs_edges = [], []
    for T in random_views(np.random.default_rng(7), 4, K):
        set_camera_pose(model, data, T)
        rgb, depth = renderer.render(data)
        px, _ = truth(model, data, renderer)
        det = detect_tag(rgb, depth, K, refinement=refinement)
        assert det.status == "ok", det.detail
        errs.append(np.linalg.norm(det.corners_px - px, axis=1))
        errs_edges.append(np.linalg.norm(detect_tag(rgb, depth, K).corners_px - px, axis=1))
    assert np.max(errs) < 1.5
    assert np.mean(errs_edges) < np.mean(errs)
