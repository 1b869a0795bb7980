"""The jobs behind the command line: run one episode, compare controllers."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ibvs_sim.experiment.metrics import MetricSettings
from ibvs_sim.experiment.paper import TABLE5
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.summary import joints, run_summary, windows_cut
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.utils.progress import ProgressBar

if TYPE_CHECKING:
    from ibvs_sim.record.recording import Recording
    from ibvs_sim.video.writer import VideoComposer


def run_job(
    scenario: Scenario,
    controller: str,
    *,
    oracle: bool | None,
    seed: int | None,
    duration_s: float | None,
    plots: Path | None = None,
    progress: bool | None = None,
    recording: Recording | None = None,
    video: VideoComposer | None = None,
) -> tuple[Trajectory, dict[str, Any]]:
    """Run one episode (with a progress bar on a terminal) and optionally write figures.

    With a ``recording`` (:class:`ibvs_sim.record.recording.Recording`) every step goes into it;
    with a ``video`` (:class:`ibvs_sim.video.writer.VideoComposer`) every step becomes a frame.
    """
    from ibvs_sim.experiment.runner import ServoLoop, run_scenario

    bar = ProgressBar(f"{scenario.name}/{controller}", enabled=progress)
    try:
        if recording is None and video is None:
            tr = run_scenario(
                scenario, controller, oracle=oracle, seed=seed, duration_s=duration_s, progress=bar
            )
        else:
            with ServoLoop(scenario, controller, oracle=oracle, seed=seed) as loop:
                tr = _run_loop(loop, duration_s, bar, recording, video)
    finally:
        bar.close()
    if plots is not None:
        from ibvs_sim.control.fuzzy import FuzzyAlphaTable
        from ibvs_sim.control.resolve import has_alpha_surface
        from ibvs_sim.plots.episode import save_run_plots

        table = FuzzyAlphaTable.from_config(scenario.controller)
        save_run_plots(tr, plots, alpha_fn=table if has_alpha_surface(controller) else None)
    return tr, run_summary(tr)


def _run_loop(
    loop: Any,
    duration_s: float | None,
    bar: ProgressBar,
    recording: Recording | None,
    video: VideoComposer | None,
) -> Trajectory:
    """Run a built loop, recorded and/or filmed (the video wraps the source first)."""
    from contextlib import nullcontext

    from ibvs_sim.video.writer import EpisodeVideo

    filming = nullcontext() if video is None else EpisodeVideo(video, loop)
    with filming:
        if recording is not None:
            return recording.record(loop, duration_s, progress=bar)
        return loop.run(duration_s, bar)


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def compare_table(scenario_name: str, results: dict[str, dict[str, Any]]) -> str:
    """Text table: our indices per controller beside the paper's Table 5 values."""
    paper = TABLE5.get(scenario_name, {})
    head = (
        f"{'controller':<10} {'RT s':>7} {'<1px s':>7} {'ITAE':>9} {'MSE px2':>8} {'final px':>8} "
        f"{'viol px':>7} {'max v':>6} {'max w':>6} | {'paper RT':>8} {'ITAE':>9} {'MSE':>7}"
    )
    lines = [f"scenario {scenario_name}", head, "-" * len(head)]
    for name, r in results.items():
        p = paper.get(name, {})
        lines.append(
            f"{name:<10} {_fmt(r['rt_s'], 2):>7} {_fmt(r.get('settle_s'), 2):>7} "
            f"{_fmt(r['itae'], 1):>9} {_fmt(r['mse'], 2):>8} "
            f"{_fmt(r['final_error_px'], 2):>8} {_fmt(r['visibility_violation_px'], 1):>7} "
            f"{_fmt(r['max_linear_speed'], 3):>6} {_fmt(r['max_angular_speed'], 3):>6} | "
            f"{_fmt(p.get('rt_s'), 2):>8} {_fmt(p.get('itae'), 1):>9} {_fmt(p.get('mse'), 2):>7}"
        )
    lines.append(
        "RT: settling to 5 % of the initial mean pixel error; <1px: settling below 1 px; "
        "ITAE over 10 s (px s^2);\nMSE over 5 s after RT (px^2). Paper: real UR3 (Table 5)."
    )
    return "\n".join(lines)


