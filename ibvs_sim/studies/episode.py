"""The jobs behind the command line: run one episode, compare controllers."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ibvs_sim.experiment.paper import TABLE5
from ibvs_sim.experiment.scenario import Scenario
from ibvs_sim.experiment.summary import run_summary
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.utils.progress import ProgressBar

if TYPE_CHECKING:
    from ibvs_sim.record.recording import Recording
    from ibvs_sim.video.writer import VideoComposer

#: Controllers of ``compare``: the paper's three, then the classic law.
COMPARE_CONTROLLERS = ("mpc-l", "mpc-h", "fampc", "ibvs")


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
