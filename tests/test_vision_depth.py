"""Plane fit and occlusion test on synthetic depth images of a known plane (no rendering)."""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.core.camera import PAPER_INTRINSICS as K
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import so3_exp
from ibvs_sim.vision import DepthOptions, add_depth_image_noise
from ibvs_sim.vision.depth import check_occlusion, depth_box, fit_tag_plane, read_depth

OPT = DepthOptions()


def plane_scene(dist=0.45, tilt=(0.4, -0.3, 0.2), side=0.1):
    """Depth image (H, W) of a plane, and the pixels (4, 2) and depths (4,) of a square on it."""
    R = so3_exp(tilt)  # plane frame in the camera frame
    centre = np.array([0.01, -0.02, dist])
    h = side / 2
    P = centre + np.array([[h, -h, 0], [h, h, 0], [-h, h, 0], [-h, -h, 0]]) @ R.T
    n = R[:, 2]
    vv, uu = np.mgrid[: K.height, : K.width]
    ray = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones(uu.shape)], axis=-1)
    depth = (n @ centre) / (ray @ n)
    return depth.astype(np.float32), K.project(P), P[:, 2]


def test_exact_plane_gives_exact_corner_depths():
    depth, px, z = plane_scene()
    fit = fit_tag_plane(depth, px, K, OPT)
    assert fit.ok
    np.testing.assert_allclose(fit.depth_at(K, px), z, atol=2e-6)
    assert fit.rms_m < 1e-5


def test_corner_ray_off_the_tag_region_still_on_the_plane():
    """The fit samples only inside the shrunk quad; the plane extends to any ray."""
    depth, px, _ = plane_scene()
    fit = fit_tag_plane(depth, px, K, OPT)
    probe = np.array([[50.0, 60.0], [600.0, 420.0]])
    np.testing.assert_allclose(fit.depth_at(K, probe), depth[[60, 420], [50, 600]], rtol=1e-5)


def test_invalid_and_outlier_pixels_are_rejected():
    depth, px, z = plane_scene()
    rng = np.random.default_rng(0)
    r = rng.random(depth.shape)
    depth[r < 0.15] = np.nan
    depth[(r >= 0.15) & (r < 0.3)] = 0.0
    depth[(r >= 0.3) & (r < 0.45)] = np.inf
    out = (r >= 0.45) & (r < 0.6)
    depth[out] += rng.uniform(-0.2, 0.2, size=int(out.sum())).astype(np.float32)
    fit = fit_tag_plane(depth, px, K, OPT)
    assert fit.ok
    assert fit.n_valid < 0.6 * fit.n_sampled
    assert np.abs(fit.depth_at(K, px) - z).max() < 5e-4


def test_clustered_occluder_covering_40_percent_is_ignored():
    """A solid patch 1 cm in front of 40 % of the tag does not pull the plane."""
    depth, px, z = plane_scene()
    c = px.mean(axis=0)
    vv, uu = np.mgrid[: K.height, : K.width]
    d = px[0] - c
    patch = ((uu - c[0]) * d[0] + (vv - c[1]) * d[1]) > 0.25 * float(d @ d)
    depth[patch] -= 0.01
    fit = fit_tag_plane(depth, px, K, OPT)
    assert fit.ok
    assert np.abs(fit.depth_at(K, px) - z).max() < 2e-4


def test_too_few_valid_pixels_fail_with_a_reason():
    depth, px, _ = plane_scene()
    depth[:] = np.nan
    fit = fit_tag_plane(depth, px, K, OPT)
    assert not fit.ok
    assert "valid" in fit.detail
    assert np.isnan(fit.depth_at(K, px)).all()


def test_no_dominant_plane_fails():
    """Depth noise far larger than the inlier floor everywhere: no plane explains half."""
    depth, px, _ = plane_scene()
    rng = np.random.default_rng(1)
    depth += rng.uniform(-0.2, 0.2, size=depth.shape).astype(np.float32)
    opt = DepthOptions(inlier_sigmas=0.5)
    fit = fit_tag_plane(depth, px, K, opt)
    assert not fit.ok
    assert "plane" in fit.detail


def test_occluder_at_one_corner_flags_it_and_the_edges_through_it():
    """The patch covers p3's window and the ends of both its edges: p2, p3, p4 untrusted."""
    depth, px, _ = plane_scene()
    u, v = np.round(px[2]).astype(int)
    depth[v - 12 : v + 13, u - 12 : u + 13] -= 0.03
    fit = fit_tag_plane(depth, px, K, OPT)
    occ = check_occlusion(depth, px, K, fit, OPT)
    np.testing.assert_array_equal(occ.corner_occluded, [False, True, True, True])
    assert occ.corner_fraction[2] > 0.5
    assert occ.corner_fraction[[0, 1, 3]].max() == 0.0
    assert occ.side_fraction[[1, 2]].min() > OPT.occluded_fraction


def test_occluder_on_an_edge_flags_its_two_corners():
    depth, px, _ = plane_scene()
    mid = np.round(0.5 * (px[0] + px[1])).astype(int)
    depth[mid[1] - 6 : mid[1] + 7, mid[0] - 6 : mid[0] + 7] -= 0.03
    fit = fit_tag_plane(depth, px, K, OPT)
    occ = check_occlusion(depth, px, K, fit, OPT)
    np.testing.assert_array_equal(occ.corner_occluded, [True, True, False, False])
    assert occ.side_fraction[0] > OPT.occluded_fraction
    assert occ.corner_fraction.max() == 0.0


