"""``ibvs-sim track``: moving-target tracking indices and figures (see
:mod:`ibvs_sim.studies.tracking`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args
from ibvs_sim.cli.episode_options import (
    add_record_and_video,
    check_video,
    run_options,
    run_recorded,
)

# command line ------------------------------------------------------------------------


def _window_start(args: argparse.Namespace, scenario: Any) -> float:
    """The tracking window's start (s), refused before any run when the run ends before it."""
    from ibvs_sim.studies.tracking import checked_window_start

    return checked_window_start(scenario, args.start, args.duration)


def _cmd_compare_feedforward(args: argparse.Namespace, scenario: Any) -> int:
    from ibvs_sim.control.protocol import uses_feedforward
    from ibvs_sim.control.resolve import resolve_controller
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.plots.tracking import save_tracking_plots
    from ibvs_sim.studies.episode import run_job
    from ibvs_sim.studies.tracking import (
        compare_entry,
        format_feedforward_table,
        tracking_metrics,
        with_feedforward,
    )

    factory = resolve_controller(args.controller)
    name = factory.name
    if not uses_feedforward(factory.build(scenario.controller, scenario.intrinsics)):
        raise ConfigError(
            f"controller {name!r} has no feed-forward to compare (see uses_feedforward in "
            "'Your own controller')"
        )
    start = _window_start(args, scenario)
    size = (scenario.intrinsics.width, scenario.intrinsics.height)
    out: dict[str, Any] = {"scenario": scenario.name, "controller": name}
    for label, on in (("without", False), ("with", True)):
        sc = with_feedforward(scenario, on)
        plots = Path(args.plots) / f"{label}_feedforward" if args.plots else None
        tr, summary = run_job(
            sc,
            args.controller,
            **run_options(args),
            plots=plots,
        )
        tm = tracking_metrics(tr, start, size)
        if plots is not None:
            save_tracking_plots(tr, start, plots)
        out[label] = compare_entry(summary, tm, sc)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{scenario.name} / {name}: tracking from t = {start:g} s")
        print(format_feedforward_table(out["without"], out["with"]))
        if args.plots:
            print(f"plots: {args.plots}")
    return 0


def _cmd_track(args: argparse.Namespace) -> int:
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.plots.tracking import save_tracking_plots
    from ibvs_sim.studies.tracking import tracking_metrics

    if args.compare_feedforward and (args.record or args.video):
        raise ConfigError("--record and --video film one episode; not with --compare-feedforward")
    check_video(args.video)
    scenario = load_scenario(args.scenario, robot=args.robot, camera=args.camera)
    (ctrl,) = check_controllers([args.controller], [(scenario.controller, scenario.intrinsics)])
    start = _window_start(args, scenario)
    if args.compare_feedforward:
        return _cmd_compare_feedforward(args, scenario)
    tr, summary = run_recorded(args, scenario, ctrl)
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
        for label, path in (
            ("plots", args.plots),
            ("recording", args.record),
            ("video", args.video),
        ):
            if path:
                print(f"{label:>24}: {path}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``track`` to the ``ibvs-sim`` command line."""
    p = subparsers.add_parser(
        "track", help="track a moving target (default scenario: moving); Fig. 13"
    )
    p.add_argument(
        "scenario", nargs="?", default="moving", help="built-in name or TOML path (default: moving)"
    )
    cli_args.add_controller(p, "fampc")
    cli_args.add_oracle(p)
    cli_args.add_seed(p, "sensor-noise seed")
    cli_args.add_duration(p)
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
    add_record_and_video(p)
    cli_args.add_robot_option(p)
    cli_args.add_camera_option(p)
    p.set_defaults(func=_cmd_track)
