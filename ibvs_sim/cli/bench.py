"""``ibvs-sim bench``: FAMPC against NMPC on the same recorded problems (see
:mod:`ibvs_sim.bench.controllers`); ``ibvs-sim bench loop``: where a control period's
time goes (see :mod:`ibvs_sim.bench.loop`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args

# command line ------------------------------------------------------------------------


#: The first positional argument that picks the loop's per-stage timing.
LOOP = "loop"


def _cmd_bench(args: argparse.Namespace) -> int:
    from ibvs_sim.core.errors import ConfigError

    if args.target == LOOP:
        return _cmd_bench_loop(args)
    if args.scenario is not None:
        raise ConfigError(
            f"bench takes one scenario, got {args.target!r} and {args.scenario!r} "
            f"(the per-stage timing of the loop is 'bench {LOOP} SCENARIO')"
        )
    from ibvs_sim.bench.controllers import format_summary, run_bench
    from ibvs_sim.experiment.scenario import load_scenario

    scenario = load_scenario(args.target or "test1", robot=args.robot)
    controller = args.controller or "nmpc"
    res = run_bench(scenario, args.n, **_run_options(args), seed=args.seed, controller=controller)
    summary = res.summary()
    if args.save:
        res.save(args.save)
    if args.plots:
        from ibvs_sim.bench.plots import save_bench_plots

        save_bench_plots(res, Path(args.plots))
    return cli_args.print_report(args, summary, format_summary(summary))


def _run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The recorded run's options both benches take: features and duration."""
    return {"oracle": not args.rendered, "duration_s": args.duration}


def _cmd_bench_loop(args: argparse.Namespace) -> int:
    from ibvs_sim.bench.loop import format_loop_summary, run_loop_bench
    from ibvs_sim.control.resolve import check_controllers
    from ibvs_sim.experiment.scenario import load_scenario

    scenario = load_scenario(args.scenario or "test1", robot=args.robot)
    if args.seed is not None:
        scenario = scenario.replace(seed=args.seed)
    (ctrl,) = check_controllers(
        [args.controller or "fampc"], [(scenario.controller, scenario.intrinsics)]
    )
    res = run_loop_bench(scenario, ctrl.spec, **_run_options(args), repeat=args.repeat)
    summary = res.summary()
    return cli_args.print_report(args, summary, format_loop_summary(summary))


def register(subparsers: Any) -> None:
    """Add ``bench`` to the ``ibvs-sim`` command line."""
    p = subparsers.add_parser(
        "bench", help="time FAMPC and NMPC on the same recorded problems (Sec. 4.4)"
    )
    p.add_argument(
        "target",
        nargs="?",
        default=None,
        metavar="SCENARIO | loop",
        help=f"run to record (default: test1); '{LOOP} [SCENARIO]': time the loop's stages",
    )
    p.add_argument("scenario", nargs="?", default=None, help=argparse.SUPPRESS)
    p.add_argument(
        "--controller",
        type=cli_args.controller_spec,
        default=None,
        metavar="SPEC",
        help="the controller timed against FAMPC (default: nmpc; with loop: the loop's "
        "controller, default fampc): " + cli_args.CONTROLLER_SPEC_HELP,
    )
    p.add_argument(
        "--repeat",
        type=cli_args.positive_int,
        default=3,
        help="with loop: runs, the first a warm-up when more than one (default 3)",
    )
    p.add_argument(
        "--n", type=cli_args.positive_int, default=5000, help="solves per controller (default 5000)"
    )
    cli_args.add_json_and_plots(p, "write the Fig. 14 analogue")
    cli_args.add_save_npz(p, "save the per-solve records")
    cli_args.add_duration(p, "recorded run length (s)")
    p.add_argument(
        "--rendered", action="store_true", help="record from rendered features (default: exact)"
    )
    cli_args.add_seed(p, "sensor-noise seed of the recording")
    cli_args.add_robot_option(p)
    p.set_defaults(func=_cmd_bench)
