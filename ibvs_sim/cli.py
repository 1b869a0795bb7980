"""The ``ibvs-sim`` command line.

Every failure a user can cause (a bad flag, an unknown name, an invalid scenario, no GL
backend) ends with one line on stderr, ``ibvs-sim: error: ...``, and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ibvs_sim.errors import IbvsSimError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line (no usage dump) and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"ibvs-sim: error: {message} (see 'ibvs-sim --help')\n")
        raise SystemExit(EXIT_USAGE)


def _cmd_render(args: argparse.Namespace) -> int:
    from ibvs_sim.snapshot import render_snapshot

    info = render_snapshot(Path(args.out))
    if args.json:
        print(json.dumps(info))
    else:
        k = info["intrinsics"]
        print(f"wrote {info['rgb_png']} and {info['depth_png']}")
        print(
            f"camera '{info['camera']}': {k['width']}x{k['height']} px, "
            f"fx={k['fx']:.2f} fy={k['fy']:.2f} cx={k['cx']:.2f} cy={k['cy']:.2f}"
        )
        print(f"tag corners (px): {info['tag_corners_px']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (one subcommand per job)."""
    parser = _Parser(
        prog="ibvs-sim",
        description="Image-based visual servoing of a simulated UR3 with fuzzy adaptive MPC.",
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("render", help="render the default scene from the wrist camera")
    p.add_argument("--out", default="ibvs_render", help="output folder (default: ibvs_render)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["render"])
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except IbvsSimError as exc:
        sys.stderr.write(f"ibvs-sim: error: {exc}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("ibvs-sim: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