#: Rows of :func:`run_table`: summary key, label, unit, decimals.
RUN_ROWS: tuple[tuple[str, str, str, int], ...] = (
    ("rt_s", "response time RT", "s", 2),
    ("settle_s", "settling time (< 1 px)", "s", 2),
    ("itae", "ITAE (first 10 s)", "px s^2", 1),
    ("mse", "MSE (5 s after RT)", "px^2", 2),
    ("final_error_px", "final error", "px", 3),
    ("visibility_violation_px", "visibility violation", "px", 1),
    ("max_linear_speed", "largest linear speed", "m/s", 3),
    ("max_angular_speed", "largest angular speed", "rad/s", 3),
    ("max_linear_accel", "largest linear accel.", "m/s^2", 3),
    ("max_angular_accel", "largest angular accel.", "rad/s^2", 3),
)
#: The bound each speed and acceleration row is shown beside (a trajectory meta key).
_BOUNDS = {
    "max_linear_speed": "v_max",
    "max_angular_speed": "w_max",
    "max_linear_accel": "a_lin_max",
    "max_angular_accel": "a_ang_max",
}
#: The one-line legend under :func:`run_table`.
RUN_LEGEND = (
    "e(t) = mean corner error (px); RT: e stays within 5 % of e(0) from then on; "
    "settling: e stays < 1 px; ITAE = integral of t e dt; MSE: mean squared coordinate "
    "error; speeds: largest twist component; joints: the largest period-average speed "
    "and its change per period over the arm's limits; paper: real UR3 (Table 5)"
)


def run_table(tr: Trajectory, summary: dict[str, Any]) -> str:
    """The text report of one episode: a header line, one row per index with its unit
    (beside the paper's Table 5 value or the bound it must keep), a legend."""
    m = tr.meta
    paper = TABLE5.get(str(summary["scenario"]), {}).get(str(summary["controller"]), {})
    values = {**summary, "settle_s": tr.metrics().settle_s}
    src = "oracle features" if m.get("oracle") else "rendered features"
    head = (
        f"{summary['scenario']} / {summary['controller']}: {src}, "
        f"{_fmt(summary['sim_time_s'], 2)} s simulated in {_fmt(summary['wall_time_s'], 1)} s; "
        f"converged (final < 1 px): {_fmt(summary['converged'])}"
    )
    rows = [head, f"{'':<26} {'value':>9}  {'unit':<8} {'paper / bound':>13}"]
    for key, label, unit, nd in RUN_ROWS:
        v = values.get(key)
        if isinstance(v, float) and v != v:  # nan: never reached
            v = None
        ref = "-"
        if key in paper:
            ref = _fmt(paper[key], 3)
        elif key in _BOUNDS and _BOUNDS[key] in m:
            ref = f"<= {_fmt(float(m[_BOUNDS[key]]), 2)}"
        rows.append(f"{label:<26} {_fmt(v, nd):>9}  {unit:<8} {ref:>13}")
    stall = "no" if not summary["stalled"] else f"yes ({summary['stall_limit'] or 'arm limits'})"
    rows.append(f"{'stalled':<26} {stall:>9}")
    jm = joints(tr)
    if jm is not None:
        rows += [
            f"{'joint speed / limit':<26} {_fmt(jm.speed_ratio, 2):>9}  {'-':<8} "
            f"{'(' + str(jm.speed_joint) + ')':>13}",
            f"{'joint accel. / limit':<26} {_fmt(jm.accel_ratio, 2):>9}  {'-':<8} "
            f"{'(' + str(jm.accel_joint) + ')':>13}",
        ]
        if jm.margin_joint is not None:
            rows.append(
                f"{'nearest joint range end':<26} {_fmt(jm.margin_deg, 1):>9}  {'deg':<8} "
                f"{'(' + jm.margin_joint + ')':>13}"
            )
    rows.append(RUN_LEGEND)
    return "\n".join(rows)


def window_warnings(trajectories: dict[str, Trajectory]) -> list[str]:
    """One line per index whose window some run ends before: the window, the run's
    length, the controllers concerned (when several ran) and a duration that covers it."""
    settings = MetricSettings()
    cut: dict[str, tuple[list[str], float]] = {}
    for name, tr in trajectories.items():
        for key, end in windows_cut(tr).items():
            names, need = cut.get(key, ([], 0.0))
            cut[key] = ([*names, name], max(need, end))
    lines = []
    for key, (names, need) in cut.items():
        first = trajectories[names[0]]
        if key == "itae":
            what = f"ITAE's window is the first {settings.itae_window_s:g} s"
        else:
            rt = first.metrics().rt_s
            what = f"MSE's window is the {settings.mse_window_s:g} s after RT, to {need:.2f} s"
            if len(names) == 1:
                what = f"MSE's window is the {settings.mse_window_s:g} s after RT = {rt:.2f} s"
        who = "" if len(trajectories) == 1 else f" ({', '.join(names)})"
        lines.append(
            f"warning: the run lasts {float(first.meta['sim_time_s']):g} s but {what}{who}, "
            f"so {key.upper()} covers only part of it (--duration {math.ceil(need):d} or "
            "more covers it)"
        )
    return lines
