"""Tracking a moving target (Sec. 4.3): indices, the Fig. 13 analogue, ``ibvs-sim track``.

Indices of a run, computed from the exact projections of the tag corners:

* **tracking window**: the samples from ``start_s`` (by default the start of the
  target's motion, when the set-point transient of the scenario is over) to the end;
* **mean / median / p95 / max error** (px): statistics over the window of the mean pixel
  error ``e(t)`` of :mod:`ibvs_sim.metrics` (mean over the four points of the distance
  to the desired point);
* **in view**: every corner inside the image and every detection "ok" over the whole
  run (not only the window); **min image margin**: the smallest distance of any corner
  to the image border over the run (px);
* **visibility violation** (px): as in :mod:`ibvs_sim.metrics`, over the whole run.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ibvs_sim import cli_args
from ibvs_sim.errors import ConfigError
from ibvs_sim.metrics import mean_pixel_error, violation_px
from ibvs_sim.scenario import Scenario, load_scenario
from ibvs_sim.trajectory import Trajectory


@dataclass(frozen=True)
class TrackingMetrics:
    """Tracking indices of a run (see the module docstring; px unless named otherwise)."""

    window_start_s: float
    samples: int
    mean_error_px: float
    median_error_px: float
    p95_error_px: float
    max_error_px: float
    in_view: bool
    min_image_margin_px: float
    visibility_violation_px: float

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return asdict(self)


def tracking_window_start(scenario: Scenario) -> float:
    """Default start of the tracking window (s): the start of the target's motion."""
    m = scenario.target.motion
    return float(m.start_s) if m.moving else 0.0


def tracking_metrics(
    tr: Trajectory, start_s: float, image_size: tuple[int, int] = (640, 480)
) -> TrackingMetrics:
    """Tracking indices of a trajectory from ``start_s`` (s) on.

    Args:
        tr: The run.
        start_s: Start of the tracking window (s).
        image_size: Image width and height (px).
    """
    e = mean_pixel_error(tr.features_true, tr.desired)
    win = tr.t >= start_s - 1e-9
    ew = e[win]
    if ew.size == 0:
        raise ConfigError(f"no samples at or after start_s={start_s} s (run ends at {tr.t[-1]} s)")
    f = tr.features_true
    W, H = image_size
    # pixel centres run from 0 to W - 1: the image spans [-0.5, W - 0.5]
    margin = np.minimum.reduce(
        [f[..., 0] + 0.5, W - 0.5 - f[..., 0], f[..., 1] + 0.5, H - 0.5 - f[..., 1]]
    )
    min_margin = float(np.nanmin(margin)) if np.isfinite(margin).any() else float("nan")
    m = tr.meta
    return TrackingMetrics(
        window_start_s=float(start_s),
        samples=int(ew.size),
        mean_error_px=float(np.mean(ew)),
        median_error_px=float(np.median(ew)),
        p95_error_px=float(np.percentile(ew, 95)),
        max_error_px=float(np.max(ew)),
        in_view=bool(np.all(tr.detection_status == "ok") and min_margin > 0),
        min_image_margin_px=min_margin,
        visibility_violation_px=violation_px(
            f, (m["u_min_px"], m["u_max_px"]), (m["v_min_px"], m["v_max_px"])
        ),
    )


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
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fn in (("tracking.png", plot_tracking), ("tracking_error.png", plot_tracking_errors)):
        fig = fn(tr, start_s)
        p = out / name
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths


# command line ------------------------------------------------------------------------


def with_feedforward(scenario: Scenario, on: bool | str) -> Scenario:
    """The scenario with ``controller.feedforward`` set to ``on`` (True, False or "auto")."""
    import dataclasses

    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, feedforward=on)
    )


#: Rows of the ``--compare-feedforward`` table: (key of the result, label).
_COMPARE_ROWS = (
    ("mean_error_px", "mean error px"),
    ("median_error_px", "median error px"),
    ("p95_error_px", "p95 error px"),
    ("max_error_px", "max error px"),
    ("in_view", "in view"),
    ("min_image_margin_px", "min margin px"),
    ("final_error_px", "final error px"),
    ("speed_ratio_linear", "v / v_max"),
    ("speed_ratio_angular", "w / w_max"),
    ("accel_ratio_linear", "a / a_max"),
    ("accel_ratio_angular", "al / al_max"),
)


