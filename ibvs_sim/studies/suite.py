"""The generality suite: many image-space tasks, one row per task and controller.

A suite is a folder of scenario files (the shipped one is ``scenarios/suite``). Every task
runs with each controller; a row holds the run's indices (:mod:`ibvs_sim.experiment.metrics`, on the
exact features and the measured camera twist) and the ratios of the measured speed and
acceleration to their bounds, linear and angular separately (the bounds are per
component, so a ratio is the largest component over its bound), and what the run asked
of the joints (``joint_speed_ratio``, ``joint_accel_ratio``, ``joint_margin_deg``:
:mod:`ibvs_sim.experiment.joint_motion`), reported, not judged.

A run *passes* when it converged (final mean error below 1 px), never left the output
bounds (violation 0 px), and its measured speed stays within :data:`SPEED_TOLERANCE`
and its acceleration within :data:`ACCEL_TOLERANCE` times the bounds.

A task out of the arm's reach (:mod:`ibvs_sim.experiment.reachability`) is not run: its
row says why and is counted apart, neither passed nor failed.

A task whose target moves (``[target.motion]``) is judged on tracking instead of
convergence: its row adds the tracking indices of :mod:`ibvs_sim.studies.tracking` from the
start of the motion, and it passes when the mean tracking error is at most
:data:`TRACKING_MEAN_PX`, the tag stayed in view and detected over the whole run, and the
bounds held as above.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ibvs_sim.control.registry import SUITE_CONTROLLERS
from ibvs_sim.core.errors import IbvsSimError, OutOfReachError, ScenarioError
from ibvs_sim.experiment.scenario import Scenario, load_scenario
from ibvs_sim.experiment.summary import joints
from ibvs_sim.experiment.trajectory import Trajectory
from ibvs_sim.utils.process_pool import Progress, run_jobs

#: Largest measured speed / bound of a passing run (per component).
SPEED_TOLERANCE = 1.02
#: Largest measured acceleration / bound of a passing run (per component).
ACCEL_TOLERANCE = 1.15
#: Largest mean tracking error (px) of a passing run on a moving target.
TRACKING_MEAN_PX = 2.0


def builtin_suite_dir() -> Path:
    """Folder of the shipped suite (``scenarios/suite`` of the package)."""
    from importlib.resources import files

    return Path(str(files("ibvs_sim.scenarios.suite")))


def suite_files(folder: str | Path | None = None) -> list[Path]:
    """The task files (``*.toml``) of a suite folder, sorted by name.

    Raises:
        ScenarioError: If the folder does not exist or holds no task.
    """
    d = builtin_suite_dir() if folder is None else Path(folder)
    if not d.is_dir():
        raise ScenarioError(f"suite folder {str(d)!r} does not exist")
    out = sorted(d.glob("*.toml"))
    if not out:
        raise ScenarioError(f"suite folder {str(d)!r} holds no *.toml task")
    return out


def task_row(tr: Trajectory, scenario: Scenario, task: str) -> dict[str, Any]:
    """One suite row of a finished run (see the module docstring)."""
    m = tr.metrics()
    c = scenario.controller
    row = row_from_metrics(
        task=task,
        controller=str(tr.meta["controller"]),
        final_error_px=m.final_error_px,
        settle_s=m.settle_s,
        violation_px=m.visibility_violation_px,
        speeds=(m.max_linear_speed, m.max_angular_speed),
        accels=(m.max_linear_accel, m.max_angular_accel),
        bounds=(c.v_max, c.w_max, c.a_lin_max, c.a_ang_max),
        stall=tr.stalled,
        converged_px=1.0,
    )
    jm = joints(tr)
    if jm is not None:  # what the run asked of the joints, against the arm's limits
        j = jm.as_dict()
        for key in ("speed_ratio", "accel_ratio", "margin_deg"):
            row[f"joint_{key}"] = j[key]
    if scenario.target.motion.moving:
        from ibvs_sim.studies.tracking import tracking_metrics, tracking_window_start

        k = scenario.intrinsics
        tm = tracking_metrics(tr, tracking_window_start(scenario), (k.width, k.height))
        row["tracking_mean_px"] = tm.mean_error_px
        row["tracking_p95_px"] = tm.p95_error_px
        row["tracking_max_px"] = tm.max_error_px
        row["in_view"] = tm.in_view
        row["feedforward"] = bool(tr.meta.get("feedforward", False))
        row["passed"] = passes(row)
    return row


def row_from_metrics(
    *,
    task: str,
    controller: str,
    final_error_px: float,
    settle_s: float,
    violation_px: float,
    speeds: tuple[float, float],
    accels: tuple[float, float],
    bounds: tuple[float, float, float, float],
    stall: bool | None,
    converged_px: float = 1.0,
) -> dict[str, Any]:
    """A suite row from a run's indices.

    Args:
        speeds: Largest measured linear (m/s) and angular (rad/s) speed component.
        accels: Largest measured linear (m/s^2) and angular (rad/s^2) acceleration component.
        bounds: ``(v_max, w_max, a_lin_max, a_ang_max)``.
    """
    v_max, w_max, a_max, al_max = bounds
    converged = bool(math.isfinite(final_error_px) and final_error_px < converged_px)
    row = {
        "task": task,
        "controller": controller,
        "converged": converged,
        "final_error_px": final_error_px,
        "settle_s": settle_s,
        "visibility_violation_px": violation_px,
        "speed_ratio_linear": speeds[0] / v_max,
        "speed_ratio_angular": speeds[1] / w_max,
        "accel_ratio_linear": accels[0] / a_max,
        "accel_ratio_angular": accels[1] / al_max,
        "stalled": stall,
    }
    row["passed"] = passes(row)
    return row


def error_row(
    task: str, controller: str, message: str, out_of_reach: bool = False
) -> dict[str, Any]:
    """The row of a task that could not run (``error`` holds why); it does not pass.

    ``out_of_reach``: the arm cannot do the task
    (:class:`~ibvs_sim.core.errors.OutOfReachError`); the table lists such rows apart and
    counts them neither as passed nor as failed.
    """
    nan = float("nan")
    row = row_from_metrics(
        task=task,
        controller=controller,
        final_error_px=nan,
        settle_s=nan,
        violation_px=nan,
        speeds=(nan, nan),
        accels=(nan, nan),
        bounds=(1.0, 1.0, 1.0, 1.0),
        stall=None,
    )
    row["error"] = message
    row["out_of_reach"] = out_of_reach
    return row


def out_of_reach(row: dict[str, Any]) -> bool:
    """Whether a row is a task refused as out of the arm's reach."""
    return bool(row.get("out_of_reach", False))


