"""``ibvs-sim compare``: MPC-L, MPC-H, FAMPC and the classic law (or any controller set) on
one scenario, beside the paper's Table 5; with ``--seeds N`` on N noise seeds, with each
metric's mean and 95 % interval and paired tests against a reference controller (see
:mod:`ibvs_sim.studies.seeded` and :mod:`ibvs_sim.utils.stats`)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args
from ibvs_sim.cli.episode_options import (
    add_episode_args,
    check_video,
    recording,
    run_options,
    video_file,
)


def _cmd_compare(args: argparse.Namespace) -> int:
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.experiment.summary import compare_summary
    from ibvs_sim.studies.episode import compare_table, run_job, window_warnings

    if args.seeds is not None:
        return _cmd_compare_seeds(args)
    if args.workers is not None:
        raise ConfigError("--workers runs the seeds of --seeds in parallel; give --seeds N too")
    check_video(args.video)
    scenario = load_scenario(args.scenario, robot=args.robot, camera=args.camera)
    ctrls = check_controllers(
        cli_args.controller_set(args), [(scenario.controller, scenario.intrinsics)]
    )
    names = [c.name for c in ctrls]
    results = {}
    trajectories = {}
    with (
        recording(args.record, names) as rec,
        video_file(args.video, names, scenario) as video,
    ):
        for ctrl in ctrls:
            name = ctrl.name
            plots = Path(args.plots) / name if args.plots else None
            tr, _ = run_job(
                scenario,
                ctrl.spec,
                **run_options(args),
                plots=plots,
                recording=rec,
                video=video,
            )
            results[name] = compare_summary(tr)
            trajectories[name] = tr
    for line in window_warnings(trajectories):
        sys.stderr.write(f"ibvs-sim: {line}\n")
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


def _cmd_compare_seeds(args: argparse.Namespace) -> int:
    """Run ``compare --seeds N`` and print its table or its JSON object."""
    from ibvs_sim.control.resolve import check_controllers, resolve_controller
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.studies.seeded import run_seeds, seed_list, seeded_summary, seeded_table
    from ibvs_sim.utils.progress import ProgressBar

    for flag in ("record", "video", "plots"):
        if getattr(args, flag):
            raise ConfigError(f"--{flag} records one episode per controller; not with --seeds")
    scenario = load_scenario(args.scenario, robot=args.robot, camera=args.camera)
    ctrls = check_controllers(
        cli_args.controller_set(args), [(scenario.controller, scenario.intrinsics)]
    )
    names = {c.spec: c.name for c in ctrls}
    reference = resolve_controller(cli_args.reference_spec(args, list(names)))
    if reference.spec not in names:
        raise ConfigError(
            f"--reference {args.reference!r} is not compared; choose one of {', '.join(names)}"
        )
    seeds = seed_list(scenario.seed if args.seed is None else args.seed, args.seeds)
    bar = ProgressBar(f"compare {scenario.name}", unit="episode", lines=True)
    try:
        runs = run_seeds(
            scenario,
            list(names),
            seeds,
            oracle=True if args.oracle else None,
            duration_s=args.duration,
            workers=args.workers or (os.cpu_count() or 1),
            progress=bar,
        )
    finally:
        bar.close()
    used_oracle = bool(args.oracle) or scenario.sensor.source == "oracle"
    runs = {names[spec]: r for spec, r in runs.items()}
    summary = seeded_summary(scenario.name, runs, seeds, reference.name, oracle=used_oracle)
    if args.json:
        print(json.dumps(summary))
    else:
        print(seeded_table(summary))
    return 0


def _add_seed_args(p: argparse.ArgumentParser) -> None:
    """Add ``--seeds``, ``--reference`` and ``--workers`` to the ``compare`` parser."""
    cli_args.add_seeds_and_reference(
        p,
        "run every controller on N noise seeds (from --seed or the scenario's) and print "
        "each metric's mean and 95 %% interval and paired tests",
    )
    cli_args.add_workers(
        p, "with --seeds: episodes in a pool of W processes (default: the CPU count)", "W"
    )


def register(sub: Any) -> None:
    """Add ``compare`` to the ``ibvs-sim`` subcommands."""
    p = sub.add_parser("compare", help="run MPC-L, MPC-H, FAMPC and the classic law; Table 5")
    add_episode_args(p)
    from ibvs_sim.control.registry import COMPARE_CONTROLLERS

    cli_args.add_controller_set(p, COMPARE_CONTROLLERS)
    _add_seed_args(p)
    cli_args.add_robot_option(p)
    cli_args.add_camera_option(p)
    p.set_defaults(func=_cmd_compare)
