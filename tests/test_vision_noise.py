"""Sensor noise: sample statistics match the configuration; drops happen at rate p."""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.vision import NoiseConfig, TagDetection, add_depth_image_noise, apply_noise
from ibvs_sim.vision.noise import draw_dropped

N = 20_000


def clean(depths=(0.25, 0.4, 0.6, 1.0)):
    return TagDetection(
        status="ok",
        corners_px=[[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]],
        depths=depths,
        corner_ok=[True] * 4,
    )


def draws(config, n=N, seed=0, det=None):
    det = det or clean()
    rng = np.random.default_rng(seed)
    out = [apply_noise(det, config, rng) for _ in range(n)]
    return det, np.array([o.corners_px for o in out]), np.array([o.depths for o in out])


def test_pixel_noise_mean_and_std():
    sigma = 0.7
    det, px, z = draws(NoiseConfig(pixel_sigma_px=sigma))
    err = (px - det.corners_px).reshape(N, 8)
    # Mean within 4 standard errors; std within 3 % (its standard error is ~0.5 %).
    assert np.abs(err.mean(axis=0)).max() < 4 * sigma / np.sqrt(N)
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=0.03)
    # Independent coordinates.
    assert np.abs(np.corrcoef(err.T) - np.eye(8)).max() < 0.05
    np.testing.assert_array_equal(z, np.broadcast_to(det.depths, z.shape))


def test_depth_noise_grows_with_z_squared():
    k = 0.004
    det, px, z = draws(NoiseConfig(depth_k_per_m=k))
    expected = k * det.depths**2
    err = z - det.depths
    assert (np.abs(err.mean(axis=0)) < 4 * expected / np.sqrt(N)).all()
    np.testing.assert_allclose(err.std(axis=0), expected, rtol=0.03)
    np.testing.assert_array_equal(px, np.broadcast_to(det.corners_px, px.shape))


def test_nan_values_stay_nan():
    det = clean().replace(
        corners_px=np.array([[np.nan, np.nan], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]),
        depths=np.array([np.nan, 0.3, 0.3, 0.3]),
    )
    out = apply_noise(det, NoiseConfig(1.0, 0.01), np.random.default_rng(0))
    assert np.isnan(out.corners_px[0]).all() and np.isnan(out.depths[0])
    assert np.isfinite(out.corners_px[1:]).all() and np.isfinite(out.depths[1:]).all()
    assert out.status == det.status
    np.testing.assert_array_equal(out.corner_ok, det.corner_ok)


@pytest.mark.parametrize("p", [0.0, 0.05, 0.3, 1.0])
def test_drop_rate_matches_p(p):
    rng = np.random.default_rng(11)
    n = 20_000
    dropped = sum(draw_dropped(NoiseConfig(drop_prob=p), rng) for _ in range(n))
    assert abs(dropped / n - p) <= 4 * np.sqrt(p * (1 - p) / n) + 1e-12


def test_same_seed_same_noise_and_zero_config_draws_nothing():
    cfg = NoiseConfig(pixel_sigma_px=0.5, depth_k_per_m=0.003)
    _, px1, z1 = draws(cfg, n=50, seed=5)
    _, px2, z2 = draws(cfg, n=50, seed=5)
    np.testing.assert_array_equal(px1, px2)
    np.testing.assert_array_equal(z1, z2)
    rng = np.random.default_rng(9)
    state = rng.bit_generator.state
    det = clean()
    assert apply_noise(det, NoiseConfig(), rng) is det
    assert not draw_dropped(NoiseConfig(), rng)
    assert rng.bit_generator.state == state
    # A noise-free config needs no generator at all.
    assert apply_noise(det, NoiseConfig(), None) is det


def test_noisy_config_without_generator_is_an_error():
    with pytest.raises(ConfigError, match="Generator"):
        apply_noise(clean(), NoiseConfig(pixel_sigma_px=1.0), None)
    with pytest.raises(ConfigError, match="Generator"):
        draw_dropped(NoiseConfig(drop_prob=0.5), None)


@pytest.mark.parametrize(
    "kwargs",
    [{"pixel_sigma_px": -1.0}, {"depth_k_per_m": np.nan}, {"drop_prob": 1.5}, {"drop_prob": -0.1}],
)
def test_bad_noise_config(kwargs):
    with pytest.raises(ConfigError):
        NoiseConfig(**kwargs)


def test_depth_image_noise_statistics():
    k = 0.005
    depth = np.full((200, 300), 0.5, dtype=np.float32)
    depth[:, :100] = 0.8
    depth[0, 0] = np.inf
    depth[0, 1] = np.nan
    noisy = add_depth_image_noise(depth, k, np.random.default_rng(4))
    assert noisy.dtype == np.float32
    assert noisy[0, 0] == np.inf and np.isnan(noisy[0, 1])
    for z, cols in ((0.5, slice(100, None)), (0.8, slice(0, 100))):
        e = noisy[1:, cols].astype(float) - z
        assert abs(e.mean()) < 4 * k * z**2 / np.sqrt(e.size)
        np.testing.assert_allclose(e.std(), k * z**2, rtol=0.03)