def test_isolated_near_spikes_are_not_an_occluder():
    depth, px, _ = plane_scene()
    rng = np.random.default_rng(2)
    spikes = rng.random(depth.shape) < 0.08
    depth[spikes] -= 0.05
    fit = fit_tag_plane(depth, px, K, OPT)
    assert not check_occlusion(depth, px, K, fit, OPT).corner_occluded.any()


def test_farther_pixels_are_not_an_occluder():
    depth, px, _ = plane_scene()
    u, v = np.round(px[0]).astype(int)
    depth[v - 10 : v + 11, u - 10 : u + 11] = np.inf
    fit = fit_tag_plane(depth, px, K, OPT)
    assert not check_occlusion(depth, px, K, fit, OPT).corner_occluded.any()


@pytest.mark.parametrize(
    "kwargs", [{"shrink": 1.0}, {"max_samples": 0}, {"occlusion_m": 0.0}, {"iterations": 1.5}]
)
def test_bad_depth_options(kwargs):
    with pytest.raises(ConfigError):
        DepthOptions(**kwargs)


def test_plane_fit_averages_depth_image_noise():
    """Per-pixel noise k*Z^2 (about 1 mm here) leaves corner depths far more accurate."""
    depth, px, z = plane_scene()
    k = 0.005
    noisy = add_depth_image_noise(depth, k, np.random.default_rng(3))
    fit = fit_tag_plane(noisy, px, K, OPT)
    assert fit.ok
    sigma_pixel = k * z.mean() ** 2
    assert np.abs(fit.depth_at(K, px) - z).max() < 0.3 * sigma_pixel
    np.testing.assert_allclose(fit.rms_m, sigma_pixel, rtol=0.25)
    assert not check_occlusion(noisy, px, K, fit, OPT).corner_occluded.any()


class RecordingDepth:
    """A depth image (the DepthImage protocol) that records every pixel read."""

    def __init__(self, depth):
        self._depth = depth
        self.shape = depth.shape
        self.read: list[tuple[np.ndarray, np.ndarray]] = []

    def __getitem__(self, index):
        v, u = (np.asarray(i) for i in index)
        self.read.append((v.ravel(), u.ravel()))
        return self._depth[v, u]


@pytest.mark.parametrize("seed", range(6))
def test_depth_box_holds_every_pixel_the_depth_stage_reads(seed):
    """The rectangle a lazy depth image is asked to read back covers the plane fit's and
    the occlusion test's pixels, for random quads, some running off the image."""
    rng = np.random.default_rng(seed)
    depth, px, _ = plane_scene(dist=rng.uniform(0.25, 0.6), tilt=rng.uniform(-0.5, 0.5, 3))
    px = px + rng.uniform(-200.0, 200.0, size=2)  # some quads leave the image
    depth[200:260, 300:360] -= 0.05  # an occluder: the occlusion test reads all its pixels
    rec = RecordingDepth(depth)
    fit = fit_tag_plane(rec, px, K, OPT)
    if fit.ok:
        check_occlusion(rec, px, K, fit, OPT)
    box = depth_box(px, depth.shape, OPT)
    v, u = (np.concatenate(x) for x in zip(*rec.read, strict=True))
    in_img = (v >= 0) & (v < K.height) & (u >= 0) & (u < K.width)
    assert in_img.all()  # outside pixels are clamped to the border, never read
    if v.size:
        v0, v1, u0, u1 = box
        assert v0 <= v.min() and v.max() < v1 and u0 <= u.min() and u.max() < u1


def test_read_depth_equals_indexing_for_any_layout():
    depth, _, _ = plane_scene()
    rng = np.random.default_rng(1)
    v = rng.integers(0, K.height, size=300)
    u = rng.integers(0, K.width, size=300)
    for image in (depth, np.asfortranarray(depth), depth.astype(np.float64)):
        got = read_depth(image, v, u)
        assert got.dtype == np.float64
        assert np.array_equal(got, image[v, u].astype(np.float64))


def test_clean_and_spiky_depth_give_no_occlusion_by_either_path():
    """No pixel in front of the plane ends the test early; isolated spikes in front of
    it go through the full test, which ignores them (they are not solid)."""
    depth, px, _ = plane_scene()
    fit = fit_tag_plane(depth, px, K, OPT)
    clean = check_occlusion(depth, px, K, fit, OPT)
    spiky = depth.copy()
    c = np.round(px).astype(int)
    spiky[c[:, 1], c[:, 0]] -= 0.05  # one spike on every corner pixel
    occ = check_occlusion(spiky, px, K, fit, OPT)
    for o in (clean, occ):
        assert not o.corner_occluded.any()
        assert np.array_equal(o.corner_fraction, np.zeros(4))
        assert np.array_equal(o.side_fraction, np.zeros(4))
    solid = depth.copy()
    solid[c[0, 1] - 3 : c[0, 1] + 4, c[0, 0] - 3 : c[0, 0] + 4] -= 0.05  # a 7x7 patch on p1
    assert check_occlusion(solid, px, K, fit, OPT).corner_occluded[0]
