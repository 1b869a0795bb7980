"""Fuzzy weight schedule (Table 1).

Oracles: scikit-fuzzy's own ControlSystemSimulation; closed-form centroids of single
triangles; hand-computed normalization of Eq. 22.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from skfuzzy import control as ctrl

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.fuzzy import (
    FuzzyAlphaTable,
    FuzzyScheduler,
    FuzzySets,
    build_skfuzzy_system,
    input_memberships,
    mamdani_alpha,
)
from ibvs_sim.core.errors import ConfigError

# scikit-fuzzy's control module calls np.maximum with a positional output (deprecated)
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

CONFIG = ControllerConfig()
SETS = FuzzySets.from_config(CONFIG)


@pytest.fixture(scope="module")
def table() -> FuzzyAlphaTable:
    return FuzzyAlphaTable.from_config(CONFIG)


@pytest.fixture(scope="module")
def skfuzzy_sim() -> ctrl.ControlSystemSimulation:
    return ctrl.ControlSystemSimulation(build_skfuzzy_system(SETS))


def _sk(sim: ctrl.ControlSystemSimulation, s: float, m: float) -> float:
    sim.input["s"] = s
    sim.input["m"] = m
    sim.compute()
    return float(sim.output["alpha"])


def _grid(centers: tuple[float, float, float]) -> np.ndarray:
    """Seven points per axis covering every set: cores, midpoints and the far end."""
    c0, c1, c2 = centers
    return np.array([c0, 0.5 * (c0 + c1), c1, 0.5 * (c1 + c2), c2, 0.5 * (c2 + 1.0), 1.0])


def test_table_and_vectorized_inference_match_skfuzzy(
    table: FuzzyAlphaTable, skfuzzy_sim: ctrl.ControlSystemSimulation
) -> None:
    rng = np.random.default_rng(0)
    pts = [(s, m) for s in _grid(SETS.s_centers) for m in _grid(SETS.m_centers)]
    pts += [(s, m) for s, m in zip(rng.uniform(0, 0.05, 20), rng.uniform(0, 0.3, 20), strict=True)]
    pts += [(s, m) for s, m in zip(np.linspace(0, 1, 7), np.linspace(0, 1, 7), strict=True)]
    for s, m in pts:
        ref = _sk(skfuzzy_sim, s, m)
        assert abs(table(s, m) - ref) <= 1.0, (s, m)
        assert abs(float(mamdani_alpha(s, m, SETS)) - ref) <= 0.05, (s, m)


def test_single_rule_corners_are_triangle_centroids(table: FuzzyAlphaTable) -> None:
    # Where one rule fires fully, alpha is the centroid of one output triangle.
    a, w = SETS.alpha_max, (SETS.alpha_max - SETS.alpha_min) / 4
    assert table(0.0, 0.0) == pytest.approx(a - w / 3, abs=1e-6)  # (C1, D1) -> O5
    assert table(1.0, 1.0) == pytest.approx(w / 3, abs=1e-6)  # (C3, D3) -> O1
    assert table(1.0, 0.0) == pytest.approx(w, abs=1e-6)  # (C3, D1) -> O2
    assert table(0.0, 1.0) == pytest.approx(2 * w, abs=1e-6)  # (C1, D3) -> O3
    s1, m1 = SETS.s_centers[1], SETS.m_centers[1]
    assert table(s1, m1) == pytest.approx(2 * w, abs=1e-6)  # (C2, D2) -> O3
    # clipped inputs
    assert table(-1.0, 5.0) == table(0.0, 1.0)


def test_alpha_decreases_with_error_level_and_rate(table: FuzzyAlphaTable) -> None:
    s_axis = np.linspace(0.0, 1.0, 201) ** 3  # dense near zero, where the sets are
    m_axis = np.linspace(0.0, 1.0, 101)
    A = np.array([[table(s, m) for m in m_axis] for s in s_axis])  # [s, m]
    # every row and column ends clearly lower than it starts
    assert np.all(A[0, :] - A[-1, :] > 30.0)
    assert np.all(A[:, 0] - A[:, -1] > 30.0)
    # and decreases overall: rises are small and rare compared with the falls
    for d in (np.diff(A, axis=0), np.diff(A, axis=1)):
        assert d[d > 0].sum() < 0.05 * -d[d < 0].sum()
    # at the set cores the order is strict (Table 1 read along rows and columns)
    cs, cm = SETS.s_centers, SETS.m_centers
    core = np.array([[table(s, m) for m in cm] for s in cs])
    assert np.all(np.diff(core, axis=0) <= 0) and np.all(np.diff(core, axis=1) <= 0)
    assert core[0, 0] > core[1, 1] > core[2, 2]


def test_memberships_partition_unity() -> None:
    x = np.linspace(0, 1, 1001)
    mu = input_memberships(x, SETS.s_centers)
    assert np.allclose(mu.sum(axis=0), 1.0)
    assert mu.min() >= 0.0


def test_scheduler_normalization() -> None:
    cfg = ControllerConfig(fuzzy_s_floor_px=50.0, fuzzy_m_time_s=0.5)
    sch = FuzzyScheduler(cfg)
    a0, rate0, s0, m0 = sch.update(1000.0)
    assert (rate0, s0, m0) == (0.0, 1.0, 0.0)
    _, rate1, s1, m1 = sch.update(900.0)
    assert rate1 == pytest.approx(100.0 / cfg.Ts)
    assert s1 == pytest.approx(0.9)
    assert m1 == pytest.approx(rate1 * 0.5 / 1000.0)
    _, _, s2, _ = sch.update(1200.0)  # a larger error raises the reference
    assert s2 == 1.0 and sch.s_ref == 1200.0
    sch.reset()
    assert math.isnan(sch.s_ref)
    _, _, s3, _ = sch.update(10.0)  # floor
    assert s3 == pytest.approx(10.0 / 50.0)
    assert a0 == pytest.approx(sch.table(1.0, 0.0))


def test_invalid_fuzzy_settings_are_rejected() -> None:
    with pytest.raises(ConfigError, match="fuzzy_s_centers"):
        ControllerConfig(fuzzy_s_centers=(0.0, 0.5, 0.4))
    with pytest.raises(ConfigError, match="fuzzy_m_centers"):
        ControllerConfig(fuzzy_m_centers=(0.0, 0.5, 1.5))
    with pytest.raises(ConfigError, match="fuzzy_table_size"):
        ControllerConfig(fuzzy_table_size=2)


# the table cache --------------------------------------------------------------------

_BUILD_TABLE = (
    "import sys; from ibvs_sim.control.config import ControllerConfig; "
    "from ibvs_sim.control.fuzzy import FuzzyAlphaTable; "
    "t = FuzzyAlphaTable.from_config(ControllerConfig()); "
    "print('skfuzzy' in sys.modules, float(t.table.sum()).hex())"
)


def _fresh_table(sets: FuzzySets, size: int) -> np.ndarray:
    """The inference on the table's grid, computed here with scikit-fuzzy's memberships."""
    from ibvs_sim.control.fuzzy import axis_grid

    S, M = np.meshgrid(
        axis_grid(sets.s_centers, size), axis_grid(sets.m_centers, size), indexing="ij"
    )
    return mamdani_alpha(S, M, sets)


def test_cached_table_is_the_computed_one(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A table read back from the cache file equals the inference computed afresh, bit for
    bit; a damaged file is computed again."""
    from ibvs_sim.control import fuzzy

    monkeypatch.setenv(fuzzy.CACHE_ENV, str(tmp_path))
    sets = FuzzySets(s_centers=(0.0, 0.2, 0.9), m_centers=(0.0, 0.25, 1.0), alpha_max=150.0)
    monkeypatch.setattr(fuzzy, "_TABLES", {})
    first = FuzzyAlphaTable(sets, 41).table
    files = list(tmp_path.glob("fuzzy_alpha_*.npy"))
    assert len(files) == 1
    monkeypatch.setattr(fuzzy, "_TABLES", {})  # a new process: only the file is left
    again = FuzzyAlphaTable(sets, 41).table
    fresh = _fresh_table(sets, 41)
    assert np.array_equal(first, fresh) and np.array_equal(again, fresh)
    files[0].write_bytes(b"not a table")
    monkeypatch.setattr(fuzzy, "_TABLES", {})
    assert np.array_equal(FuzzyAlphaTable(sets, 41).table, fresh)


def test_another_definition_is_another_table(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ibvs_sim.control import fuzzy

    monkeypatch.setenv(fuzzy.CACHE_ENV, str(tmp_path))
    a = FuzzyAlphaTable(FuzzySets(alpha_max=200.0), 21).table
    b = FuzzyAlphaTable(FuzzySets(alpha_max=100.0), 21).table
    assert len(list(tmp_path.glob("fuzzy_alpha_*.npy"))) == 2
    assert np.allclose(b, 0.5 * a, rtol=1e-9)  # the output universe scales with alpha_max


def test_a_cached_table_needs_no_skfuzzy(tmp_path) -> None:
    """scikit-fuzzy is imported to build a table, not to read a cached one."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "IBVS_SIM_CACHE_DIR": str(tmp_path)}
    runs = [
        subprocess.run(
            [sys.executable, "-c", _BUILD_TABLE],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        ).stdout.split()
        for _ in range(2)
    ]
    assert runs[0][0] == "True" and runs[1][0] == "False"
    assert runs[0][1] == runs[1][1]
