"""``ibvs-sim run`` (one closed-loop episode) and ``ibvs-sim compare`` (MPC-L, MPC-H, FAMPC
and the classic law on one scenario, beside the paper's Table 5)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args


def _cmd_run(args: argparse.Namespace) -> int:
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.studies.episode import run_job

    _check_video(args.video)
    scenario = load_scenario(args.scenario)
    (ctrl,) = check_controllers([args.controller], [(scenario.controller, scenario.intrinsics)])
    plots = Path(args.plots) if args.plots else None
    with (
        _recording(args.record, [ctrl.name]) as rec,
        _video(args.video, [ctrl.name], scenario) as video,
    ):
        tr, summary = run_job(
            scenario,
            ctrl.spec,
            oracle=True if args.oracle else None,
            seed=args.seed,
            duration_s=args.duration,
            plots=plots,
            recording=rec,
            video=video,
        )
    if args.save:
        tr.save(args.save)
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in summary.items():
            print(f"{k:>24}: {v}")
        if plots:
            print(f"{'plots':>24}: {plots}")
        if args.record:
            print(f"{'recording':>24}: {args.record}")
        if args.video:
            print(f"{'video':>24}: {args.video}")
    return 0


def _recording(path: str | None, controllers: Sequence[str]) -> AbstractContextManager[Any]:
    """The ``--record`` file for these controllers' episodes (a no-op context without one)."""
    if not path:
        return nullcontext()
    from ibvs_sim.record.recording import Recording

    return Recording(path, controllers)


def _check_video(path: str | None) -> None:
    """Refuse a ``--video`` file that cannot be written, before anything runs."""
    if path:
        from ibvs_sim.video.writer import check_video_path

        check_video_path(path)


def _video(
    path: str | None, controllers: Sequence[str], scenario: Any
) -> AbstractContextManager[Any]:
    """The ``--video`` file for these controllers' episodes (a no-op context without one)."""
    if not path:
        return nullcontext()
    from ibvs_sim.video.writer import VideoComposer

    return VideoComposer(path, controllers, fps=1.0 / scenario.controller.Ts)


def _cmd_compare(args: argparse.Namespace) -> int:
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.experiment.summary import compare_summary
    from ibvs_sim.studies.episode import compare_table, run_job

    if args.seeds is not None:
        from ibvs_sim.cli.compare_seeds import cmd_compare_seeds

        return cmd_compare_seeds(args)
    _check_video(args.video)
    scenario = load_scenario(args.scenario)
    ctrls = check_controllers(
        cli_args.controller_set(args), [(scenario.controller, scenario.intrinsics)]
    )
    names = [c.name for c in ctrls]
    results = {}
    trajectories = {}
    with (
        _recording(args.record, names) as rec,
        _video(args.video, names, scenario) as video,
    ):
        for ctrl in ctrls:
            name = ctrl.name
            plots = Path(args.plots) / name if args.plots else None
            tr, _ = run_job(
                scenario,
                ctrl.spec,
                oracle=True if args.oracle else None,
                seed=args.seed,
                duration_s=args.duration,
                plots=plots,
                recording=rec,
                video=video,
            )
            results[name] = compare_summary(tr)
            trajectories[name] = tr
    if args.plots:
        from ibvs_sim.plots.compare import save_compare_plots

        save_compare_plots(trajectories, results, scenario.name, args.plots)
    if args.json:
        print(json.dumps(results))
    else:
        print(compare_table(scenario.name, results))
        if args.record:
            print(f"recording: {args.record}")
        if args.video:
            print(f"video: {args.video}")
    return 0


def _add_episode_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario", nargs="?", default="test1", help="built-in name or TOML path (default: test1)"
    )
    p.add_argument(
        "--oracle", action="store_true", help="exact projected features instead of rendering"
    )
    p.add_argument(
        "--seed",
        type=cli_args.seed,
        default=None,
        help="sensor-noise seed (default: the scenario's)",
    )
    p.add_argument(
        "--duration", type=cli_args.positive_float, default=None, help="simulated seconds"
    )
    cli_args.add_json_and_plots(p, "write PNG figures into DIR")
    p.add_argument(
        "--record",
        type=cli_args.output_rrd,
        default=None,
        metavar="FILE.rrd",
        help="record every step for the rerun viewer (see 'ibvs-sim replay')",
    )
    p.add_argument(
        "--video",
        default=None,
        metavar="FILE.mp4",
        help="write a video: the wrist image with the features beside the overview camera",
    )


def register(sub: Any) -> None:
    """Add ``run`` and ``compare`` to the ``ibvs-sim`` subcommands."""
    p = sub.add_parser("run", help="run one scenario with one controller (the default job)")
    _add_episode_args(p)
    p.add_argument(
        "--controller",
        type=cli_args.controller_spec,
        default="fampc",
        metavar="SPEC",
        help=cli_args.CONTROLLER_SPEC_HELP + " (default: fampc)",
    )
    p.add_argument(
        "--save",
        type=cli_args.output_npz,
        default=None,
        metavar="FILE.npz",
        help="save the trajectory",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("compare", help="run MPC-L, MPC-H, FAMPC and the classic law; Table 5")
    _add_episode_args(p)
    from ibvs_sim.cli.compare_seeds import add_seed_args
    from ibvs_sim.studies.episode import COMPARE_CONTROLLERS

    cli_args.add_controller_set(p, COMPARE_CONTROLLERS)
    add_seed_args(p)
    p.set_defaults(func=_cmd_compare)
