"""Same scenario and seed: the same trajectory; another seed: another one."""

from __future__ import annotations

import numpy as np

from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario

ARRAYS = ("features", "depths", "twist_cmd", "twist_measured", "q", "qdot", "alpha")


def test_oracle_runs_are_bitwise_identical_for_a_seed_and_differ_across_seeds() -> None:
    sc = load_scenario("test1")
    a = run_scenario(sc, "fampc", oracle=True, seed=3, duration_s=2.0)
    b = run_scenario(sc, "fampc", oracle=True, seed=3, duration_s=2.0)
    c = run_scenario(sc, "fampc", oracle=True, seed=4, duration_s=2.0)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(a.features, c.features)
    assert not np.array_equal(a.q, c.q)


def test_rendered_runs_agree_to_1e9_for_a_seed() -> None:
    sc = load_scenario("test2")
    a = run_scenario(sc, "fampc", seed=5, duration_s=1.0)
    b = run_scenario(sc, "fampc", seed=5, duration_s=1.0)
    for name in ARRAYS:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-9, err_msg=name)
    assert np.all(a.detection_status == "ok")
