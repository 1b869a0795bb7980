"""``ibvs-sim replay``: open a recording in the viewer, or print its metrics, redraw its
figures or write its video from the recording alone."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ibvs_sim.cli import args as cli_args
from ibvs_sim.core.errors import ConfigError

if TYPE_CHECKING:
    from ibvs_sim.record.replay import RecordedEpisode, RecordingContents


def _display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _viewer_command(path: Path) -> list[str]:
    exe = shutil.which("rerun")
    if exe is None:
        cand = Path(sys.executable).with_name("rerun")
        exe = str(cand) if cand.exists() else None
    if exe is None:
        raise ConfigError("the rerun viewer ('rerun' from rerun-sdk) is not on PATH")
    return [exe, str(path)]


def _summaries(contents: RecordingContents) -> dict[str, dict[str, Any]]:
    import numpy as np

    from ibvs_sim.experiment.summary import run_summary

    out: dict[str, dict[str, Any]] = {}
    for c, ep in contents.episodes.items():
        if ep.trajectory is not None:
            s = {
                k: None if isinstance(v, float) and not np.isfinite(v) else v
                for k, v in run_summary(ep.trajectory).items()
            }
            s["status"] = ep.status
            s["steps"] = ep.n_steps
            out[c] = s
    return out


def _print_summary(contents: RecordingContents) -> None:
    """Each recorded episode's status and its table of metrics (as ``ibvs-sim run``)."""
    from ibvs_sim.experiment.summary import run_summary
    from ibvs_sim.studies.episode import run_table

    if contents.name:
        print(f"recording: {contents.name}")
    for c, ep in contents.episodes.items():
        why = f" ({ep.detail})" if ep.detail else ""
        print(f"{c}: {ep.status}, {ep.n_steps} steps{why}")
        if ep.trajectory is not None:
            print(run_table(ep.trajectory, run_summary(ep.trajectory)))
    if contents.truncated:
        print("(the file ends mid-message: the writer was killed)")


def _alpha_fn(ep: RecordedEpisode) -> Any:
    """The fuzzy weight table of a recorded FAMPC episode (None if it cannot be rebuilt)."""
    from dataclasses import fields

    from ibvs_sim.control.config import ControllerConfig
    from ibvs_sim.control.fuzzy import FuzzyAlphaTable
    from ibvs_sim.control.resolve import has_alpha_surface

    if not has_alpha_surface(ep.controller):
        return None

    raw = ep.setup.get("controller_config", {})
    known = {f.name for f in fields(ControllerConfig)}
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items() if k in known}
    try:
        return FuzzyAlphaTable.from_config(ControllerConfig(**kw))
    except Exception:  # a config written by another version: skip only the surface
        return None


def cmd_replay(args: argparse.Namespace) -> int:
    """``ibvs-sim replay``: viewer, summary, figures or video of a recording."""
    from ibvs_sim.record.replay import read_recording

    if args.video:
        from ibvs_sim.video.writer import check_video_path

        check_video_path(args.video)
    contents = read_recording(args.file)
    if not any(ep.trajectory is not None for ep in contents.episodes.values()):
        ended = ", ".join(f"{c}: {ep.status}" for c, ep in contents.episodes.items())
        raise ConfigError(
            f"{args.file!r} holds no recorded step ({ended or 'no episode started'}); "
            "the run stopped before its first control step, so there is nothing to replay"
        )
    viewer = not (args.summary or args.json or args.plots or args.video)
    if viewer and not _display_available():
        # nothing to show the viewer on: the metrics, and how to open the viewer elsewhere
        _print_summary(contents)
        sys.stderr.write(
            "ibvs-sim: no display (DISPLAY and WAYLAND_DISPLAY are unset), so no viewer: "
            f"the metrics above come from the recording; run 'rerun {args.file}' where "
            "there is a display, or use --plots DIR or --video FILE.mp4 here\n"
        )
        return 0
    if args.json:
        summaries = _summaries(contents)
        print(json.dumps(summaries if len(summaries) != 1 else next(iter(summaries.values()))))
    elif args.summary:
        _print_summary(contents)
    if args.plots:
        from ibvs_sim.plots.episode import save_run_plots

        eps = [ep for ep in contents.episodes.values() if ep.trajectory is not None]
        for ep in eps:
            out = Path(args.plots) / ep.controller if len(eps) > 1 else Path(args.plots)
            save_run_plots(ep.trajectory, out, alpha_fn=_alpha_fn(ep))
        if not args.json:
            print(f"{'plots':>24}: {args.plots}")
    if args.video:
        from ibvs_sim.video.replay import write_replay_video

        n = write_replay_video(contents, args.video)
        if not args.json:
            print(f"{'video':>24}: {args.video} ({n} frames)")
    if not viewer:
        return 0
    return subprocess.call(_viewer_command(Path(args.file)))


def register(subparsers: Any) -> None:
    """Add ``replay`` to the ``ibvs-sim`` subcommands."""
    p = subparsers.add_parser(
        "replay", help="open a run recording (.rrd) in the viewer, or summarize / plot it"
    )
    p.add_argument("file", metavar="FILE.rrd", help="a recording written with --record")
    p.add_argument(
        "--summary", action="store_true", help="print the metrics computed from the recording"
    )
    cli_args.add_json_and_plots(
        p, "redraw the run's figures", json_help="print the summary as one JSON object"
    )
    p.add_argument(
        "--video",
        default=None,
        metavar="FILE.mp4",
        help="write the run's video from the recording (wrist images, features, overview)",
    )
    p.set_defaults(func=cmd_replay)
