"""The ``ibvs-sim`` command line.

Every failure a user can cause (a bad flag, an unknown name, an invalid scenario, no GL
backend) ends with one line on stderr, ``ibvs-sim: error: ...``, and exit status 2.
Ctrl-C ends a command with status 130, SIGTERM (``timeout``, batch schedulers) with 143;
both close open recordings with their status "interrupted".
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from ibvs_sim import __version__, cli_args
from ibvs_sim.errors import IbvsSimError
from ibvs_sim.signals import EXIT_SIGTERM, Terminated, sigterm_as_interrupt

EXIT_USAGE = 2

#: Modules that add a subcommand: each has ``register(subparsers)`` which adds its parser
#: and sets ``func`` (taking the parsed namespace, returning the exit status).
EXTRA_COMMANDS: tuple[str, ...] = (
    "ibvs_sim.commands.sweep",
    "ibvs_sim.replay",
    "ibvs_sim.bench",
    "ibvs_sim.tracking",
    "ibvs_sim.commands.workspace",
    "ibvs_sim.commands.suite",
)


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line (no usage dump) and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"ibvs-sim: error: {message} (see 'ibvs-sim --help')\n")
        raise SystemExit(EXIT_USAGE)


def _cmd_render(args: argparse.Namespace) -> int:
    from ibvs_sim.snapshot import render_snapshot

    scenario = None
    if args.scenario is not None:
        from ibvs_sim.scenario import load_scenario

        scenario = load_scenario(args.scenario)
    info = render_snapshot(Path(args.out), scenario=scenario, camera=args.camera)
    if args.json:
        print(json.dumps(info))
    else:
        k = info["intrinsics"]
        print(f"wrote {info['rgb_png']} and {info['depth_png']}")
        lo, hi = info["depth_range_m"]
        print(f"depth colour bar: {lo:.3f} to {hi:.3f} m")
        print(
            f"camera '{info['camera']}': {k['width']}x{k['height']} px, "
            f"fx={k['fx']:.2f} fy={k['fy']:.2f} cx={k['cx']:.2f} cy={k['cy']:.2f}"
        )
        print(f"tag corners (px): {info['tag_corners_px']}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from ibvs_sim.jobs import run_job
    from ibvs_sim.scenario import load_scenario

    _check_video(args.video)
    scenario = load_scenario(args.scenario)
    plots = Path(args.plots) if args.plots else None
    with (
        _recording(args.record, [args.controller]) as rec,
        _video(args.video, [args.controller], scenario) as video,
    ):
        tr, summary = run_job(
            scenario,
            args.controller,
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
    from ibvs_sim.recording import Recording

    return Recording(path, controllers)


def _check_video(path: str | None) -> None:
    """Refuse a ``--video`` file that cannot be written, before anything runs."""
    if path:
        from ibvs_sim.video import check_video_path

        check_video_path(path)


def _video(
    path: str | None, controllers: Sequence[str], scenario: Any
) -> AbstractContextManager[Any]:
    """The ``--video`` file for these controllers' episodes (a no-op context without one)."""
    if not path:
        return nullcontext()
    from ibvs_sim.video import VideoComposer

    return VideoComposer(path, controllers, fps=1.0 / scenario.controller.Ts)


