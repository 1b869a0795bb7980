"""Paired-difference heatmaps of a two-field grid sweep (docs/experiments.md, "Parameter study").

Reads ``DIR/results.parquet`` of a sweep whose grid has two axes (e.g. ``ibvs-sim sweep
alpha_noise --out DIR``) and draws, per comparison ``OTHER-REF:METRIC``, the mean paired
difference ``other - reference`` in every cell (same initial poses and noise seeds), with
its 95 % t half-width, ``*`` where the paired t-test gives p < 0.05, and the episodes
where the metric is undefined (did not settle). Prints the same numbers as a table.

Usage:
    python tools/study_figures.py DIR [--out docs/img/alpha_noise_paired.png]
        [--compare mpc-h-fampc:settle_s fampc-mpc-l:settle_s fampc-mpc-l:mse]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow.parquet as pq

from ibvs_sim.sweep.paired import paired_cells
from ibvs_sim.sweep.summary import figure_axes, short_names
from ibvs_sim.sweep.table import grid_columns

DEFAULT = ("mpc-h-fampc:settle_s", "mpc-l-fampc:settle_s", "mpc-l-fampc:mse")
UNITS = {"settle_s": "s", "rt_s": "s", "mse": "px^2", "itae": "px s^2"}


def _split(spec: str, controllers: list[str]) -> tuple[str, str, str]:
    pair, metric = spec.rsplit(":", 1)
    for c in controllers:
        if pair.startswith(c + "-") and pair[len(c) + 1 :] in controllers:
            return c, pair[len(c) + 1 :], metric
    raise SystemExit(f"study_figures: cannot read {spec!r} as OTHER-REF:METRIC of {controllers}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path, help="sweep output folder (with results.parquet)")
    p.add_argument("--out", type=Path, default=Path("docs/img/alpha_noise_paired.png"))
    p.add_argument("--compare", nargs="+", default=list(DEFAULT), metavar="OTHER-REF:METRIC")
    args = p.parse_args()
    table = pq.read_table(args.folder / "results.parquet")
    rows = table.to_pylist()
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    axes_ = figure_axes(rows, grid_columns(table))
    if len(axes_) != 2:
        raise SystemExit(f"study_figures: the grid has {len(axes_)} independent axes, not 2")
    xk, yk = axes_
    short = short_names(grid_columns(table))
    xs = sorted({r[xk] for r in rows})
    ys = sorted({r[yk] for r in rows})
    comps = [_split(c, controllers) for c in args.compare]
    fig, axs = plt.subplots(1, len(comps), figsize=(4.3 * len(comps), 3.9), squeeze=False)
    print(f"{'comparison':<24} {xk:>22} {yk:>22} {'mean diff ± ci95':>18} {'n':>3} "
          f"{'undef (ref/other)':>17} {'p t':>8} {'p W':>8}")  # fmt: skip
    for ax, (other, ref, metric) in zip(axs[0], comps, strict=True):
        cells = paired_cells(table, ref, other, metric)
        grid = np.full((len(ys), len(xs)), np.nan)
        text = [["" for _ in xs] for _ in ys]
        for c in cells:
            i, j = ys.index(c["params"][yk]), xs.index(c["params"][xk])
            d, h, pt = c["mean_diff"], c["ci95"], c["p_ttest"]
            if d is not None:
                grid[i, j] = d
                star = "*" if pt is not None and pt < 0.05 else ""
                text[i][j] = f"{d:+.2f}{star}" + ("" if h is None else f"\n±{h:.2f}")
            else:
                text[i][j] = "none"
            lost = c["undefined_reference"] + c["undefined_other"]
            if lost:
                text[i][j] += f"\n{c['undefined_reference']}/{c['undefined_other']} x"
            fmt = lambda v: "-" if v is None else f"{v:.2g}"  # noqa: E731
            mean = "-" if d is None else f"{d:+.3f}" + ("" if h is None else f" ± {h:.3f}")
            print(f"{other + '-' + ref + ':' + metric:<24} {c['params'][xk]!s:>22} "
                  f"{c['params'][yk]!s:>22} {mean:>18} {c['n']:>3} "
                  f"{str(c['undefined_reference']) + '/' + str(c['undefined_other']):>17} "
                  f"{fmt(pt):>8} {fmt(c['p_wilcoxon']):>8}")  # fmt: skip
        lim = float(np.nanmax(np.abs(grid))) if np.isfinite(grid).any() else 1.0
        im = ax.imshow(grid, origin="lower", cmap="RdBu_r", vmin=-lim, vmax=lim)
        for i in range(len(ys)):
            for j in range(len(xs)):
                dark = np.isfinite(grid[i, j]) and abs(grid[i, j]) > 0.6 * lim
                color = "w" if dark else "k"
                ax.text(j, i, text[i][j], ha="center", va="center", fontsize=7, color=color)
        ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        ax.set_yticks(range(len(ys)), [str(y) for y in ys])
        ax.set_xlabel(short[xk] + "".join(f" (= {short[q]})" for q in axes_[xk]))
        ax.set_ylabel(short[yk] + "".join(f" (= {short[q]})" for q in axes_[yk]))
        ax.set_title(f"{metric}: {other} - {ref} ({UNITS.get(metric, '')})", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(
        "mean paired difference per cell, ± 95 % t half-width; * p < 0.05 (paired t); "
        "k/m x: episodes that did not settle (ref/other)",
        fontsize=8,
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
