"""Figures of ``ibvs-sim bench`` (the analogue of the paper's Fig. 14), PNG via matplotlib.

* ``solve_times.png``: time of every solve over the sequence, FAMPC and NMPC (log scale);
* ``solve_time_hist.png``: histograms of the solve times (log-spaced bins).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ibvs_sim.bench.controllers import BenchResult
from ibvs_sim.control.registry import controller_style
from ibvs_sim.utils.figures import save_figures


def _color(name: str) -> str:
    return controller_style(name)[1]


def _label(name: str) -> str:
    return controller_style(name)[0]


def plot_solve_times(res: BenchResult) -> plt.Figure:
    """Time per solve (ms) over the sequence of problems."""
    fig, ax = plt.subplots(figsize=(7.5, 3.5))
    k = np.arange(res.n)
    for name in res.names:
        ms = res.times_ms[name]
        ax.plot(
            k, ms, lw=0.6, color=_color(name), label=f"{_label(name)} (mean {ms.mean():.2f} ms)"
        )
    ax.set_yscale("log")
    ax.set_xlabel("solve")
    ax.set_ylabel("time per solve (ms)")
    ax.set_title(f"{res.states.scenario}: {res.n} solves per controller")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_solve_time_hist(res: BenchResult, bins: int = 60) -> plt.Figure:
    """Histograms of the solve times (ms), log-spaced bins."""
    fig, ax = plt.subplots(figsize=(6.4, 3.5))
    all_ms = np.concatenate([res.times_ms[n] for n in res.names])
    lo, hi = max(all_ms.min(), 1e-4), all_ms.max()
    edges = np.geomspace(lo, hi * 1.0001, bins + 1)
    for name in res.names:
        ax.hist(res.times_ms[name], bins=edges, color=_color(name), alpha=0.6, label=_label(name))
    ax.set_xscale("log")
    ax.set_xlabel("time per solve (ms)")
    ax.set_ylabel("solves")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def save_bench_plots(res: BenchResult, out_dir: str | Path) -> list[Path]:
    """Write both figures into ``out_dir`` (created); returns the paths."""
    figs = {
        "solve_times.png": plot_solve_times(res),
        "solve_time_hist.png": plot_solve_time_hist(res),
    }
    return save_figures(figs, out_dir, dpi=120)


__all__ = ["plot_solve_time_hist", "plot_solve_times", "save_bench_plots"]