def _cmd_compare(args: argparse.Namespace) -> int:
    from ibvs_sim.jobs import COMPARE_CONTROLLERS, compare_summary, compare_table, run_job
    from ibvs_sim.scenario import load_scenario

    if args.seeds is not None:
        return _cmd_compare_seeds(args)
    _check_video(args.video)
    scenario = load_scenario(args.scenario)
    results = {}
    trajectories = {}
    with (
        _recording(args.record, COMPARE_CONTROLLERS) as rec,
        _video(args.video, COMPARE_CONTROLLERS, scenario) as video,
    ):
        for name in COMPARE_CONTROLLERS:
            plots = Path(args.plots) / name if args.plots else None
            tr, _ = run_job(
                scenario,
                name,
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
        from ibvs_sim.compare_plots import save_compare_plots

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
    """``compare --seeds N``: every controller on N noise seeds, with statistics."""
    from ibvs_sim.errors import ConfigError
    from ibvs_sim.jobs import COMPARE_CONTROLLERS
    from ibvs_sim.progress import ProgressBar
    from ibvs_sim.scenario import load_scenario
    from ibvs_sim.seeded import run_seeds, seed_list, seeded_summary, seeded_table

    for flag in ("record", "video", "plots"):
        if getattr(args, flag):
            raise ConfigError(f"--{flag} records one episode per controller; not with --seeds")
    controllers = list(COMPARE_CONTROLLERS)
    if args.reference not in controllers:
        raise ConfigError(
            f"--reference {args.reference!r} is not compared; choose one of "
            f"{', '.join(controllers)}"
        )
    scenario = load_scenario(args.scenario)
    seeds = seed_list(scenario.seed if args.seed is None else args.seed, args.seeds)
    oracle = True if args.oracle else None
    bar = ProgressBar(f"compare {scenario.name}", unit="episode")
    try:
        runs = run_seeds(
            scenario,
            controllers,
            seeds,
            oracle=oracle,
            duration_s=args.duration,
            workers=args.workers or (os.cpu_count() or 1),
            progress=bar,
        )
    finally:
        bar.close()
    used_oracle = bool(args.oracle) or scenario.sensor.source == "oracle"
    summary = seeded_summary(scenario.name, runs, seeds, args.reference, oracle=used_oracle)
    if args.json:
        print(json.dumps(summary))
    else:
        print(seeded_table(summary))
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ibvs_sim.scenario import builtin_scenarios, load_scenario

    for name, path in builtin_scenarios().items():
        print(f"{name:<12} {load_scenario(path).description}")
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


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (one subcommand per job)."""
    parser = _Parser(
        prog="ibvs-sim",
        description="Image-based visual servoing of a simulated UR3 with fuzzy adaptive MPC.",
    )
    parser.add_argument("--version", action="version", version=f"ibvs-sim {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("run", help="run one scenario with one controller (the default job)")
    _add_episode_args(p)
    p.add_argument(
        "--controller",
        type=cli_args.controller_name,
        default="fampc",
        help="fampc (default), mpc-l, mpc-h, ibvs or nmpc",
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
    p.add_argument(
        "--seeds",
        type=cli_args.positive_int,
        default=None,
        metavar="N",
        help="run every controller on N noise seeds (from --seed or the scenario's) and "
        "print each metric's mean and 95 %% interval and paired tests",
    )
    p.add_argument(
        "--reference",
        type=cli_args.controller_name,
        default="fampc",
        help="with --seeds: the controller the others are paired with (default: fampc)",
    )
    p.add_argument(
        "--workers",
        type=cli_args.positive_int,
        default=None,
        metavar="W",
        help="with --seeds: episodes in a pool of W processes (default: the CPU count)",
    )
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)

    for name in EXTRA_COMMANDS:
        importlib.import_module(name).register(sub)

    p = sub.add_parser("render", help="render a scene from the wrist or overview camera")
    p.add_argument(
        "--out",
        type=cli_args.output_dir,
        default="ibvs_render",
        help="output folder (default: ibvs_render)",
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="render this scenario's start (built-in name or TOML path; default: the "
        "default scene)",
    )
    p.add_argument(
        "--camera",
        choices=("wrist", "overview"),
        default="wrist",
        help="view to render (default: wrist)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    try:
        # MuJoCo first, through the package's GL guard: a broken backend is one line too.
        importlib.import_module("ibvs_sim.sim").backend.check_backend()
        parser = build_parser()
    except IbvsSimError as exc:
        sys.stderr.write(f"ibvs-sim: error: {exc}\n")
        return EXIT_USAGE
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["run"])
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        with sigterm_as_interrupt():
            return func(args)
    except IbvsSimError as exc:
        sys.stderr.write(f"ibvs-sim: error: {exc}\n")
        return EXIT_USAGE
    except Terminated:
        sys.stderr.write("ibvs-sim: terminated (SIGTERM)\n")
        return EXIT_SIGTERM
    except KeyboardInterrupt:
        sys.stderr.write("ibvs-sim: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader of our stdout went away (e.g. `| head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
