"""``ibvs-sim workspace [SCENARIO]``: which viewing poses of the tag the arm reaches.

See :mod:`ibvs_sim.experiment.workspace` for the grid, the branches and the reachability rules.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from ibvs_sim.cli import args as cli_args

HELP = """\
For the scenario's set-up (tag pose, robot base, IK seed), solve every camera pose that
looks at the tag centre over depth 0.15-0.6 m x rotation about the optical axis
-180..180 deg x tilt 0-40 deg toward the tag's +x, +y, -x, -y, on every IK branch, by
continuation from the reference pose (depth nearest the goal's, roll 0, tilt 0). Prints,
per branch, the reachable share of the grid and of the envelope (depth 0.15-0.45 m,
tilt <= 30 deg), the share with manipulability >= 2x the IK threshold, the largest fully
good box, the smallest manipulability and joint-limit margin. The scenario's own branch
(from robot.q_seed) is listed first and drawn with --plots."""

#: The envelope a set-up should cover: depth range (m) and largest tilt (deg).
ENVELOPE = {"min_depth_m": 0.15, "max_depth_m": 0.45, "max_tilt_deg": 30.0}


def register(subparsers: Any) -> None:
    """Add ``workspace`` to the ``ibvs-sim`` command line."""
    p = subparsers.add_parser(
        "workspace", help="reachable camera poses around the tag, manipulability, joint margins"
    )
    p.description = HELP
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "scenario", nargs="?", default="test1", help="built-in name or TOML path (default: test1)"
    )
    cli_args.add_json_and_plots(p, "write PNG maps into DIR")
    cli_args.add_robot_option(p)
    p.set_defaults(func=_cmd_workspace)


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)


def workspace_report(scenario: Any, progress: Any = None) -> tuple[Any, dict[str, Any]]:
    """Analyse a scenario's set-up: ``(WorkspaceResult, JSON-ready summary)``."""
    from ibvs_sim.experiment.setup_pose import camera_pose_for_features, target_pose
    from ibvs_sim.experiment.workspace import (
        analyse_workspace,
        branch_summary,
        envelope_mask,
        measured_envelope,
    )

    T_world_tag = target_pose(scenario.target)
    ref_depth = float(camera_pose_for_features(scenario, scenario.desired_px)[2, 3])
    thr = scenario.ik.manipulability_threshold
    res = analyse_workspace(
        T_world_tag,
        np.asarray(scenario.robot.q_seed),
        threshold=thr,
        ref_depth_m=abs(ref_depth),
        progress=progress,
        robot=scenario.robot.model,
    )
    full = np.ones(res.grid.shape, dtype=bool)
    env = envelope_mask(
        res.grid, ENVELOPE["max_depth_m"], ENVELOPE["max_tilt_deg"], ENVELOPE["min_depth_m"]
    )
    rows = []
    for i, bm in enumerate(res.branches):
        g_all = branch_summary(res, bm, full)
        g_env = branch_summary(res, bm, env)
        rows.append(
            {
                "branch": i,
                "label": bm.label,
                "from_q_seed": i == 0,
                "q_root": [round(float(x), 4) for x in bm.q_root],
                "grid_reachable": _num(g_all["reachable"]),
                "grid_good": _num(g_all["good"]),
                "envelope_reachable": _num(g_env["reachable"]),
                "envelope_good": _num(g_env["good"]),
                "envelope_min_manipulability": _num(g_env["min_manipulability"]),
                "envelope_min_margin_rad": _num(g_env["min_margin_rad"]),
                "max_manipulability": _num(float(np.nanmax(bm.manipulability)))
                if bm.reachable.any()
                else None,
                "good_box": {
                    k: (_num(v) if isinstance(v, float) else v)
                    for k, v in measured_envelope(res, bm).items()
                },
            }
        )
    g = res.grid
    info = {
        "scenario": scenario.name,
        "tag_position_m": list(scenario.target.position_m),
        "tag_rpy_deg": list(scenario.target.rpy_deg),
        "q_seed": list(scenario.robot.q_seed),
        "manipulability_threshold": thr,
        "reference_depth_m": res.ref_depth_m,
        "grid": {
            "depths_m": list(g.depths_m),
            "rolls_deg": [float(x) for x in g.rolls_deg],
            "tilts_deg": list(g.tilts_deg),
            "directions_deg": list(g.directions_deg),
        },
        "envelope": ENVELOPE,
        "branches": rows,
    }
    return res, info


def format_report(info: dict[str, Any]) -> str:
    """Human-readable lines of :func:`workspace_report`'s summary."""
    e = info["envelope"]
    lines = [
        f"scenario {info['scenario']}: tag at {info['tag_position_m']} m, "
        f"rpy {info['tag_rpy_deg']} deg, q_seed {info['q_seed']}",
        f"reference depth {info['reference_depth_m']:.3f} m; manipulability threshold "
        f"{info['manipulability_threshold']:g} (good: >= 2x); envelope depth "
        f"{e['min_depth_m']}-{e['max_depth_m']} m, tilt <= {e['max_tilt_deg']:g} deg",
    ]
    hdr = (
        f"{'branch':<32} {'grid reach':>10} {'grid good':>9} {'env reach':>9} {'env good':>8} "
        f"{'env min M':>9} {'env min margin':>14}  largest good box"
    )
    lines.append(hdr)

    def f(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    for r in info["branches"]:
        name = ("* " if r["from_q_seed"] else "  ") + r["label"]
        b = r["good_box"]
        box = (
            "none"
            if b["max_tilt_deg"] is None
            else f"depth {b['min_depth_m']:.2f}-{b['max_depth_m']:.2f} m, "
            f"tilt <= {b['max_tilt_deg']:g} deg"
        )
        lines.append(
            f"{name:<32} {f(r['grid_reachable'], '10.1%')} {f(r['grid_good'], '9.1%')} "
            f"{f(r['envelope_reachable'], '9.1%')} {f(r['envelope_good'], '8.1%')} "
            f"{f(r['envelope_min_manipulability'], '9.4f')} "
            f"{f(r['envelope_min_margin_rad'], '14.2f')}  {box}"
        )
    lines.append("* the scenario's branch (from robot.q_seed); q_root per branch in --json")
    if info["branches"]:
        spans = info["branches"][0]["good_box"]["by_tilt"]
        text = "; ".join(f"tilt <= {t:g} deg: depth {a:.2f}-{b:.2f} m" for t, a, b in spans)
        lines.append("scenario's branch, good at every roll and direction: " + (text or "nowhere"))
    return "\n".join(lines)


def _cmd_workspace(args: argparse.Namespace) -> int:
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.plots.workspace import save_workspace_plots
    from ibvs_sim.utils.progress import ProgressBar

    scenario = load_scenario(args.scenario, robot=args.robot)
    res, info = workspace_report(scenario, progress=ProgressBar("workspace"))
    if args.plots:
        info["plots"] = [str(p) for p in save_workspace_plots(res, Path(args.plots))]
    return cli_args.print_report(args, info, format_report(info))
