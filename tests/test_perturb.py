"""Random initial poses: inside the bounds, reachable, seeded, spread as configured."""

from __future__ import annotations

import numpy as np

from ibvs_sim.experiment.perturb import PoseNoise, perturbed_scenario, sample_initial_features
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.setup_pose import initial_state


def test_samples_are_seeded_inside_the_bounds_and_reachable() -> None:
    sc = load_scenario("test1")
    a = [sample_initial_features(sc, np.random.default_rng(7)) for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    rng = np.random.default_rng(1)
    c = sc.controller
    for _ in range(10):
        s = perturbed_scenario(sc, rng)
        px = s.initial_px
        assert np.all((px[:, 0] >= c.u_min_px + 10) & (px[:, 0] <= c.u_max_px - 10))
        assert np.all((px[:, 1] >= c.v_min_px + 10) & (px[:, 1] <= c.v_max_px - 10))
        initial_state(s)  # raises if unreachable


def test_zero_noise_returns_the_scenario_features_up_to_pnp_residual() -> None:
    sc = load_scenario("test2")
    px = sample_initial_features(sc, np.random.default_rng(0), PoseNoise(0.0, 0.0, 0.0))
    assert np.abs(px - sc.initial_px).max() < 2.0


def test_spread_grows_with_the_configured_noise() -> None:
    sc = load_scenario("test2")
    base = sample_initial_features(sc, np.random.default_rng(0), PoseNoise(0.0, 0.0, 0.0))

    def spread(sigma_t: float) -> float:
        rng = np.random.default_rng(3)
        d = [
            np.abs(sample_initial_features(sc, rng, PoseNoise(sigma_t, 0.0)) - base).mean()
            for _ in range(20)
        ]
        return float(np.mean(d))

    assert spread(0.005) < spread(0.02)
