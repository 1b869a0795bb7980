"""Figures that compare controllers on one scenario (``ibvs-sim compare --plots DIR``).

* ``compare_errors.png``: mean pixel error of the exact features vs time, log scale, one
  line per controller (cf. the paper's Figs. 6 and 10);
* ``compare_velocities.png``: the commanded camera twist of every controller, one panel per
  component (Figs. 7-8 and 11-12);
* ``compare_indices.png``: RT, settling below 1 px, ITAE and MSE per controller, above the
  paper's Table 5 for the same test (RT, ITAE, MSE; the paper reports no 1 px settling).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ibvs_sim.control.registry import BUILTIN_CONTROLLERS
from ibvs_sim.experiment.paper import TABLE5
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.utils.figures import save_figures

#: Display name and colour of each built-in controller (from the registry).
CONTROLLER_STYLE: dict[str, tuple[str, str]] = {
    name: (info.label, info.colour) for name, info in BUILTIN_CONTROLLERS.items()
}
#: Indices of the bar chart: (key in the ``compare --json`` object, title, unit).
INDICES = (
    ("rt_s", "RT (5 %)", "s"),
    ("settle_s", "settling below 1 px", "s"),
    ("itae", "ITAE (10 s)", "px s²"),
    ("mse", "MSE (5 s after RT)", "px²"),
)
_ERROR_FLOOR_PX = 1e-2


def _style(name: str) -> tuple[str, str]:
    return CONTROLLER_STYLE.get(name, (name, "0.4"))


def mean_error_px(tr: Trajectory) -> np.ndarray:
    """Mean over the four points of the exact pixel distance to the desired point (K,)."""
    return np.linalg.norm(tr.features_true - tr.desired[None], axis=2).mean(axis=1)


def plot_compare_errors(trs: Mapping[str, Trajectory], scenario: str) -> plt.Figure:
    """Mean pixel error vs time, log scale, every controller on one axis."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, tr in trs.items():
        label, color = _style(name)
        e = np.maximum(mean_error_px(tr), _ERROR_FLOOR_PX)
        ax.semilogy(tr.t, e, color=color, lw=1.4, label=label)
    ax.axhline(1.0, color="k", ls=":", lw=0.8, label="1 px")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("mean pixel error (px)")
    ax.set_title(f"{scenario}: mean pixel error of the exact features")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_compare_velocities(trs: Mapping[str, Trajectory], scenario: str) -> plt.Figure:
    """Commanded camera twist of every controller, one panel per component."""
    fig, axs = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    names = ("vx", "vy", "vz", "wx", "wy", "wz")
    for j, ax in enumerate(axs.flat):
        for name, tr in trs.items():
            label, color = _style(name)
            ax.plot(tr.t, tr.twist_cmd[:, j], color=color, lw=1.1, label=label)
        bound = next(iter(trs.values())).meta["v_max" if j < 3 else "w_max"]
        for b in (-bound, bound):
            ax.axhline(b, color="k", ls="--", lw=0.6)
        ax.set_title(names[j], fontsize=9)
        ax.set_ylabel("m/s" if j < 3 else "rad/s")
    for ax in axs[1]:
        ax.set_xlabel("t (s)")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle(f"{scenario}: commanded camera twist (dashed: bounds)")
    fig.tight_layout()
    return fig


def plot_compare_indices(results: Mapping[str, Mapping[str, Any]], scenario: str) -> plt.Figure:
    """Bars of RT, settling, ITAE and MSE per controller; the paper's Table 5 below them."""
    paper = TABLE5.get(scenario, {})
    rows = 2 if paper else 1
    fig, axs = plt.subplots(rows, len(INDICES), figsize=(12, 3.2 * rows), squeeze=False)
    names = list(results)
    x = np.arange(len(names))
    for col, (key, title, unit) in enumerate(INDICES):
        for row, (source, src_name) in enumerate(
            [(results, "this simulation"), (paper, "paper, Table 5 (real UR3)")][:rows]
        ):
            ax = axs[row, col]
            vals = [source.get(n, {}).get(key) for n in names]
            ok = [v is not None and np.isfinite(v) for v in vals]
            ax.set_title(f"{title}: {src_name}", fontsize=8)
            if not any(ok):
                ax.text(0.5, 0.5, "not reported", ha="center", transform=ax.transAxes)
                ax.set_axis_off()
                continue
            heights = [v if good else 0.0 for v, good in zip(vals, ok, strict=True)]
            colors = [_style(n)[1] for n in names]
            ax.bar(x, heights, color=colors, hatch=None if row == 0 else "//", edgecolor="k")
            for xi, v, good in zip(x, vals, ok, strict=True):
                ax.annotate(
                    f"{v:.3g}" if good else "-",
                    (xi, v if good else 0.0),
                    ha="center",
                    va="bottom",
                    fontsize=7,
                    xytext=(0, 2),
                    textcoords="offset points",
                )
            ax.set_xticks(x, [_style(n)[0] for n in names], fontsize=7, rotation=20)
            ax.set_ylabel(unit)
            ax.margins(y=0.15)
    fig.suptitle(f"{scenario}: performance indices (the paper's absolute values come from a robot)")
    fig.tight_layout()
    return fig


def save_compare_plots(
    trs: Mapping[str, Trajectory],
    results: Mapping[str, Mapping[str, Any]],
    scenario: str,
    out_dir: str | Path,
) -> list[Path]:
    """Write the comparison figures into ``out_dir``; returns their paths."""
    figs = {
        "compare_errors.png": plot_compare_errors(trs, scenario),
        "compare_velocities.png": plot_compare_velocities(trs, scenario),
        "compare_indices.png": plot_compare_indices(results, scenario),
    }
    return save_figures(figs, out_dir)


__all__ = [
    "CONTROLLER_STYLE",
    "INDICES",
    "mean_error_px",
    "plot_compare_errors",
    "plot_compare_indices",
    "plot_compare_velocities",
    "save_compare_plots",
]
