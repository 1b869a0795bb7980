"""``ibvs-sim suite [DIR]``: every task of a suite with several controllers (see ibvs_sim.suite)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from ibvs_sim import cli_args

HELP = """\
Run every task (*.toml) of a suite folder (default: the shipped generality suite) with
each controller, and print one row per task and controller: converged (< 1 px), settle
time below 1 px, visibility violation (px), the measured camera speed and acceleration as
a ratio of their bounds (largest component; linear and angular separately), whether it
stalled ('-' when the trajectory has no stall field) and whether it passes (converged,
no violation, speed <= 1.02x and acceleration <= 1.15x the bounds; a task whose target
moves passes on tracking instead of convergence: mean error <= 2 px from the motion's
start, the tag in view). The last line is "N of M runs pass"."""


def register(subparsers: Any) -> None:
    """Add ``suite`` to the ``ibvs-sim`` command line."""
    from ibvs_sim.suite import SUITE_CONTROLLERS

    p = subparsers.add_parser("suite", help="the generality suite: many tasks x controllers")
    p.description = HELP
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "folder", nargs="?", default=None, metavar="DIR", help="suite folder (default: built-in)"
    )
    p.add_argument(
        "--controllers",
        nargs="+",
        type=cli_args.controller_name,
        default=list(SUITE_CONTROLLERS),
        metavar="C",
        help=f"controllers to run (default: {' '.join(SUITE_CONTROLLERS)})",
    )
    p.add_argument("--tasks", nargs="+", default=None, metavar="NAME", help="only these tasks")
    p.add_argument(
        "--oracle", action="store_true", help="exact projected features instead of rendering"
    )
    p.add_argument(
        "--duration", type=cli_args.positive_float, default=None, help="simulated seconds"
    )
    p.add_argument(
        "--workers",
        type=cli_args.positive_int,
        default=None,
        metavar="N",
        help="run tasks in a pool of N processes (default: one after another here)",
    )
    cli_args.add_json_and_plots(p, "run figures into DIR/TASK/C/")
    cli_args.add_output_dir(p, "--save", "trajectories into DIR/TASK__C.npz")
    cli_args.add_output_dir(
        p, "--video", "one video per run into DIR/TASK__C.mp4 (wrist and overview views)"
    )
    p.set_defaults(func=_cmd_suite)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _cmd_suite(args: argparse.Namespace) -> int:
    from ibvs_sim.errors import ScenarioError
    from ibvs_sim.progress import ProgressBar
    from ibvs_sim.suite import format_suite_table, run_suite, suite_files

    files = suite_files(args.folder)
    if args.tasks:
        known = {f.stem: f for f in files}
        missing = [t for t in args.tasks if t not in known]
        if missing:
            raise ScenarioError(
                f"unknown suite task(s) {', '.join(missing)}; known: {', '.join(known)}"
            )
        files = [known[t] for t in args.tasks]
    rows = run_suite(
        files,
        args.controllers,
        oracle=args.oracle,
        workers=args.workers,
        plots=Path(args.plots) if args.plots else None,
        save=Path(args.save) if args.save else None,
        video=Path(args.video) if args.video else None,
        duration_s=args.duration,
        progress=ProgressBar("suite"),
    )
    n = sum(1 for r in rows if r["passed"])
    if args.json:
        out = {
            "rows": [{k: _clean(v) for k, v in r.items()} for r in rows],
            "passed": n,
            "runs": len(rows),
        }
        print(json.dumps(out))
    else:
        print(format_suite_table(rows))
    return 0
