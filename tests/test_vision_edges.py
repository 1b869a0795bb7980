"""Edge-line corner refinement on synthetic area-sampled images of a dark quadrilateral."""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.vision.edges import refine_corners_by_edges

SUPER = 8
WHITE, BLACK = 220.0, 25.0


def area_sampled_quad(corners, size=160):
    """Image (size, size) whose pixels hold the exact-ish white area fraction around a dark quad.

    Rendered at 8x resolution and box-averaged: the camera model of a pixel that integrates
    light over its area. Pixel centres are at integer coordinates.
    """
    n = size * SUPER
    coords = (np.arange(n) + 0.5) / SUPER - 0.5
    vv, uu = np.meshgrid(coords, coords, indexing="ij")
    inside = np.ones((n, n), dtype=bool)
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        inside &= (b[0] - a[0]) * (vv - a[1]) - (b[1] - a[1]) * (uu - a[0]) >= 0
    hi = np.where(inside, BLACK, WHITE)
    return hi.reshape(size, SUPER, size, SUPER).mean(axis=(1, 3))


def square(angle_deg, centre=(80.3, 79.6), half=(42.0, 35.0), skew=0.15):
    """A perspective-like quadrilateral, clockwise in the image (y down)."""
    a = np.radians(angle_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    base = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    base[:2, 0] *= 1.0 - skew  # a trapezoid: the top edge shorter
    return base @ R.T + centre


@pytest.mark.parametrize("angle_deg", [0.0, 10.0, 37.0, 45.0, 80.0, 133.0, 200.0, 290.0])
def test_refined_corners_are_within_a_twentieth_of_a_pixel(angle_deg):
    true = square(angle_deg)
    img = area_sampled_quad(true)
    rng = np.random.default_rng(int(angle_deg))
    start = true + rng.uniform(-0.8, 0.8, size=(4, 2))
    fit = refine_corners_by_edges(img, start)
    assert fit.side_ok.all()
    assert np.linalg.norm(fit.corners - true, axis=1).max() < 0.05
    assert np.nanmax(fit.rms_px) < 0.1


def test_order_direction_does_not_matter():
    true = square(20.0)
    img = area_sampled_quad(true)
    rev = true[::-1].copy()
    fit = refine_corners_by_edges(img, rev + 0.3)
    assert np.linalg.norm(fit.corners - rev, axis=1).max() < 0.05


def test_contaminated_profiles_are_dropped():
    """A grey blob over part of one edge's inner side: those profiles are not clean steps."""
    # Axis-aligned edges on the 1/8 px supersampling grid, so the image is exact.
    true = square(0.0, centre=(80.25, 79.625), skew=0.0)
    img = area_sampled_quad(true)
    # Left edge at u = 38.25, running v 44.6..114.6: grey over the middle third, inside.
    img[65:90, 40:60] = 120.0
    fit = refine_corners_by_edges(img, true + 0.4)
    assert fit.side_ok.all()
    assert fit.n_inliers[3] < 0.8 * fit.n_expected[3]
    assert np.linalg.norm(fit.corners - true, axis=1).max() < 0.05


def test_low_contrast_sides_are_not_fitted():
    true = square(10.0)
    img = area_sampled_quad(true) * 0.05 + 100.0  # about 10 gray levels of contrast
    start = true + 0.5
    fit = refine_corners_by_edges(img, start)
    assert not fit.side_ok.any()
    np.testing.assert_array_equal(fit.corners, start)
