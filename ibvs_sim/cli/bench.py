"""``ibvs-sim bench``: FAMPC against NMPC on the same recorded problems (see
:mod:`ibvs_sim.bench.controllers`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args

# command line ------------------------------------------------------------------------


def _cmd_bench(args: argparse.Namespace) -> int:
    from ibvs_sim.bench.controllers import format_summary, run_bench
    from ibvs_sim.experiment.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    res = run_bench(
        scenario,
        args.n,
        oracle=not args.rendered,
        duration_s=args.duration,
        seed=args.seed,
        controller=args.controller,
    )
    summary = res.summary()
    if args.save:
        res.save(args.save)
    if args.plots:
        from ibvs_sim.bench.plots import save_bench_plots

        save_bench_plots(res, Path(args.plots))
    return cli_args.print_report(args, summary, format_summary(summary))


def register(subparsers: Any) -> None:
    """Add ``bench`` to the ``ibvs-sim`` command line."""
    p = subparsers.add_parser(
        "bench", help="time FAMPC and NMPC on the same recorded problems (Sec. 4.4)"
    )
    p.add_argument("scenario", nargs="?", default="test1", help="run to record (default: test1)")
    cli_args.add_controller(
        p,
        "nmpc",
        "the controller timed against FAMPC (default: nmpc): " + cli_args.CONTROLLER_SPEC_HELP,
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
    p.set_defaults(func=_cmd_bench)
