"""Summary of a sweep's table: statistics per controller, as text and as figures.

Per controller:

* **success rate**: fraction of its episodes that converged (final error < 1 px); an
  episode with an ``error`` counts as a failure;
* **RT** and **ITAE**: median and quartiles over the episodes where they are defined
  (RT only exists for episodes that settled);
* **visibility violations**: number of episodes in which a feature left the output
  bounds (violation > 0 px) and the largest violation (px);
* **stalled**: number of episodes that stalled (:mod:`ibvs_sim.experiment.stall`);
* **success vs initial error**: success rate in equal-width bins of the initial mean
  pixel error, the bins shared by every controller.

Figures (PNG): ``success_rate.png``, ``rt_itae.png``, ``visibility.png``,
``success_vs_initial_error.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa

_STYLES = ("o-", "s--", "^-.", "D:")
FIGURES = ("success_rate.png", "rt_itae.png", "visibility.png", "success_vs_initial_error.png")


def _values(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    v = [r[key] for r in rows if r[key] is not None]
    return np.asarray(v, dtype=float)


def _quartiles(v: np.ndarray) -> dict[str, Any]:
    if v.size == 0:
        return {"n": 0, "median": None, "p25": None, "p75": None}
    p25, med, p75 = np.percentile(v, [25, 50, 75])
    return {"n": int(v.size), "median": float(med), "p25": float(p25), "p75": float(p75)}


def _success(r: dict[str, Any]) -> bool:
    return r["error"] is None and bool(r["converged"])


def error_bins(table: pa.Table, n_bins: int = 4) -> np.ndarray:
    """Edges (n + 1,) of equal-width bins over the table's initial errors (px)."""
    e = _values(table.select(["initial_error_px"]).to_pylist(), "initial_error_px")
    if e.size == 0:
        return np.array([0.0, 1.0])
    lo, hi = float(e.min()), float(e.max())
    if hi - lo < 1e-9:
        return np.array([lo - 0.5, hi + 0.5])
    return np.linspace(lo, hi, n_bins + 1)


def _bin_index(e: float, edges: np.ndarray) -> int:
    return int(np.clip(np.searchsorted(edges, e, side="right") - 1, 0, len(edges) - 2))


def summarize(table: pa.Table, n_bins: int = 4) -> dict[str, dict[str, Any]]:
    """Statistics per controller (see the module docstring), controllers in table order."""
    all_rows = table.to_pylist()
    edges = error_bins(table, n_bins)
    out: dict[str, dict[str, Any]] = {}
    for c in dict.fromkeys(r["controller"] for r in all_rows):
        rows = [r for r in all_rows if r["controller"] == c]
        ok = [r for r in rows if r["error"] is None]
        viol = _values(ok, "visibility_violation_px")
        bins = []
        for b in range(len(edges) - 1):
            inb = [
                r
                for r in rows
                if r["initial_error_px"] is not None
                and _bin_index(r["initial_error_px"], edges) == b
            ]
            rate = sum(map(_success, inb)) / len(inb) if inb else None
            bins.append(
                {"lo": float(edges[b]), "hi": float(edges[b + 1]), "n": len(inb), "success": rate}
            )
        out[c] = {
            "episodes": len(rows),
            "errors": len(rows) - len(ok),
            "success_rate": sum(map(_success, rows)) / len(rows),
            "rt_s": _quartiles(_values(ok, "rt_s")),
            "itae": _quartiles(_values(ok, "itae")),
            "visibility_violations": int(np.count_nonzero(viol > 0)),
            "max_visibility_violation_px": float(viol.max()) if viol.size else None,
            "stalled": sum(bool(r.get("stalled")) for r in ok),
            "success_vs_initial_error": bins,
        }
    return out


def _q(d: dict[str, Any], nd: int) -> str:
    if d["median"] is None:
        return "-"
    return f"{d['median']:.{nd}f} [{d['p25']:.{nd}f}, {d['p75']:.{nd}f}]"


