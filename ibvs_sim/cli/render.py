"""``ibvs-sim render``: the default scene or a scenario's start from the wrist or overview
camera (RGB and metric depth PNGs, the intrinsics and the tag corners)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ibvs_sim.cli import args as cli_args


def _cmd_render(args: argparse.Namespace) -> int:
    from ibvs_sim.plots.snapshot import render_snapshot

    scenario = None
    if args.scenario is not None:
        from ibvs_sim.experiment.scenario import load_scenario

        scenario = load_scenario(args.scenario, robot=args.robot)
    twist = None if args.camera_twist is None else tuple(args.camera_twist)
    info = render_snapshot(
        Path(args.out), scenario=scenario, camera=args.camera, camera_twist=twist, robot=args.robot
    )
    if args.json:
        print(json.dumps(info))
    else:
        k = info["intrinsics"]
        print(f"wrote {info['rgb_png']} and {info['depth_png']}")
        if "depth_npy" in info:
            print(f"depth (m, 0 = invalid): {info['depth_npy']}")
        lo, hi = info["depth_range_m"]
        print(f"depth colour bar: {lo:.3f} to {hi:.3f} m")
        print(
            f"camera '{info['camera']}' ({info['robot']}): {k['width']}x{k['height']} px, "
            f"fx={k['fx']:.2f} fy={k['fy']:.2f} cx={k['cx']:.2f} cy={k['cy']:.2f}"
        )
        print(f"tag corners (px): {info['tag_corners_px']}")
    return 0


def register(sub: Any) -> None:
    """Add ``render`` to the ``ibvs-sim`` subcommands."""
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
        "--robot",
        type=cli_args.robot_name,
        default=None,
        metavar="NAME",
        help=f"this arm ({', '.join(cli_args.ROBOT_NAMES)}): the scenario on it with its own "
        "default set-up, or without --scenario its default scene at its home posture",
    )
    p.add_argument(
        "--camera",
        choices=("wrist", "overview"),
        default="wrist",
        help="view to render (default: wrist)",
    )
    p.add_argument(
        "--camera-twist",
        type=float,
        nargs=6,
        metavar=("VX", "VY", "VZ", "WX", "WY", "WZ"),
        default=None,
        help="the wrist camera moves at this twist through the exposure and readout "
        "(m/s, rad/s, OpenCV camera frame)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (with the scenario's camera or a twist also "
        "tag_corners_distorted_px and depth_npy)",
    )
    p.set_defaults(func=_cmd_render)
