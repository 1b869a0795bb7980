"""Tracking a moving target (Sec. 4.3): indices, the Fig. 13 analogue, ``ibvs-sim track``.

Indices of a run, computed from the exact projections of the tag corners:

* **tracking window**: the samples from ``start_s`` (by default the start of the
  target's motion, when the set-point transient of the scenario is over) to the end;
* **mean / median / p95 / max error** (px): statistics over the window of the mean pixel
  error ``e(t)`` of :mod:`ibvs_sim.experiment.metrics` (mean over the four points of the distance
  to the desired point);
* **in view**: every corner inside the image and every delivered frame's detection "ok"
  over the whole run (not only the window; a frame the sensor dropped does not count);
  **min image margin**: the smallest distance of any corner to the image border over the
  run (px);
* **visibility violation** (px): as in :mod:`ibvs_sim.experiment.metrics`, over the whole run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.metrics import mean_pixel_error, violation_px
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.trajectory import Trajectory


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


def checked_window_start(
    scenario: Scenario,
    start_s: float | None = None,
    duration_s: float | None = None,
    *,
    start_option: bool = True,
) -> float:
    """The tracking window's start (s; ``start_s``, or :func:`tracking_window_start`),
    checked before a run of ``duration_s`` (s; None: the scenario's) has a sample in it
    (``start_option``: the command has ``--start``, which the message then offers).

    Raises:
        ConfigError: The run's last sample comes before the window starts (one line that
            names the scenario and the duration that would do).
    """
    start = tracking_window_start(scenario) if start_s is None else float(start_s)
    Ts = scenario.controller.Ts
    duration = scenario.duration_s if duration_s is None else float(duration_s)
    last = duration - Ts  # the time of the run's last sample
    if start > last + 1e-9:
        raise ConfigError(
            f"{scenario.name}: the tracking window starts at {start:g} s but the run's last "
            f"sample is at {last:g} s: give a --duration over {start + Ts:g} s"
            + (" or an earlier --start" if start_option else "")
        )
    return start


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
        # a frame the sensor dropped says nothing about where the tag was
        in_view=bool(np.isin(tr.detection_status, ("ok", "dropped")).all() and min_margin > 0),
        min_image_margin_px=min_margin,
        visibility_violation_px=violation_px(
            f, (m["u_min_px"], m["u_max_px"]), (m["v_min_px"], m["v_max_px"])
        ),
    )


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


def compare_entry(summary: dict[str, Any], tm: TrackingMetrics, scenario: Scenario) -> dict:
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
    """Side-by-side text table of two :func:`compare_entry` results."""

    def val(entry: dict[str, Any], key: str) -> str:
        v = entry["tracking"].get(key, entry.get(key))
        if isinstance(v, bool):
            return "yes" if v else "no"
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = [f"{'':<16} {'without':>10} {'with':>10}", "-" * 38]
    for key, label in _COMPARE_ROWS:
        lines.append(f"{label:<16} {val(without, key):>10} {val(with_, key):>10}")
    return "\n".join(lines)


__all__ = [
    "TrackingMetrics",
    "compare_entry",
    "format_feedforward_table",
    "tracking_metrics",
    "tracking_window_start",
    "with_feedforward",
]