def _compare_entry(summary: dict[str, Any], tm: TrackingMetrics, scenario: Scenario) -> dict:
    """One column of the comparison: the run summary, its tracking and the bound ratios."""
    c = scenario.controller
    return {
        **summary,
        "tracking": tm.as_dict(),
        "speed_ratio_linear": summary["max_linear_speed"] / c.v_max,
        "speed_ratio_angular": summary["max_angular_speed"] / c.w_max,
        "accel_ratio_linear": summary["max_linear_accel"] / c.a_lin_max,
        "accel_ratio_angular": summary["max_angular_accel"] / c.a_ang_max,
    }


def format_feedforward_table(without: dict[str, Any], with_: dict[str, Any]) -> str:
    """Side-by-side text table of two :func:`_compare_entry` results."""

    def val(entry: dict[str, Any], key: str) -> str:
        v = entry["tracking"].get(key, entry.get(key))
        if isinstance(v, bool):
            return "yes" if v else "no"
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = [f"{'':<16} {'without':>10} {'with':>10}", "-" * 38]
    for key, label in _COMPARE_ROWS:
        lines.append(f"{label:<16} {val(without, key):>10} {val(with_, key):>10}")
    return "\n".join(lines)


def _cmd_compare_feedforward(args: argparse.Namespace, scenario: Scenario) -> int:
    from ibvs_sim.jobs import run_job

    start = tracking_window_start(scenario) if args.start is None else args.start
    size = (scenario.intrinsics.width, scenario.intrinsics.height)
    out: dict[str, Any] = {"scenario": scenario.name, "controller": args.controller}
    for label, on in (("without", False), ("with", True)):
        sc = with_feedforward(scenario, on)
        plots = Path(args.plots) / f"{label}_feedforward" if args.plots else None
        tr, summary = run_job(
            sc,
            args.controller,
            oracle=True if args.oracle else None,
            seed=args.seed,
            duration_s=args.duration,
            plots=plots,
        )
        tm = tracking_metrics(tr, start, size)
        if plots is not None:
            save_tracking_plots(tr, start, plots)
        out[label] = _compare_entry(summary, tm, sc)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{scenario.name} / {args.controller}: tracking from t = {start:g} s")
        print(format_feedforward_table(out["without"], out["with"]))
        if args.plots:
            print(f"plots: {args.plots}")
    return 0


def _cmd_track(args: argparse.Namespace) -> int:
    from ibvs_sim.jobs import run_job

    scenario = load_scenario(args.scenario)
    if args.compare_feedforward:
        return _cmd_compare_feedforward(args, scenario)
    tr, summary = run_job(
        scenario,
        args.controller,
        oracle=True if args.oracle else None,
        seed=args.seed,
        duration_s=args.duration,
        plots=Path(args.plots) if args.plots else None,
    )
    start = tracking_window_start(scenario) if args.start is None else args.start
    tm = tracking_metrics(tr, start, (scenario.intrinsics.width, scenario.intrinsics.height))
    if args.plots:
        save_tracking_plots(tr, start, args.plots)
    out = {**summary, "tracking": tm.as_dict()}
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in summary.items():
            print(f"{k:>24}: {v}")
        print(f"tracking from t = {start:g} s ({tm.samples} samples):")
        for k, v in tm.as_dict().items():
            if k not in ("window_start_s", "samples"):
                print(f"{k:>24}: {v}")
        if args.plots:
            print(f"{'plots':>24}: {args.plots}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``track`` to the ``ibvs-sim`` command line."""
    p = subparsers.add_parser(
        "track", help="track a moving target (default scenario: moving); Fig. 13"
    )
    p.add_argument(
        "scenario", nargs="?", default="moving", help="built-in name or TOML path (default: moving)"
    )
    p.add_argument(
        "--controller",
        type=cli_args.controller_name,
        default="fampc",
        help="fampc (default), mpc-l, mpc-h, ibvs or nmpc",
    )
    p.add_argument(
        "--oracle", action="store_true", help="exact projected features instead of rendering"
    )
    p.add_argument("--seed", type=cli_args.seed, default=None, help="sensor-noise seed")
    p.add_argument(
        "--duration", type=cli_args.positive_float, default=None, help="simulated seconds"
    )
    p.add_argument(
        "--start",
        type=cli_args.nonneg_float,
        default=None,
        help="start of the tracking window, s (default: when the target starts to move)",
    )
    p.add_argument(
        "--compare-feedforward",
        action="store_true",
        help="run without and with the target-motion feed-forward and print both side by side",
    )
    cli_args.add_json_and_plots(p, "write PNG figures into DIR")
    p.set_defaults(func=_cmd_track)


__all__ = [
    "TrackingMetrics",
    "format_feedforward_table",
    "plot_tracking",
    "register",
    "save_tracking_plots",
    "tracking_metrics",
    "tracking_window_start",
    "with_feedforward",
]