def passes(row: dict[str, Any]) -> bool:
    """The pass rule of the module docstring on one row."""
    if "tracking_mean_px" in row:  # a moving target: tracking in place of convergence
        reached = bool(row["tracking_mean_px"] <= TRACKING_MEAN_PX and row["in_view"])
    else:
        reached = bool(row["converged"])
    return bool(
        reached
        and row["visibility_violation_px"] == 0.0
        and row["speed_ratio_linear"] <= SPEED_TOLERANCE
        and row["speed_ratio_angular"] <= SPEED_TOLERANCE
        and row["accel_ratio_linear"] <= ACCEL_TOLERANCE
        and row["accel_ratio_angular"] <= ACCEL_TOLERANCE
    )


def run_task(
    path: str,
    controller: str,
    oracle: bool,
    plots: str | None = None,
    save: str | None = None,
    duration_s: float | None = None,
    video: str | None = None,
    seed_offset: int | None = None,
    robot: str | None = None,
    camera: str | None = None,
) -> dict[str, Any]:
    """Run one task file with one controller and return its row (picklable arguments).

    ``controller`` is a spec (:func:`ibvs_sim.control.resolve_controller`); rows and file
    names use its display name. With ``seed_offset`` the sensor-noise seed is the task's
    seed plus the offset (and the row gets ``seed``); video, figures and trajectories are
    then not written. ``robot`` runs the task on that arm, ``camera`` with that camera
    profile (:func:`load_scenario`).
    """
    from ibvs_sim.control import resolve_controller
    from ibvs_sim.experiment.runner import run_scenario

    sc = load_scenario(path, robot=robot, camera=camera)
    name = Path(path).stem
    orc = True if oracle else None
    label = controller
    seed = None if seed_offset is None else sc.seed + seed_offset
    try:
        label = resolve_controller(controller).name
        if video and seed is None:
            tr = _filmed(sc, controller, orc, duration_s, Path(video) / f"{name}__{label}.mp4")
        else:
            tr = run_scenario(sc, controller, oracle=orc, duration_s=duration_s, seed=seed)
    except IbvsSimError as exc:  # e.g. out of the arm's reach: a row saying why
        row = error_row(name, label, str(exc), isinstance(exc, OutOfReachError))
        if seed is not None:
            row["seed"] = seed
        return row
    if seed is not None:
        return {**task_row(tr, sc, name), "seed": seed}
    if plots:
        from ibvs_sim.plots.episode import save_run_plots

        save_run_plots(tr, Path(plots) / name / label)
    if save:
        Path(save).mkdir(parents=True, exist_ok=True)
        tr.save(Path(save) / f"{name}__{label}.npz")
    return task_row(tr, sc, name)


