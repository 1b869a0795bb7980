"""Options and outputs shared by ``ibvs-sim run``, ``compare`` and ``track``: the episode
arguments, the ``--record`` file and the ``--video`` file."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args


def run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``run_job`` keywords of ``--oracle``, ``--seed`` and ``--duration``."""
    return {
        "oracle": True if args.oracle else None,
        "seed": args.seed,
        "duration_s": args.duration,
    }


def recording(path: str | None, controllers: Sequence[str]) -> AbstractContextManager[Any]:
    """The ``--record`` file for these controllers' episodes (a no-op context without one)."""
    if not path:
        return nullcontext()
    from ibvs_sim.record.recording import Recording

    return Recording(path, controllers)


def check_video(path: str | None) -> None:
    """Refuse a ``--video`` file that cannot be written, before anything runs."""
    if path:
        from ibvs_sim.video.writer import check_video_path

        check_video_path(path)


def video_file(
    path: str | None, controllers: Sequence[str], scenario: Any
) -> AbstractContextManager[Any]:
    """The ``--video`` file for these controllers' episodes (a no-op context without one)."""
    if not path:
        return nullcontext()
    from ibvs_sim.video.writer import VideoComposer

    return VideoComposer(path, controllers, fps=1.0 / scenario.controller.Ts)


def run_recorded(args: argparse.Namespace, scenario: Any, ctrl: Any) -> tuple[Any, dict[str, Any]]:
    """One episode of the resolved controller ``ctrl`` with the command line's episode
    options, ``--plots``, ``--record`` and ``--video``: ``(trajectory, summary)``."""
    from ibvs_sim.studies.episode import run_job

    with (
        recording(args.record, [ctrl.name]) as rec,
        video_file(args.video, [ctrl.name], scenario) as video,
    ):
        return run_job(
            scenario,
            ctrl.spec,
            **run_options(args),
            plots=Path(args.plots) if args.plots else None,
            recording=rec,
            video=video,
        )


def add_episode_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario", nargs="?", default="test1", help="built-in name or TOML path (default: test1)"
    )
    cli_args.add_oracle(p)
    cli_args.add_seed(p, "sensor-noise seed (default: the scenario's)")
    cli_args.add_duration(p)
    cli_args.add_json_and_plots(p, "write PNG figures into DIR")
    add_record_and_video(p)


def add_record_and_video(p: argparse.ArgumentParser) -> None:
    """``--record FILE.rrd`` and ``--video FILE.mp4`` of an episode."""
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
