"""Confidence intervals and paired tests over seeds, against hand computation and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from ibvs_sim.utils.stats import describe, paired, summarize_runs, t_half_width, wilson_interval


def test_t_half_width_matches_a_hand_computed_interval() -> None:
    # 1..5: mean 3, s = sqrt(2.5); t(0.975, 4) = 2.7764451 (printed t tables)
    hand = 2.7764451 * math.sqrt(2.5) / math.sqrt(5)
    assert t_half_width([1, 2, 3, 4, 5]) == pytest.approx(hand, rel=1e-6)
    d = describe([1, 2, 3, 4, 5])
    assert d["mean"] == 3.0 and d["n"] == 5 and d["undefined"] == 0


@pytest.mark.parametrize("n", [2, 3, 10, 30])
def test_t_half_width_matches_scipy_interval(n: int) -> None:
    x = np.random.default_rng(n).normal(4.0, 2.0, n)
    lo, hi = sps.t.interval(0.95, n - 1, loc=x.mean(), scale=sps.sem(x))
    assert t_half_width(x) == pytest.approx((hi - lo) / 2, rel=1e-10)


def test_interval_covers_the_true_mean_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(2000):
        x = rng.normal(1.0, 3.0, 8)
        hits += abs(x.mean() - 1.0) <= t_half_width(x)
    assert 0.93 < hits / 2000 < 0.97


def test_undefined_values_are_counted_not_dropped_silently() -> None:
    d = describe([1.0, None, 3.0, float("nan")])
    assert d == {"mean": 2.0, "ci95": pytest.approx(t_half_width([1, 3])), "n": 2, "undefined": 2}
    one = describe([None, 2.0])
    assert one["mean"] == 2.0 and one["ci95"] is None and one["undefined"] == 1
    none = describe([None, None])
    assert none["mean"] is None and none["n"] == 0 and none["undefined"] == 2


def test_booleans_get_a_fraction_and_the_wilson_interval() -> None:
    d = describe([True, True, False, True])
    assert d["mean"] == 0.75 and d["count"] == 3
    # Wilson score interval, written out: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    z, n, p = sps.norm.ppf(0.975), 4, 0.75
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert d["wilson95"] == pytest.approx((c - h, c + h), rel=1e-9)
    assert wilson_interval(0, 0) is None


def test_paired_difference_and_p_values_match_scipy() -> None:
    rng = np.random.default_rng(3)
    ref = rng.normal(3.0, 0.5, 30)
    other = ref + rng.normal(-0.1, 0.2, 30)
    p = paired(list(ref), list(other))
    d = other - ref
    assert p["mean_diff"] == pytest.approx(d.mean(), rel=1e-12)
    assert p["ci95"] == pytest.approx(t_half_width(d))
    assert p["p_ttest"] == pytest.approx(sps.ttest_rel(other, ref).pvalue, rel=1e-10)
    assert p["p_wilcoxon"] == pytest.approx(sps.wilcoxon(other, ref).pvalue, rel=1e-10)
    assert p["n"] == 30


def test_pairing_matters_a_shared_offset_is_cancelled() -> None:
    # a large seed-to-seed spread shared by both: unpaired it hides a small shift, paired
    # it is removed
    rng = np.random.default_rng(11)
    base = rng.normal(0.0, 10.0, 20)
    ref, other = base, base + 0.5 + rng.normal(0.0, 0.05, 20)
    assert paired(list(ref), list(other))["p_ttest"] < 1e-6
    assert sps.ttest_ind(other, ref).pvalue > 0.5


def test_paired_uses_only_seeds_where_both_are_defined_and_says_so() -> None:
    ref = [1.0, None, 2.0, 3.0, 4.0]
    other = [1.5, 2.0, None, 3.2, 4.9]
    p = paired(ref, other)
    assert p["n"] == 3
    assert p["undefined_reference"] == 1 and p["undefined_other"] == 1
    assert p["mean_diff"] == pytest.approx(np.mean([0.5, 0.2, 0.9]))
    assert p["p_ttest"] == pytest.approx(sps.ttest_rel([1.5, 3.2, 4.9], [1.0, 3.0, 4.0]).pvalue)


def test_degenerate_pairs_have_no_p_value() -> None:
    same = paired([1.0, 2.0, 3.0], [2.0, 3.0, 4.0])  # every difference is 1: no spread
    assert same["mean_diff"] == 1.0 and same["p_ttest"] is None and same["p_wilcoxon"] is None
    assert paired([1.0], [2.0])["ci95"] is None
    with pytest.raises(ValueError, match="length"):
        paired([1.0], [1.0, 2.0])


def test_summarize_runs_flat_keys() -> None:
    runs = [{"mse": 2.0, "converged": True}, {"mse": 4.0, "converged": False}]
    s = summarize_runs(runs, ["mse", "converged"])
    assert s["seeds"] == 2
    assert s["mse_mean"] == 3.0
    assert s["mse_ci95"] == pytest.approx(sps.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2))
    assert s["converged_mean"] == 0.5 and s["converged_count"] == 1