def _filmed(
    sc: Scenario, controller: str, oracle: bool | None, duration_s: float | None, path: Path
) -> Trajectory:
    """Run one task and write its video (the ``run --video`` layout)."""
    from ibvs_sim.experiment.runner import ServoLoop
    from ibvs_sim.studies.episode import _run_loop
    from ibvs_sim.utils.progress import ProgressBar
    from ibvs_sim.video.writer import VideoComposer

    path.parent.mkdir(parents=True, exist_ok=True)
    with (
        ServoLoop(sc, controller, oracle=oracle) as loop,
        VideoComposer(path, [loop.controller_name], fps=1.0 / sc.controller.Ts) as composer,
    ):
        return _run_loop(loop, duration_s, ProgressBar("", enabled=False), None, composer)


def run_suite(
    files: Sequence[Path],
    controllers: Iterable[str] = SUITE_CONTROLLERS,
    *,
    oracle: bool = False,
    workers: int | None = None,
    plots: str | Path | None = None,
    save: str | Path | None = None,
    duration_s: float | None = None,
    progress: Progress | None = None,
    video: str | Path | None = None,
    seeds: int | None = None,
    robot: str | None = None,
    camera: str | None = None,
) -> list[dict[str, Any]]:
    """Every task with every controller: rows in task, then controller (then seed) order.

    Every file is loaded and every outside controller built for each task first, so an
    invalid task or controller stops the suite before any run. ``controllers`` are specs
    (:func:`ibvs_sim.control.resolve_controller`); with ``workers`` the runs go to a
    process pool of that size (each process imports an outside controller's module
    itself); otherwise they run here. With ``seeds = N`` every task and controller runs on
    the noise seeds ``s, s + 1, ..., s + N - 1`` (``s`` the task's own seed; every
    controller meets the same ones), one row each with its ``seed``; no figures, videos or
    trajectories are written then. ``robot`` runs every task on that arm instead of its
    own (a task out of its reach is a row saying so, :func:`out_of_reach`); ``camera`` runs
    them with that camera profile.
    """
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.studies.tracking import checked_window_start

    controllers = list(controllers)
    scenarios = [load_scenario(f, robot=robot, camera=camera) for f in files]
    check_controllers(controllers, [(sc.controller, sc.intrinsics) for sc in scenarios])
    for sc in scenarios:  # a moving task is judged on tracking: its window must be run
        if sc.target.motion.moving:
            checked_window_start(sc, duration_s=duration_s, start_option=False)
    offsets: list[int | None] = [None] if seeds is None else list(range(seeds))
    jobs = [
        (
            str(f),
            c,
            oracle,
            None if plots is None else str(plots),
            None if save is None else str(save),
            duration_s,
            None if video is None else str(video),
            k,
            robot,
            camera,
        )
        for f in files
        for c in controllers
        for k in offsets
    ]
    return run_jobs(run_task, jobs, workers, progress)


#: Row fields of a suite run that get statistics over seeds.
SEEDED_SUITE_METRICS = (
    "passed",
    "converged",
    "final_error_px",
    "settle_s",
    "visibility_violation_px",
    "speed_ratio_linear",
    "speed_ratio_angular",
    "accel_ratio_linear",
    "accel_ratio_angular",
    "stalled",
)


def seeded_suite_summary(rows: Sequence[dict[str, Any]], reference: str) -> dict[str, Any]:
    """Statistics of a suite run over seeds (rows from ``run_suite(..., seeds=N)``).

    Returns ``stats``: one entry per task and controller (``task``, ``controller`` and the
    flat ``METRIC_mean`` / ``METRIC_ci95`` / ``METRIC_n`` / ``METRIC_undefined`` of
    :func:`ibvs_sim.utils.stats.summarize_runs`), and ``paired``: per task, per other
    controller, the :func:`ibvs_sim.utils.stats.paired` objects against ``reference``, seed by
    seed. Metrics as in :mod:`ibvs_sim.utils.stats`.
    """
    from ibvs_sim.utils.stats import paired_runs, summarize_runs

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["controller"]), []).append(r)
    for g in groups.values():
        g.sort(key=lambda r: r["seed"])
    stats = [
        {"task": t, "controller": c, **summarize_runs(g, SEEDED_SUITE_METRICS)}
        for (t, c), g in groups.items()
    ]
    paired: dict[str, dict[str, Any]] = {}
    for (t, c), g in groups.items():
        ref = groups.get((t, reference))
        if c == reference or ref is None:
            continue
        paired.setdefault(t, {})[c] = {
            "reference": reference,
            "other": c,
            **paired_runs(ref, g, SEEDED_SUITE_METRICS),
        }
    return {"reference": reference, "stats": stats, "paired": paired}


