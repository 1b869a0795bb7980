"""``ibvs-sim run``: one closed-loop episode and its metrics (the default job)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args
from ibvs_sim.cli.episode_options import add_episode_args, check_video, run_recorded


def _cmd_run(args: argparse.Namespace) -> int:
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.experiment.summary import JOINTS_KEY, WINDOWS_CUT_KEY, joints, windows_cut
    from ibvs_sim.studies.episode import run_table, window_warnings

    check_video(args.video)
    scenario = load_scenario(args.scenario, robot=args.robot, camera=args.camera)
    (ctrl,) = check_controllers([args.controller], [(scenario.controller, scenario.intrinsics)])
    plots = Path(args.plots) if args.plots else None
    tr, summary = run_recorded(args, scenario, ctrl)
    if args.save:
        tr.save(args.save)
    for line in window_warnings({ctrl.name: tr}):
        sys.stderr.write(f"ibvs-sim: {line}\n")
    if args.json:
        jm = joints(tr)
        print(
            json.dumps(
                {
                    **summary,
                    WINDOWS_CUT_KEY: list(windows_cut(tr)),
                    JOINTS_KEY: None if jm is None else jm.as_dict(),
                }
            )
        )
    else:
        print(run_table(tr, summary))
        for label, path in (("plots", plots), ("recording", args.record), ("video", args.video)):
            if path:
                print(f"{label}: {path}")
        if args.save:
            print(f"trajectory: {args.save}")
    return 0


def register(sub: Any) -> None:
    """Add ``run`` to the ``ibvs-sim`` subcommands."""
    p = sub.add_parser("run", help="run one scenario with one controller (the default job)")
    add_episode_args(p)
    cli_args.add_controller(p, "fampc")
    cli_args.add_save_npz(p, "save the trajectory")
    cli_args.add_robot_option(p)
    cli_args.add_camera_option(p)
    p.set_defaults(func=_cmd_run)
