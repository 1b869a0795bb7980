"""Figures of a run (PNG, matplotlib, no display needed).

* ``image_plane.png``: feature trajectories in the image with the output bounds, start
  (x) and goal (o) markers, all in the legend (cf. the paper's Figs. 5 and 9);
* ``feature_errors.png``: per-coordinate errors over time (Figs. 6 and 10);
* ``velocities.png``: commanded (thin) and measured (wide, translucent) linear and angular
  camera velocities, with their bounds (Figs. 7-8 and 11-12);
* ``alpha.png``: the input weight alpha and the fuzzy inputs S (px) and M (px/s) over
  time, with a caption defining S and M (only for controllers with an input weight);
* ``alpha_surface.png``: the fuzzy weight alpha(S, M) as a surface (Fig. 3d).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.utils.figures import save_figures

_COLORS = ("tab:red", "tab:green", "tab:blue", "tab:orange")


#: Markers of :func:`plot_image_plane`: each feature's start and its desired position.
START_MARKER = {"marker": "x", "ls": "none", "ms": 8}
GOAL_MARKER = {"marker": "o", "ls": "none", "ms": 9, "mfc": "none"}


def plot_image_plane(tr: Trajectory, ax: plt.Axes | None = None) -> plt.Figure:
    """Feature trajectories in the image plane (px) with the output bounds, each feature's
    start (x) and goal (o); the legend names the features, the bounds and both markers."""
    fig = ax.figure if ax is not None else plt.figure(figsize=(7.6, 4.8))
    ax = ax or fig.add_subplot()
    m = tr.meta
    W, H = 640, 480
    ax.add_patch(plt.Rectangle((0, 0), W, H, fill=False, color="0.6", lw=1))
    ax.add_patch(
        plt.Rectangle(
            (m["u_min_px"], m["v_min_px"]),
            m["u_max_px"] - m["u_min_px"],
            m["v_max_px"] - m["v_min_px"],
            fill=False,
            ls="--",
            color="k",
            lw=1,
            label="output bounds",
        )
    )
    f = tr.features_true
    for i in range(4):
        ax.plot(f[:, i, 0], f[:, i, 1], color=_COLORS[i], lw=1.2, label=f"p{i + 1}")
        ax.plot(f[0, i, 0], f[0, i, 1], color=_COLORS[i], **START_MARKER)
        ax.plot(tr.desired[i, 0], tr.desired[i, 1], color=_COLORS[i], **GOAL_MARKER)
    # the markers' legend entries, in grey: their colour is the feature's
    ax.plot([], [], color="0.3", label="start (t = 0)", **START_MARKER)
    ax.plot([], [], color="0.3", label="goal (desired)", **GOAL_MARKER)
    ax.set_xlim(-10, W + 10)
    ax.set_ylim(H + 10, -10)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(f"{m['scenario']} / {m['controller']}: image plane")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, borderaxespad=0)
    if ax is fig.axes[0] and len(fig.axes) == 1:
        fig.tight_layout()
    return fig


def plot_errors(tr: Trajectory) -> plt.Figure:
    """Per-coordinate feature errors (px) over time."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    e = (tr.features_true - tr.desired[None]).reshape(len(tr.t), 8)
    for j in range(8):
        ax.plot(
            tr.t,
            e[:, j],
            color=_COLORS[j // 2],
            ls="-" if j % 2 == 0 else "--",
            lw=1,
            label=f"{'uv'[j % 2]}{j // 2 + 1}",
        )
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("error (px)")
    ax.set_title(f"{tr.meta['scenario']} / {tr.meta['controller']}: feature errors")
    ax.legend(ncol=4, fontsize=7)
    fig.tight_layout()
    return fig


def has_alpha(tr: Trajectory) -> bool:
    """Whether the run's controller has an input weight (alpha is finite somewhere)."""
    return bool(np.any(np.isfinite(np.asarray(tr.alpha, dtype=float))))


#: Line styles of :func:`plot_velocities` (the legend names them).
COMMANDED_STYLE = {"lw": 1.0, "ls": "-", "alpha": 1.0, "zorder": 3}
MEASURED_STYLE = {"lw": 3.5, "ls": "-", "alpha": 0.35, "zorder": 2}


def plot_velocities(tr: Trajectory) -> plt.Figure:
    """Commanded and measured camera velocities with their bounds.

    The commanded twist is a thin line on top, the measured one (from the simulated camera
    poses) a wide translucent band under it, so both stay visible where they coincide;
    the legend names the components (colours) and the two kinds (line styles).
    """
    from matplotlib.lines import Line2D

    fig, axs = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    names = (("vx", "vy", "vz"), ("wx", "wy", "wz"))
    bounds = (tr.meta["v_max"], tr.meta["w_max"])
    units = ("linear (m/s)", "angular (rad/s)")
    for r in range(2):
        for c in range(3):
            j = 3 * r + c
            axs[r].plot(
                tr.t,
                tr.twist_measured[:, j],
                color=_COLORS[c],
                **MEASURED_STYLE,
                label=f"{names[r][c]} measured",
            )
            axs[r].plot(
                tr.t,
                tr.twist_cmd[:, j],
                color=_COLORS[c],
                **COMMANDED_STYLE,
                label=f"{names[r][c]} commanded",
            )
        for b in (-bounds[r], bounds[r]):
            axs[r].axhline(b, color="k", ls="--", lw=0.7)
        axs[r].set_ylabel(units[r])
        handles = [Line2D([], [], color=_COLORS[c], lw=2) for c in range(3)]
        handles += [
            Line2D([], [], color="0.2", **COMMANDED_STYLE),
            Line2D([], [], color="0.2", **MEASURED_STYLE),
            Line2D([], [], color="k", ls="--", lw=0.7),
        ]
        labels = [*names[r], "commanded", "measured (camera poses)", "bound"]
        axs[r].legend(handles, labels, ncol=3, fontsize=7, loc="upper right")
    axs[0].set_title(f"{tr.meta['scenario']} / {tr.meta['controller']}: camera velocity")
    axs[1].set_xlabel("t (s)")
    fig.tight_layout()
    return fig


#: Axis labels of :func:`plot_alpha` and the caption under it.
ALPHA_LABELS = ("alpha\n(input weight)", "S (px)\nerror level", "M (px/s)\nits rate")
ALPHA_CAPTION = (
    "S: error level of the free response (the prediction with u(k-1) held): the summed\n"
    "|s* - y| of the 8 feature coordinates, averaged over the Np horizon steps (Eq. 22).\n"
    "M = |S(k) - S(k-1)| / Ts. FAMPC's fuzzy rules (Table 1) map S and M, normalized by\n"
    "the largest S so far, to alpha; MPC-L and MPC-H keep alpha fixed."
)


def plot_alpha(tr: Trajectory) -> plt.Figure:
    """Input weight alpha with the fuzzy inputs S (px) and M (px/s) over time.

    S and M are drawn on log scales (the fuzzy sets act at a few tenths of a percent of
    the largest S); a caption under the panels defines them.
    """
    fig, axs = plt.subplots(3, 1, figsize=(7, 6.2), sharex=True)
    for ax, y, lab in zip(axs, (tr.alpha, tr.S, tr.M), ALPHA_LABELS, strict=True):
        ax.plot(tr.t, y, lw=1)
        ax.set_ylabel(lab, fontsize=9)
    for ax in axs[1:]:
        ax.set_yscale("log", nonpositive="mask")
    axs[0].set_title(
        f"{tr.meta['scenario']} / {tr.meta['controller']}: input weight and fuzzy inputs"
    )
    axs[-1].set_xlabel("t (s)")
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    fig.text(0.02, 0.01, ALPHA_CAPTION, fontsize=7.5, va="bottom", ha="left")
    return fig


def plot_alpha_surface(alpha_fn, s_max: float = 1.0, m_max: float = 1.0, n: int = 41) -> plt.Figure:
    """Surface of ``alpha_fn(S, M)`` over the normalized inputs (Fig. 3d analogue)."""
    S, M = np.meshgrid(np.linspace(0, s_max, n), np.linspace(0, m_max, n))
    A = np.vectorize(alpha_fn)(S, M)
    fig = plt.figure(figsize=(6, 4.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(S, M, A, cmap="viridis", linewidth=0)
    ax.set_xlabel("S (normalized)")
    ax.set_ylabel("M (normalized)")
    ax.set_zlabel("alpha")
    ax.set_title("Fuzzy input weight alpha(S, M)")
    return fig


def save_run_plots(tr: Trajectory, out_dir: str | Path, alpha_fn=None) -> list[Path]:
    """Write every figure of a run into ``out_dir``; returns the paths."""
    figs = {
        "image_plane.png": plot_image_plane(tr),
        "feature_errors.png": plot_errors(tr),
        "velocities.png": plot_velocities(tr),
    }
    if has_alpha(tr):  # the classic law has no input weight: no empty figure
        figs["alpha.png"] = plot_alpha(tr)
    if alpha_fn is not None:
        figs["alpha_surface.png"] = plot_alpha_surface(alpha_fn)
    return save_figures(figs, out_dir)
