"""Figures of a moving-target run (the analogue of the paper's Fig. 13): the error over the
tracking window and its histogram."""

from __future__ import annotations

from pathlib import Path

from ibvs_sim.experiment.metrics import mean_pixel_error
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.utils.figures import save_figures


def plot_tracking(tr: Trajectory, start_s: float, bins: int = 30):  # -> plt.Figure
    """Fig. 13 analogue: (a) target and camera positions in the world, (b) error histogram.

    Panel (a) draws the tag's centre and the camera's optical centre in 3D (world frame,
    m); panel (b) the histogram of the mean pixel error over the tracking window.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    tag = tr.T_world_tag[:, :3, 3]
    cam = tr.T_world_cam[:, :3, 3]
    ax.plot(*tag.T, color="tab:red", label="target")
    ax.plot(*cam.T, color="tab:blue", label="camera")
    ax.scatter(*tag[0], color="tab:red", marker="x")
    ax.scatter(*cam[0], color="tab:blue", marker="x")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("(a) target and camera trajectories")
    ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    e = mean_pixel_error(tr.features_true, tr.desired)[tr.t >= start_s - 1e-9]
    ax2.hist(e, bins=bins, color="tab:blue", alpha=0.8)
    ax2.set_xlabel("mean pixel error (px)")
    ax2.set_ylabel("samples")
    ax2.set_title(f"(b) error from t = {start_s:g} s ({tr.meta['controller']})")
    fig.tight_layout()
    return fig


def plot_tracking_errors(tr: Trajectory, start_s: float):  # -> plt.Figure
    """Mean pixel error over time, with the start of the tracking window."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(tr.t, mean_pixel_error(tr.features_true, tr.desired), lw=1)
    ax.axvline(start_s, color="k", ls="--", lw=0.8, label="tracking window")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("mean pixel error (px)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def save_tracking_plots(tr: Trajectory, start_s: float, out_dir: str | Path) -> list[Path]:
    """Write ``tracking.png`` (Fig. 13 analogue) and ``tracking_error.png`` into ``out_dir``."""
    figs = {
        "tracking.png": plot_tracking(tr, start_s),
        "tracking_error.png": plot_tracking_errors(tr, start_s),
    }
    return save_figures(figs, out_dir, dpi=120)


__all__ = ["plot_tracking", "plot_tracking_errors", "save_tracking_plots"]
