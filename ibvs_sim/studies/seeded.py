"""Controllers compared over many noise seeds (``compare --seeds N``).

Every controller runs the same scenario once per seed ``base, base + 1, ..., base + N - 1``
(``base`` is ``--seed`` or the scenario's seed), so all controllers meet the same sensor
noise, seed by seed. The runs go to a process pool (one episode per task); the result
holds every metric's mean and 95 % interval per controller and the paired differences to
a reference controller (see :mod:`ibvs_sim.utils.stats` for the intervals and tests).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.summary import COMPARE_KEYS, LABEL_KEYS
from ibvs_sim.utils.process_pool import Progress, run_jobs
from ibvs_sim.utils.stats import paired_runs, summarize_runs

#: Metrics of a ``compare`` entry that get statistics (numbers and booleans).
SEEDED_METRICS = tuple(k for k in COMPARE_KEYS if k not in LABEL_KEYS)


def seed_list(base: int, n: int) -> list[int]:
    """The ``n`` consecutive noise seeds from ``base``."""
    return [base + i for i in range(n)]


def run_one(
    scenario: Scenario,
    controller: str,
    oracle: bool | None,
    seed: int,
    duration_s: float | None,
    render_ahead: bool = True,
) -> dict[str, Any]:
    """One episode's ``compare`` entry (picklable arguments, for a process pool)."""
    from ibvs_sim.experiment.runner import run_scenario
    from ibvs_sim.experiment.summary import compare_summary

    tr = run_scenario(
        scenario,
        controller,
        oracle=oracle,
        seed=seed,
        duration_s=duration_s,
        render_ahead=render_ahead,
    )
    return {**compare_summary(tr), "seed": seed}


def run_seeds(
    scenario: Scenario,
    controllers: Sequence[str],
    seeds: Sequence[int],
    *,
    oracle: bool | None = None,
    duration_s: float | None = None,
    workers: int = 1,
    progress: Progress | None = None,
    run: Callable[..., dict[str, Any]] = run_one,
) -> dict[str, list[dict[str, Any]]]:
    """Every controller on every seed: the entries per controller, in seed order.

    With ``workers > 1`` the episodes run in a pool of that many processes (each renders
    in its own process, so no rendering ahead); otherwise one after another here.
    """
    pairs = [(c, s) for s in seeds for c in controllers]
    # each pool process renders alone: no rendering ahead there
    ahead = () if workers <= 1 else (False,)
    jobs = [(scenario, c, oracle, s, duration_s, *ahead) for c, s in pairs]
    results = run_jobs(run, jobs, workers, progress)
    out: dict[str, list[dict[str, Any]]] = {c: [] for c in controllers}
    for (c, _), r in zip(pairs, results, strict=True):
        out[c].append(r)
    return out


def seeded_summary(
    scenario_name: str,
    runs: dict[str, list[dict[str, Any]]],
    seeds: Sequence[int],
    reference: str,
    *,
    oracle: bool,
    metrics: Sequence[str] = SEEDED_METRICS,
) -> dict[str, Any]:
    """The ``compare --seeds --json`` object.

    Keys: ``scenario``, ``seeds`` (the list), ``features``, ``reference``, ``controllers``
    (per controller the flat ``METRIC_mean`` / ``METRIC_ci95`` / ``METRIC_n`` /
    ``METRIC_undefined`` statistics), ``paired`` (per other controller: ``reference``,
    ``other`` and per metric the :func:`ibvs_sim.utils.stats.paired` object) and ``runs`` (every
    episode's ``compare`` entry per controller, in seed order).
    """
    if reference not in runs:
        raise ValueError(f"reference {reference!r} is not among the controllers {list(runs)}")
    ref = runs[reference]
    return {
        "scenario": scenario_name,
        "seeds": list(seeds),
        "features": "oracle" if oracle else "rendered",
        "reference": reference,
        "controllers": {c: summarize_runs(r, metrics) for c, r in runs.items()},
        "paired": {
            c: {"reference": reference, "other": c, **paired_runs(ref, r, metrics)}
            for c, r in runs.items()
            if c != reference
        },
        "runs": runs,
    }


def _ci(s: dict[str, Any], m: str, nd: int) -> str:
    mean, ci = s[f"{m}_mean"], s[f"{m}_ci95"]
    if mean is None:
        return "-"
    txt = f"{mean:.{nd}f}" + ("" if ci is None else f" ± {ci:.{nd}f}")
    if s[f"{m}_undefined"]:
        txt += f" ({s[f'{m}_n']})"
    return txt


def _p(p: float | None) -> str:
    return "-" if p is None else (f"{p:.3f}" if p >= 1e-3 else f"{p:.1e}")


TABLE_METRICS = (("rt_s", 2), ("settle_s", 2), ("itae", 1), ("mse", 3), ("final_error_px", 3))


def seeded_table(summary: dict[str, Any]) -> str:
    """Text tables of a :func:`seeded_summary`: means ± ci95, then the paired tests."""
    n = len(summary["seeds"])
    head = f"{'controller':<10} {'conv':>5} " + " ".join(f"{m:>16}" for m, _ in TABLE_METRICS)
    lines = [
        f"scenario {summary['scenario']}, {n} noise seeds ({summary['features']} features): "
        "mean ± 95 % t half-width (n where some seeds are undefined)",
        head,
        "-" * len(head),
    ]
    for c, s in summary["controllers"].items():
        conv = f"{s['converged_count']}/{s['converged_n']}"
        cells = " ".join(f"{_ci(s, m, nd):>16}" for m, nd in TABLE_METRICS)
        lines.append(f"{c:<10} {conv:>5} {cells}")
    ref = summary["reference"]
    lines += [
        "",
        f"paired differences (other - {ref}): mean ± 95 % half-width [n] p(t-test) p(Wilcoxon)",
    ]
    for c, pr in summary["paired"].items():
        for m, nd in TABLE_METRICS:
            d = pr[m]
            if d["mean_diff"] is None:
                lines.append(
                    f"{c:<10} {m:<15} - (no seed where both are defined: undefined on "
                    f"{d['undefined_reference']} {ref}, {d['undefined_other']} {c})"
                )
                continue
            ci = "" if d["ci95"] is None else f" ± {d['ci95']:.{nd}f}"
            lost = d["undefined_reference"] + d["undefined_other"]
            note = (
                ""
                if not lost
                else f"  undefined: {d['undefined_reference']} {ref}, {d['undefined_other']} {c}"
            )
            tests = f"p={_p(d['p_ttest'])} p={_p(d['p_wilcoxon'])}"
            if d["p_ttest"] is None and d["n"] >= 2:
                tests = "(the same difference on every seed: no test)"
            lines.append(f"{c:<10} {m:<15} {d['mean_diff']:+.{nd}f}{ci} [{d['n']}] {tests}{note}")
    return "\n".join(lines)


__all__ = ["SEEDED_METRICS", "run_one", "run_seeds", "seed_list", "seeded_summary", "seeded_table"]