def format_summary(summary: dict[str, dict[str, Any]]) -> str:
    """Text tables of a :func:`summarize` result."""
    head = (
        f"{'controller':<10} {'episodes':>8} {'errors':>6} {'success':>7} "
        f"{'RT s median [IQR]':>22} {'ITAE median [IQR]':>26} {'viol.':>5} {'max viol px':>11} "
        f"{'stalled':>7}"
    )
    lines = [head, "-" * len(head)]
    for c, s in summary.items():
        mv = s["max_visibility_violation_px"]
        lines.append(
            f"{c:<10} {s['episodes']:>8} {s['errors']:>6} {100 * s['success_rate']:>6.1f}% "
            f"{_q(s['rt_s'], 2):>22} {_q(s['itae'], 1):>26} {s['visibility_violations']:>5} "
            f"{'-' if mv is None else f'{mv:.1f}':>11} {s['stalled']:>7}"
        )
    if summary:
        first = next(iter(summary.values()))["success_vs_initial_error"]
        cols = [f"{b['lo']:.0f}-{b['hi']:.0f}" for b in first]
        lines += [
            "",
            "success rate by initial error (px):",
            f"{'controller':<10} " + " ".join(f"{c:>11}" for c in cols),
        ]
        for c, s in summary.items():
            cells = [
                "-" if b["success"] is None else f"{100 * b['success']:.0f}% ({b['n']})"
                for b in s["success_vs_initial_error"]
            ]
            lines.append(f"{c:<10} " + " ".join(f"{x:>11}" for x in cells))
    lines.append(
        "success: converged (final error < 1 px); RT/ITAE over the episodes where defined; "
        "viol.: episodes with a feature beyond the output bounds."
    )
    return "\n".join(lines)


def save_summary_figures(table: pa.Table, folder: Path, n_bins: int = 4) -> list[Path]:
    """Write the summary figures (see :data:`FIGURES`) into ``folder``; return their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    summary = summarize(table, n_bins)
    names = list(summary)
    rows = table.to_pylist()
    by = {c: [r for r in rows if r["controller"] == c and r["error"] is None] for c in names}
    x = np.arange(len(names))
    paths = []

    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.bar(x, [100 * summary[c]["success_rate"] for c in names], color="tab:blue")
    ax.set_xticks(x, names)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate (%)")
    ax.set_title("converged episodes per controller")
    paths.append(_save(fig, folder / FIGURES[0]))

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, key, label in zip(axes, ("rt_s", "itae"), ("RT (s)", "ITAE (px s^2)"), strict=True):
        data = [_values(by[c], key) for c in names]
        _dist(ax, data, names)
        ax.set_ylabel(label)
        ax.set_title(f"{label.split()[0]} distribution")
    paths.append(_save(fig, folder / FIGURES[1]))

    fig, ax = plt.subplots(figsize=(5, 3.5))
    vis = [_values(by[c], "visibility_violation_px") for c in names]
    _dist(ax, vis, names)
    for i, c in enumerate(names):
        ax.annotate(
            f"{summary[c]['visibility_violations']}/{summary[c]['episodes']}",
            (i, 1.0),
            xycoords=("data", "axes fraction"),
            ha="center",
            va="top",
        )
    ax.set_ylim(bottom=0.0, top=max(1.0, 1.25 * max((d.max() for d in vis if d.size), default=0)))
    ax.set_ylabel("visibility violation (px)")
    ax.set_title("beyond the output bounds (episodes / all)")
    paths.append(_save(fig, folder / FIGURES[2]))

    fig, ax = plt.subplots(figsize=(6, 3.5))
    rng = np.random.default_rng(0)
    for k, c in enumerate(names):
        bins = summary[c]["success_vs_initial_error"]
        mids = [(b["lo"] + b["hi"]) / 2 for b in bins if b["success"] is not None]
        rates = [100 * b["success"] for b in bins if b["success"] is not None]
        style = _STYLES[k % len(_STYLES)]
        (line,) = ax.plot(mids, rates, style, label=f"{c} (binned)", alpha=0.8)
        e = [r["initial_error_px"] for r in by[c] if r["initial_error_px"] is not None]
        hit = [100.0 * _success(r) for r in by[c] if r["initial_error_px"] is not None]
        ax.plot(e, np.add(hit, rng.uniform(-3, 3, len(hit))), "|", color=line.get_color(), ms=10)
    ax.set_xlabel("initial mean pixel error (px)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-5, 105)
    ax.set_title("success vs initial error (ticks: single episodes)")
    ax.legend()
    paths.append(_save(fig, folder / FIGURES[3]))
    return paths


def _dist(ax: plt.Axes, data: list[np.ndarray], names: list[str]) -> None:
    """Box plot with every episode drawn on top (few episodes are common)."""
    keep = [i for i, d in enumerate(data) if d.size]
    if keep:
        ax.boxplot([data[i] for i in keep], positions=keep, widths=0.5, showfliers=False)
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        ax.plot(i + rng.uniform(-0.12, 0.12, d.size), d, ".", color="tab:blue", alpha=0.6)
    ax.set_xticks(range(len(names)), names)
    ax.set_xlim(-0.6, len(names) - 0.4)


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["FIGURES", "error_bins", "format_summary", "save_summary_figures", "summarize"]
