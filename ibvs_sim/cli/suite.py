"""``ibvs-sim suite [DIR]``: every task of a suite with several controllers (see
:mod:`ibvs_sim.studies.suite`)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args

HELP = """\
Run every task (*.toml) of a suite folder (default: the shipped generality suite) with
each controller, and print one row per task and controller: converged (< 1 px), settle
time below 1 px, visibility violation (px), the measured camera speed and acceleration as
a ratio of their bounds (largest component; linear and angular separately), whether it
stalled ('-' when the trajectory has no stall field) and whether it passes (converged,
no violation, speed <= 1.02x and acceleration <= 1.15x the bounds; a task whose target
moves passes on tracking instead of convergence: mean error <= 2 px from the motion's
start, the tag in view). A task out of the arm's reach is not run: it is listed under
the table with the reason and counted apart. The last line is "N of M runs pass" (M:
the runs within reach), then "; K out of reach" when there are such."""


def register(subparsers: Any) -> None:
    """Add ``suite`` to the ``ibvs-sim`` command line."""
    from ibvs_sim.control.registry import SUITE_CONTROLLERS

    p = subparsers.add_parser("suite", help="the generality suite: many tasks x controllers")
    p.description = HELP
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "folder", nargs="?", default=None, metavar="DIR", help="suite folder (default: built-in)"
    )
    cli_args.add_controller_set(p, SUITE_CONTROLLERS)
    p.add_argument("--tasks", nargs="+", default=None, metavar="NAME", help="only these tasks")
    cli_args.add_oracle(p)
    cli_args.add_duration(p)
    cli_args.add_workers(p, "run tasks in a pool of N processes (default: one after another here)")
    cli_args.add_seeds_and_reference(
        p,
        "run every task and controller on N noise seeds (each task's seed and the next "
        "N - 1) and print means, 95 %% intervals and paired tests",
    )
    cli_args.add_json_and_plots(p, "run figures into DIR/TASK/C/")
    cli_args.add_output_dir(p, "--save", "trajectories into DIR/TASK__C.npz")
    cli_args.add_output_dir(
        p, "--video", "one video per run into DIR/TASK__C.mp4 (wrist and overview views)"
    )
    cli_args.add_robot_option(p)
    cli_args.add_camera_option(p)
    p.set_defaults(func=_cmd_suite)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _cmd_suite(args: argparse.Namespace) -> int:
    from ibvs_sim.core.errors import ScenarioError
    from ibvs_sim.studies.suite import format_suite_table, run_suite, suite_files
    from ibvs_sim.utils.progress import ProgressBar

    files = suite_files(args.folder)
    if args.tasks:
        known = {f.stem: f for f in files}
        missing = [t for t in args.tasks if t not in known]
        if missing:
            raise ScenarioError(
                f"unknown suite task(s) {', '.join(missing)}; known: {', '.join(known)}"
            )
        files = [known[t] for t in args.tasks]
    if args.seeds is not None:
        from ibvs_sim.core.errors import ConfigError

        for flag in ("plots", "save", "video"):
            if getattr(args, flag):
                raise ConfigError(f"--{flag} writes one run per task; not with --seeds")
        from ibvs_sim.control.resolve import resolve_controller

        specs = cli_args.controller_set(args)
        reference = cli_args.reference_spec(args, specs)
        if reference not in specs:
            raise ConfigError(
                f"--reference {reference!r} is not among the controllers {' '.join(specs)}"
            )
    rows = run_suite(
        files,
        cli_args.controller_set(args),
        oracle=args.oracle,
        workers=args.workers,
        plots=Path(args.plots) if args.plots else None,
        save=Path(args.save) if args.save else None,
        video=Path(args.video) if args.video else None,
        duration_s=args.duration,
        progress=ProgressBar("suite", unit="run", lines=True),
        seeds=args.seeds,
        robot=args.robot,
        camera=args.camera,
    )
    from ibvs_sim.studies.suite import out_of_reach, pass_line

    n = sum(1 for r in rows if r["passed"])
    refused = sum(1 for r in rows if out_of_reach(r))
    seeded = None
    if args.seeds is not None:
        from ibvs_sim.studies.suite import seeded_suite_summary

        seeded = seeded_suite_summary(rows, resolve_controller(reference).name)
    if args.json:
        out: dict[str, Any] = {
            "rows": [{k: _clean(v) for k, v in r.items()} for r in rows],
            "passed": n,
            "runs": len(rows) - refused,
            "out_of_reach": refused,
        }
        if seeded is not None:
            out.update(seeds=args.seeds, **seeded)
        print(json.dumps(out))
    elif seeded is not None:
        from ibvs_sim.studies.suite import format_seeded_suite

        print(format_seeded_suite(seeded))
        print(pass_line(rows))
    else:
        print(format_suite_table(rows))
    return 0
