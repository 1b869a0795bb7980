"""Statistics over noise seeds: means with confidence intervals and paired comparisons.

**Intervals.** A metric's 95 % confidence interval over ``n`` seeds is the Student t
interval ``mean +- t(0.975, n - 1) s / sqrt(n)`` (``s`` the sample standard deviation);
``ci95`` is its half-width. It needs ``n >= 2`` (otherwise ``None``). Booleans
(``converged``, ``stalled``) count as 0/1: their mean is the fraction of seeds, and the
Wilson score interval ``wilson95 = [low, high]`` is given beside the t half-width, since
the t interval is poor for fractions near 0 or 1.

**Paired comparisons.** Every controller meets the same noise seeds (common random
numbers), so a controller is compared with the reference seed by seed: the differences
``d_i = other_i - reference_i`` give ``mean_diff`` and its t interval ``ci95``, the
two-sided paired t-test's ``p_ttest`` (:func:`scipy.stats.ttest_rel`) and the Wilcoxon
signed-rank test's ``p_wilcoxon`` (:func:`scipy.stats.wilcoxon`, which does not assume
normal differences). A p-value is ``None`` where the test is undefined (fewer than two
pairs, or every difference equal so the spread is zero).

**Undefined values.** Response and settling times (and the MSE, which starts at the
response time) do not exist for a seed that never settled. They are never dropped
silently: a metric reports ``n`` (seeds where it is defined) and ``undefined`` (seeds
where it is not); a paired comparison uses the seeds where both are defined and reports
``undefined_reference`` and ``undefined_other``, the seeds lost on each side.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as sps

CONFIDENCE = 0.95


def _defined(values: Iterable[Any]) -> tuple[np.ndarray, int]:
    """Finite values as floats (bools as 0/1) and the number of undefined ones."""
    vals, undefined = [], 0
    for v in values:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            undefined += 1
        else:
            vals.append(float(v))
    return np.asarray(vals, dtype=float), undefined


def t_half_width(values: Sequence[float] | np.ndarray, confidence: float = CONFIDENCE) -> float:
    """Half-width of the Student t confidence interval of the mean (nan when n < 2)."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n < 2:
        return float("nan")
    t = float(sps.t.ppf(0.5 + confidence / 2.0, n - 1))
    return t * float(np.std(x, ddof=1)) / math.sqrt(n)


def wilson_interval(
    successes: int, n: int, confidence: float = CONFIDENCE
) -> tuple[float, float] | None:
    """Wilson score interval of a fraction ``successes / n`` (None when n = 0)."""
    if n == 0:
        return None
    ci = sps.binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def describe(values: Iterable[Any], confidence: float = CONFIDENCE) -> dict[str, Any]:
    """Mean, ci95 half-width, n and undefined count of one metric over seeds.

    Booleans also get ``count`` (seeds where true) and ``wilson95``.
    """
    raw = list(values)
    x, undefined = _defined(raw)
    out: dict[str, Any] = {
        "mean": float(x.mean()) if x.size else None,
        "ci95": _num(t_half_width(x, confidence)),
        "n": int(x.size),
        "undefined": undefined,
    }
    if raw and all(isinstance(v, bool) or v is None for v in raw):
        k = int(x.sum())
        out["count"] = k
        out["wilson95"] = wilson_interval(k, int(x.size), confidence)
    return out


def _p_value(fn: Any, d: np.ndarray) -> float | None:
    if d.size < 2 or np.all(d == d[0]):
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(fn(d).pvalue)
    return _num(p)


def paired(
    reference: Sequence[Any], other: Sequence[Any], confidence: float = CONFIDENCE
) -> dict[str, Any]:
    """Paired comparison of one metric, seed by seed (``other - reference``).

    Args:
        reference: The reference controller's values, one per seed (None: undefined).
        other: The other controller's values on the same seeds, in the same order.
    """
    if len(reference) != len(other):
        raise ValueError(f"paired samples differ in length: {len(reference)} vs {len(other)}")
    keep, und_ref, und_oth = [], 0, 0
    for r, o in zip(reference, other, strict=True):
        r_ok = _defined([r])[1] == 0
        o_ok = _defined([o])[1] == 0
        und_ref += not r_ok
        und_oth += not o_ok
        if r_ok and o_ok:
            keep.append(float(o) - float(r))
    d = np.asarray(keep, dtype=float)
    return {
        "mean_diff": float(d.mean()) if d.size else None,
        "ci95": _num(t_half_width(d, confidence)),
        "p_ttest": _p_value(lambda x: sps.ttest_1samp(x, 0.0), d),
        "p_wilcoxon": _p_value(sps.wilcoxon, d),
        "n": int(d.size),
        "undefined_reference": und_ref,
        "undefined_other": und_oth,
    }


def summarize_runs(
    runs: Sequence[Mapping[str, Any]], metrics: Sequence[str], confidence: float = CONFIDENCE
) -> dict[str, Any]:
    """Flat ``METRIC_mean``, ``METRIC_ci95``, ``METRIC_n``, ``METRIC_undefined`` of runs.

    Booleans add ``METRIC_count`` and ``METRIC_wilson95``.
    """
    out: dict[str, Any] = {"seeds": len(runs)}
    for m in metrics:
        for k, v in describe([r.get(m) for r in runs], confidence).items():
            out[f"{m}_{k}"] = v
    return out


def paired_runs(
    reference: Sequence[Mapping[str, Any]],
    other: Sequence[Mapping[str, Any]],
    metrics: Sequence[str],
    confidence: float = CONFIDENCE,
) -> dict[str, dict[str, Any]]:
    """:func:`paired` for every metric of two controllers' runs on the same seeds."""
    return {
        m: paired([r.get(m) for r in reference], [o.get(m) for o in other], confidence)
        for m in metrics
    }


__all__ = [
    "CONFIDENCE",
    "describe",
    "paired",
    "paired_runs",
    "summarize_runs",
    "t_half_width",
    "wilson_interval",
]