def format_seeded_suite(summary: dict[str, Any]) -> str:
    """One line per task and controller (means ± 95 % half-widths), then ``passed``."""
    head = (
        f"{'task':<24} {'controller':<10} {'pass':>5} {'final px':>15} {'settle s':>17} "
        f"{'viol px':>13} {'d settle vs ' + summary['reference']:>28}"
    )
    lines = [head, "-" * len(head)]
    for s in summary["stats"]:
        p = summary["paired"].get(s["task"], {}).get(s["controller"])
        d = p["settle_s"] if p else None
        diff = "-"
        if d is not None and d["mean_diff"] is not None:
            ci = "" if d["ci95"] is None else f" ± {d['ci95']:.2f}"
            pv = d["p_ttest"]
            diff = f"{d['mean_diff']:+.2f}{ci} p={'-' if pv is None else f'{pv:.3f}'}"
        settle = _mean_ci(s, "settle_s", 2)
        if s["settle_s_undefined"]:
            settle += f" ({s['settle_s_n']})"
        lines.append(
            f"{s['task']:<24} {s['controller']:<10} "
            f"{s['passed_count']:>2}/{s['seeds']:<2} {_mean_ci(s, 'final_error_px', 2):>15} "
            f"{settle:>17} {_mean_ci(s, 'visibility_violation_px', 1):>13} {diff:>28}"
        )
    lines.append(
        "mean ± 95 % t half-width over seeds; (n): seeds that settled below 1 px; "
        "d settle: paired difference, p of the paired t-test"
    )
    return "\n".join(lines)


def _mean_ci(s: dict[str, Any], m: str, nd: int) -> str:
    mean, ci = s[f"{m}_mean"], s[f"{m}_ci95"]
    if mean is None:
        return "-"
    return f"{mean:.{nd}f}" + ("" if ci is None else f" ± {ci:.{nd}f}")


def _f(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


def _yn(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "no")


#: The column legend printed under :func:`format_suite_table`.
SUITE_LEGEND = (
    "conv: final error < 1 px; settle s: from then on < 1 px; viol px: largest excursion "
    "beyond the output bounds; v/max, w/max: largest linear, angular speed over its bound; "
    f"a/max, al/max: the same for the linear, angular acceleration; pass: conv, no "
    f"violation, speeds <= {SPEED_TOLERANCE:g} and accelerations <= {ACCEL_TOLERANCE:g} "
    "times their bounds (a moving target: tracking instead of conv); stall: the error "
    "stopped shrinking while the arm's limits held the command back, or while the camera "
    "kept moving (no progress)"
)


def format_suite_table(rows: Sequence[dict[str, Any]]) -> str:
    """One line per row, then ``N of M runs pass``."""
    head = (
        f"{'task':<24} {'controller':<10} {'conv':>4} {'final px':>8} {'settle s':>8} "
        f"{'viol px':>7} {'v/max':>6} {'w/max':>6} {'a/max':>6} {'al/max':>6} "
        f"{'stall':>5} {'pass':>4}"
    )
    lines = [head, "-" * len(head)]
    refused = [r for r in rows if out_of_reach(r)]
    for r in rows:
        if out_of_reach(r):
            continue
        if r.get("error"):
            msg = r["error"] if len(r["error"]) <= 90 else r["error"][:87] + "..."
            lines.append(f"{r['task']:<24} {r['controller']:<10} not run: {msg}")
            continue
        lines.append(
            f"{r['task']:<24} {r['controller']:<10} {_yn(r['converged']):>4} "
            f"{_f(r['final_error_px'], '8.2f')} {_f(r['settle_s'], '8.2f')} "
            f"{_f(r['visibility_violation_px'], '7.1f')} {_f(r['speed_ratio_linear'], '6.2f')} "
            f"{_f(r['speed_ratio_angular'], '6.2f')} {_f(r['accel_ratio_linear'], '6.2f')} "
            f"{_f(r['accel_ratio_angular'], '6.2f')} {_yn(r['stalled']):>5} "
            f"{_yn(r['passed']):>4}"
        )
    lines.append(SUITE_LEGEND)
    if refused:
        lines.append("out of the arm's reach (not run, neither passed nor failed):")
        lines.extend(f"  {r['task']:<24} {r['controller']:<10} {r['error']}" for r in refused)
    lines.append(pass_line(rows))
    return "\n".join(lines)


def pass_line(rows: Sequence[dict[str, Any]]) -> str:
    """``N of M runs pass`` over the rows within reach, then how many were out of reach."""
    n = sum(1 for r in rows if r["passed"])
    k = sum(1 for r in rows if out_of_reach(r))
    line = f"{n} of {len(rows) - k} runs pass"
    return line + (f"; {k} out of reach" if k else "")
