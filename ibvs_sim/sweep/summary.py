"""Summary of a sweep's table: statistics per controller, as text and as figures.

With a ``[grid]`` the groups are controller x grid cell (the grid columns of the table,
:func:`ibvs_sim.sweep.table.grid_columns`): each entry is labelled ``controller
field=value ...`` (the last part of each dotted field, unless two share it) and carries
``controller`` and ``params``. Per group:

* **success rate**: fraction of its episodes that converged (final error < 1 px); an
  episode with an ``error`` counts as a failure;
* **RT**, **settling time** (below 1 px), **ITAE** and **MSE**: median and quartiles over
  the episodes where they are defined (RT, settling time and MSE only exist for episodes
  that settled; ``not_settled`` counts those that did not settle below 1 px);
* **visibility violations**: number of episodes in which a feature left the output
  bounds (violation > 0 px) and the largest violation (px);
* **stalled**: number of episodes that stalled (:mod:`ibvs_sim.experiment.stall`);
* **success vs initial error**: success rate in equal-width bins of the initial mean
  pixel error, the bins shared by every controller.

Figures (PNG): ``success_rate.png``, ``rt_itae.png``, ``visibility.png``,
``success_vs_initial_error.png``; with a grid also ``grid_settle_s.png``,
``grid_rt_s.png`` and ``grid_mse.png``: the median per controller and cell, as lines over
a one-field grid, as heatmaps over the first two fields otherwise (pooled over any
further fields), cells with unsettled episodes marked.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ibvs_sim.core.extras import require_extra
from ibvs_sim.sweep.table import grid_columns

pa = require_extra("pyarrow", "sweep")

_STYLES = ("o-", "s--", "^-.", "D:")
FIGURES = ("success_rate.png", "rt_itae.png", "visibility.png", "success_vs_initial_error.png")
#: Metrics of the grid figures (``grid_<metric>.png``) and their axis labels.
GRID_METRICS = (("settle_s", "settling time < 1 px (s)"), ("rt_s", "RT (s)"), ("mse", "MSE (px^2)"))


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


def short_names(params: list[str]) -> dict[str, str]:
    """Label of each grid field: its last dotted part, or the whole path where two share it."""
    last = [p.rsplit(".", 1)[-1] for p in params]
    return {p: (s if last.count(s) == 1 else p) for p, s in zip(params, last, strict=True)}


def groups(table: pa.Table) -> dict[str, list[dict[str, Any]]]:
    """Rows per group (controller, then grid cell), labelled, in table order."""
    params = grid_columns(table)
    short = short_names(params)
    out: dict[str, list[dict[str, Any]]] = {}
    for r in table.to_pylist():
        label = " ".join([r["controller"], *(f"{short[p]}={r[p]}" for p in params)])
        out.setdefault(label, []).append(r)
    return out


def summarize(table: pa.Table, n_bins: int = 4) -> dict[str, dict[str, Any]]:
    """Statistics per group (see the module docstring), groups in table order."""
    edges = error_bins(table, n_bins)
    params = grid_columns(table)
    out: dict[str, dict[str, Any]] = {}
    for c, rows in groups(table).items():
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
        settle = _values(ok, "settle_s")
        out[c] = {
            "controller": rows[0]["controller"],
            "params": {p: rows[0][p] for p in params},
            "episodes": len(rows),
            "errors": len(rows) - len(ok),
            "success_rate": sum(map(_success, rows)) / len(rows),
            "rt_s": _quartiles(_values(ok, "rt_s")),
            "settle_s": _quartiles(settle),
            "not_settled": len(ok) - int(settle.size),
            "itae": _quartiles(_values(ok, "itae")),
            "mse": _quartiles(_values(ok, "mse")),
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
    w = max([10, *(len(c) for c in summary)])
    head = (
        f"{'controller':<{w}} {'episodes':>8} {'errors':>6} {'success':>7} "
        f"{'RT s median [IQR]':>22} {'<1px s median [IQR]':>22} {'ITAE median [IQR]':>26} "
        f"{'MSE median [IQR]':>22} {'viol.':>5} {'max viol px':>11} {'stalled':>7}"
    )
    lines = [head, "-" * len(head)]
    for c, s in summary.items():
        mv = s["max_visibility_violation_px"]
        lines.append(
            f"{c:<{w}} {s['episodes']:>8} {s['errors']:>6} {100 * s['success_rate']:>6.1f}% "
            f"{_q(s['rt_s'], 2):>22} {_q(s['settle_s'], 2):>22} {_q(s['itae'], 1):>26} "
            f"{_q(s['mse'], 2):>22} {s['visibility_violations']:>5} "
            f"{'-' if mv is None else f'{mv:.1f}':>11} {s['stalled']:>7}"
        )
    if summary:
        first = next(iter(summary.values()))["success_vs_initial_error"]
        cols = [f"{b['lo']:.0f}-{b['hi']:.0f}" for b in first]
        lines += [
            "",
            "success rate by initial error (px):",
            f"{'controller':<{w}} " + " ".join(f"{c:>11}" for c in cols),
        ]
        for c, s in summary.items():
            cells = [
                "-" if b["success"] is None else f"{100 * b['success']:.0f}% ({b['n']})"
                for b in s["success_vs_initial_error"]
            ]
            lines.append(f"{c:<{w}} " + " ".join(f"{x:>11}" for x in cells))
    lines.append(
        "success: converged (final error < 1 px); RT/<1px/ITAE/MSE over the episodes where "
        "defined; viol.: episodes with a feature beyond the output bounds."
    )
    return "\n".join(lines)


def save_summary_figures(table: pa.Table, folder: Path, n_bins: int = 4) -> list[Path]:
    """Write the summary figures (see :data:`FIGURES`) into ``folder``; return their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    summary = summarize(table, n_bins)
    names = list(summary)
    by = {c: [r for r in g if r["error"] is None] for c, g in groups(table).items()}
    x = np.arange(len(names))
    paths = []
    # many groups (a grid): wider figures, labels turned, room below for them
    wide = len(names) > 4
    w = max(1.0, 0.3 * len(names) / 4) if wide else 1.0
    h = 3.5 + (0.09 * max(len(c) for c in names) if wide else 0.0)

    fig, ax = plt.subplots(figsize=(5 * w, h))
    ax.bar(x, [100 * summary[c]["success_rate"] for c in names], color="tab:blue")
    ax.set_xticks(x, names, rotation=90 if wide else 0)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate (%)")
    ax.set_title("converged episodes per controller")
    paths.append(_save(fig, folder / FIGURES[0]))

    fig, axes = plt.subplots(1, 2, figsize=(9 * w, h))
    for ax, key, label in zip(axes, ("rt_s", "itae"), ("RT (s)", "ITAE (px s^2)"), strict=True):
        data = [_values(by[c], key) for c in names]
        _dist(ax, data, names)
        ax.set_ylabel(label)
        ax.set_title(f"{label.split()[0]} distribution")
    paths.append(_save(fig, folder / FIGURES[1]))

    fig, ax = plt.subplots(figsize=(5 * w, h))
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

    ncol = -(-len(names) // 16)
    fig, ax = plt.subplots(figsize=(6 + (3.2 * ncol if wide else 0), 3.5 + (1.0 if wide else 0)))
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
    if wide:
        ax.legend(fontsize=6, ncol=ncol, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend()
    paths.append(_save(fig, folder / FIGURES[3]))
    if grid_columns(table):
        paths += save_grid_figures(table, folder)
    return paths


def _sorted_values(rows: list[dict[str, Any]], p: str) -> list[Any]:
    vals = list(dict.fromkeys(r[p] for r in rows))
    try:
        return sorted(vals)
    except TypeError:
        return vals


def _cell(rows: list[dict[str, Any]], key: str) -> tuple[float, int, int]:
    """Median of a metric over the rows where defined, rows where undefined, all rows."""
    ok = [r for r in rows if r["error"] is None]
    v = _values(ok, key)
    med = float(np.median(v)) if v.size else float("nan")
    return med, len(rows) - int(v.size), len(rows)


def figure_axes(rows: list[dict[str, Any]], params: list[str]) -> dict[str, list[str]]:
    """Grid columns that vary independently, each with the columns that move with it.

    A column that is a one-to-one function of an earlier one (a zipped grid key such as
    ``"controller.alpha_high, controller.alpha_max"``) is not a figure axis of its own.
    """
    out: dict[str, list[str]] = {}
    for p in params:
        n_p = len({r[p] for r in rows})
        for q in out:
            if len({(r[q], r[p]) for r in rows}) == n_p == len({r[q] for r in rows}):
                out[q].append(p)
                break
        else:
            out[p] = []
    return out


def save_grid_figures(table: pa.Table, folder: Path) -> list[Path]:
    """The ``grid_<metric>.png`` figures of a grid sweep (see the module docstring)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows = table.to_pylist()
    all_params = grid_columns(table)
    short = short_names(all_params)
    moving = figure_axes(rows, all_params)
    params = list(moving)
    names = {p: short[p] + "".join(f" (= {short[q]})" for q in moving[p]) for p in params}
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    xs = _sorted_values(rows, params[0])
    ys = _sorted_values(rows, params[1]) if len(params) > 1 else []
    pooled = params[2:]
    paths = []
    for key, label in GRID_METRICS:
        if len(params) == 1:
            fig, ax = plt.subplots(figsize=(6, 3.8))
            for k, c in enumerate(ctrls):
                cells = [
                    _cell([r for r in rows if r["controller"] == c and r[params[0]] == x], key)
                    for x in xs
                ]
                (line,) = ax.plot(
                    range(len(xs)), [m for m, _, _ in cells], _STYLES[k % len(_STYLES)], label=c
                )
                for i, (m, bad, n) in enumerate(cells):
                    if bad and np.isfinite(m):
                        ax.annotate(f"{bad}/{n} x", (i, m), fontsize=7, color=line.get_color())
            ax.set_xticks(range(len(xs)), [str(x) for x in xs])
            ax.set_xlabel(names[params[0]])
            ax.set_ylabel(f"median {label}")
            ax.set_title(f"{key} per grid value (k/n x: episodes where undefined)")
            ax.legend()
            paths.append(_save(fig, folder / f"grid_{key}.png"))
            continue
        grids = {}
        for c in ctrls:
            a = np.full((len(ys), len(xs), 3), np.nan)
            for i, y in enumerate(ys):
                for j, x in enumerate(xs):
                    sel = [
                        r
                        for r in rows
                        if r["controller"] == c and r[params[0]] == x and r[params[1]] == y
                    ]
                    a[i, j] = _cell(sel, key) if sel else (np.nan, 0, 0)
            grids[c] = a
        med = np.concatenate([g[..., 0].ravel() for g in grids.values()])
        fin = med[np.isfinite(med)]
        vmin, vmax = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)
        fig, axes = plt.subplots(
            1,
            len(ctrls),
            figsize=(3.6 * len(ctrls) + 1.2, 3.8),
            squeeze=False,
            layout="constrained",
        )
        im = None
        for ax, c in zip(axes[0], ctrls, strict=True):
            g = grids[c]
            im = ax.imshow(g[..., 0], origin="lower", cmap="viridis", vmin=vmin, vmax=vmax)
            for i in range(len(ys)):
                for j in range(len(xs)):
                    m, bad, n = g[i, j]
                    txt = "none" if not np.isfinite(m) else f"{m:.2f}"
                    if bad:
                        txt += f"\n{int(bad)}/{int(n)} x"
                    dark = not np.isfinite(m) or m < (vmin + vmax) / 2
                    ax.text(
                        j, i, txt, ha="center", va="center", fontsize=7, color="w" if dark else "k"
                    )
            ax.set_xticks(range(len(xs)), [str(x) for x in xs])
            ax.set_yticks(range(len(ys)), [str(y) for y in ys])
            ax.set_xlabel(names[params[0]])
            ax.set_ylabel(names[params[1]])
            ax.set_title(c)
        if im is not None:
            fig.colorbar(im, ax=list(axes[0]), label=f"median {label}", shrink=0.85)
        note = f", pooled over {', '.join(pooled)}" if pooled else ""
        fig.suptitle(f"{key}: median per cell (k/n x: episodes where undefined){note}", fontsize=9)
        fig.savefig(folder / f"grid_{key}.png", dpi=110)
        plt.close(fig)
        paths.append(folder / f"grid_{key}.png")
    return paths


def _dist(ax: plt.Axes, data: list[np.ndarray], names: list[str]) -> None:
    """Box plot with every episode drawn on top (few episodes are common)."""
    keep = [i for i, d in enumerate(data) if d.size]
    if keep:
        ax.boxplot([data[i] for i in keep], positions=keep, widths=0.5, showfliers=False)
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        ax.plot(i + rng.uniform(-0.12, 0.12, d.size), d, ".", color="tab:blue", alpha=0.6)
    ax.set_xticks(range(len(names)), names, rotation=90 if len(names) > 4 else 0)
    ax.set_xlim(-0.6, len(names) - 0.4)


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


__all__ = [
    "FIGURES",
    "GRID_METRICS",
    "error_bins",
    "figure_axes",
    "format_summary",
    "groups",
    "save_grid_figures",
    "save_summary_figures",
    "short_names",
    "summarize",
]
