"""Write the generality suite's tasks: pixel coordinates projected from real camera poses.

Every task's ``initial_px`` (and, when the goal is not Table 3's, ``desired_px``) is the
exact pinhole projection of the four corners of a square tag of the scenario's side
(:func:`ibvs_sim.core.tag_geometry.corners_in_tag`) seen from a camera pose chosen relative to
the tag, so each task is consistent with a real square. A pose is given, in the tag frame,
as in :func:`ibvs_sim.experiment.workspace.viewing_pose` (the optical axis through the tag centre):

* ``scale``: the tag's size in the image relative to Table 3's goal (the camera sits at
  depth ``Z* / scale``, ``Z* = fx side / 120 px``), or ``depth_m`` directly;
* ``roll_deg``: rotation of the camera about its optical axis (0: the goal's orientation;
  the tag appears turned by ``-roll`` in the image);
* ``tilt_deg``, ``direction_deg``: the optical axis tilted from the tag normal, the camera
  displaced toward that side of the tag (a perspective, trapezoid view);
* ``center_px``: where the tag centre appears (the camera is translated in its own x-y
  plane), or ``near = (bound, px)``: the tag pushed until its outermost corner is ``px``
  inside that output bound (``left``, ``right``, ``top``, ``bottom``).

Every corner must lie inside the output bounds (``[controller]`` defaults); the tool
refuses a task otherwise. A task runs for 12 s, or longer when it turns far about the
optical axis (:func:`time_for_rotation`: 15 s for 180 deg). Run from the repository root:

    python tools/make_suite_task.py [--out scenarios/suite] [--only NAME ...] [--check]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.frames import inv_T, make_T, transform_points
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.workspace import viewing_pose

SIDE_M = 0.065
#: Table 3's goal: a 120 px square centred on the principal point, seen upright.
GOAL_PX = [[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]]
GOAL_DEPTH_M = PAPER_INTRINSICS.fx * SIDE_M / 120.0


@dataclass(frozen=True)
class View:
    """A camera pose relative to the tag (see the module docstring)."""

    scale: float = 1.0
    depth_m: float | None = None
    roll_deg: float = 0.0
    tilt_deg: float = 0.0
    direction_deg: float = 0.0
    center_px: tuple[float, float] = (320.0, 240.0)
    near: tuple[str, float] | None = None


@dataclass(frozen=True)
class Task:
    """One suite task: a start view, a goal view (None: Table 3's goal) and sensor changes."""

    name: str
    description: str
    start: View
    goal: View | None = None
    sensor: dict[str, float | int] = field(default_factory=dict)
    duration_s: float | None = None
    features_from: str | None = None
    #: The ``[target.motion]`` table (a moving target; empty: static).
    motion: dict[str, object] = field(default_factory=dict)
    #: ``[controller]`` settings other than the defaults (e.g. the horizons).
    controller: dict[str, float | int] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Simulated time (s): ``duration_s``, or :func:`time_for_rotation` of the turn."""
        if self.duration_s is not None:
            return self.duration_s
        goal_roll = 0.0 if self.goal is None else self.goal.roll_deg
        return time_for_rotation(abs(self.start.roll_deg - goal_roll))


#: Simulated time of a task that turns little (s), and what a large turn gets on top of
#: the turn at the angular speed bound (s).
BASE_DURATION_S = 12.0
SETTLE_ALLOWANCE_S = 4.0


def time_for_rotation(angle_deg: float) -> float:
    """A task's simulated time for a turn of ``angle_deg`` about the optical axis (s).

    The turn alone takes ``angle / w_max + w_max / a_ang`` at the angular bounds (10.97 s
    for 180 deg with the paper's), so a large turn gets that plus a settling allowance
    (:data:`SETTLE_ALLOWANCE_S`), rounded up to 0.5 s; never less than
    :data:`BASE_DURATION_S`.
    """
    c = ControllerConfig()
    turn = np.radians(angle_deg) / c.w_max + c.w_max / c.a_ang_max
    return max(BASE_DURATION_S, float(np.ceil(2.0 * (turn + SETTLE_ALLOWANCE_S)) / 2.0))


def project_view(view: View, side_m: float = SIDE_M) -> np.ndarray:
    """Pixels (4, 2) of the tag corners p1..p4 seen from ``view``."""
    K = PAPER_INTRINSICS
    depth = view.depth_m if view.depth_m is not None else GOAL_DEPTH_M / view.scale
    T_tag_cam0 = viewing_pose(depth, view.roll_deg, view.tilt_deg, view.direction_deg)
    corners = corners_in_tag(side_m)

    def pixels(center: tuple[float, float]) -> np.ndarray:
        x = (center[0] - K.cx) * depth / K.fx
        y = (center[1] - K.cy) * depth / K.fy
        T_tag_cam = T_tag_cam0 @ make_T(np.eye(3), [-x, -y, 0.0])
        return K.project(transform_points(inv_T(T_tag_cam), corners))

    if view.near is None:
        return pixels(view.center_px)
    bound, inside = view.near
    c = ControllerConfig()

    def gap(p: np.ndarray) -> float:
        """Signed px to move the tag so its outermost corner is ``inside`` from the bound."""
        return {
            "left": c.u_min_px + inside - p[:, 0].min(),
            "right": c.u_max_px - inside - p[:, 0].max(),
            "top": c.v_min_px + inside - p[:, 1].min(),
            "bottom": c.v_max_px - inside - p[:, 1].max(),
        }[bound]

    if bound not in ("left", "right", "top", "bottom"):
        raise SystemExit(f"make_suite_task: near bound {bound!r} is not left/right/top/bottom")
    axis = 0 if bound in ("left", "right") else 1
    center = np.array([K.cx, K.cy])
    p = pixels(tuple(center))
    for _ in range(6):  # the shift changes the perspective slightly: a few fixed-point passes
        center[axis] += gap(p)
        p = pixels(tuple(center))
    return p


def check_inside(name: str, px: np.ndarray) -> None:
    """Refuse pixels outside the default output bounds."""
    c = ControllerConfig()
    ok = (
        (px[:, 0] >= c.u_min_px)
        & (px[:, 0] <= c.u_max_px)
        & (px[:, 1] >= c.v_min_px)
        & (px[:, 1] <= c.v_max_px)
    )
    if not ok.all():
        raise SystemExit(
            f"make_suite_task: task {name}: corners {np.round(px, 1).tolist()} "
            "leave the output bounds; choose another view"
        )


def _px(a: np.ndarray) -> str:
    return "[" + ", ".join(f"[{u:.2f}, {v:.2f}]" for u, v in a) + "]"


def task_toml(task: Task) -> str:
    """The scenario file text of a task (set-up, controller and IK: the defaults)."""
    if task.features_from:
        sc = load_scenario(task.features_from)
        start, goal = sc.initial_px, sc.desired_px
    else:
        start = project_view(task.start)
        goal = np.array(GOAL_PX) if task.goal is None else project_view(task.goal)
    check_inside(task.name, start)
    check_inside(task.name, goal)
    lines = [
        "# Generated by tools/make_suite_task.py from camera poses relative to a square tag;",
        "# edit the task there and regenerate. Set-up, controller and IK: the defaults"
        + (" but for the [controller] table below." if task.controller else "."),
        f"# start: {task.features_from or task.start}",
        f"# goal: {task.features_from or task.goal or 'Table 3'}",
        f'name = "{task.name}"',
        f'description = "{task.description}"',
        f"duration_s = {task.duration}",
        "",
        "[features]",
        "# p1..p4 = the tag's bottom-right, top-right, top-left, bottom-left corners (px)",
        f"initial_px = {_px(start)}",
        f"desired_px = {_px(goal)}",
        "",
        "[target]",
        f"side_m = {SIDE_M}",
    ]
    if task.motion:
        lines += ["", "[target.motion]"] + [f"{k} = {_toml(v)}" for k, v in task.motion.items()]
    if task.sensor:
        lines += ["", "[sensor]"] + [f"{k} = {v}" for k, v in task.sensor.items()]
    if task.controller:
        lines += ["", "[controller]"] + [f"{k} = {v}" for k, v in task.controller.items()]
    return "\n".join(lines) + "\n"


def _toml(v: object) -> str:
    """A TOML value: a string, a number or a list of numbers."""
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(str(x) for x in v) + "]"
    return str(v)


def moving(**motion: object) -> dict[str, object]:
    """A ``[target.motion]`` table: the paper-like kind from 3 s, nothing moving unless set."""
    table: dict[str, object] = {
        "kind": "paper_like",
        "start_s": 3.0,
        "lift_m": 0.0,
        "velocity_m_s": [0.0, 0.0, 0.0],
        "yaw_deg": 0.0,
    }
    table.update(motion)
    return table


def builtin_task_toml(name: str) -> str:
    """A suite entry with a built-in scenario's features (set-up etc.: the defaults)."""
    sc = load_scenario(name)
    return (
        "\n".join(
            [
                f"# Features of the built-in scenario {name} (tools/make_suite_task.py).",
                f'name = "{name}"',
                f'description = "{sc.description}"',
                f"duration_s = {sc.duration_s}",
                "",
                "[features]",
                f"initial_px = {_px(sc.initial_px)}",
                f"desired_px = {_px(sc.desired_px)}",
                "",
                "[target]",
                f"side_m = {sc.target.side_m}",
            ]
        )
        + "\n"
    )


HEAVY = {"pixel_noise_px": 1.0, "drop_probability": 0.2, "latency_steps": 3}

TASKS: tuple[Task, ...] = (
    Task("rot_p045", "45 deg about the optical axis", View(roll_deg=45.0)),
    Task("rot_p090", "90 deg about the optical axis", View(roll_deg=90.0)),
    Task("rot_p135", "135 deg about the optical axis", View(roll_deg=135.0)),
    Task("rot_p170", "170 deg about the optical axis", View(roll_deg=170.0)),
    Task("rot_p180", "180 deg about the optical axis", View(roll_deg=180.0)),
    Task("rot_m090", "-90 deg about the optical axis", View(roll_deg=-90.0)),
    Task("rot_m170", "-170 deg about the optical axis", View(roll_deg=-170.0)),
    Task("scale_050", "the tag at half the goal size", View(scale=0.5, roll_deg=10.0)),
    Task("scale_160", "the tag at 1.6 times the goal size", View(scale=1.6, roll_deg=-10.0)),
    Task(
        "near_left",
        "start 15 px inside the left bound",
        View(scale=0.8, roll_deg=20.0, near=("left", 15.0)),
    ),
    Task(
        "near_right",
        "start 15 px inside the right bound",
        View(scale=0.8, roll_deg=-30.0, near=("right", 15.0)),
    ),
    Task(
        "near_top",
        "start 15 px inside the top bound",
        View(scale=0.9, roll_deg=40.0, near=("top", 15.0)),
    ),
    Task(
        "near_bottom",
        "start 15 px inside the bottom bound",
        View(scale=0.9, roll_deg=-60.0, near=("bottom", 15.0)),
    ),
    Task(
        "goal_offcentre",
        "goal square shifted 100 px right",
        View(scale=0.9, roll_deg=30.0),
        goal=View(center_px=(420.0, 240.0)),
    ),
    Task(
        "goal_perspective",
        "perspective (trapezoid) goal, 25 deg tilt",
        View(scale=0.9, roll_deg=-40.0),
        goal=View(depth_m=0.25, tilt_deg=25.0, direction_deg=90.0),
    ),
    Task(
        "goal_perspective_close",
        "close goal tilted 20 deg: its pose lies below the damper's full floor",
        View(scale=0.9, roll_deg=30.0),
        goal=View(depth_m=0.23, tilt_deg=20.0, direction_deg=240.0),
    ),
    Task(
        "tilt_060_30",
        "60 deg about the optical axis with a 30 deg tilt",
        View(roll_deg=60.0, tilt_deg=30.0, direction_deg=180.0),
    ),
    Task(
        "tilt_m120_25",
        "-120 deg with a 25 deg tilt, smaller and off-centre",
        View(
            scale=0.75,
            roll_deg=-120.0,
            tilt_deg=25.0,
            direction_deg=225.0,
            center_px=(250.0, 290.0),
        ),
    ),
    Task(
        "noise_rot090",
        "90 deg with 1 px noise, 20 % dropped frames, 3 periods latency",
        View(roll_deg=90.0),
        sensor=HEAVY,
    ),
    Task(
        "noise_test1",
        "Test 1's features with 1 px noise, 20 % drops, 3 periods latency",
        View(),
        sensor=HEAVY,
        features_from="test1",
    ),
    # longer horizons (prediction Np and control Nc): the default sensor's one period of
    # latency, or the heavy one, is compensated in every MPC
    Task(
        "horizon_test1_nc3",
        "Test 1's features with Np = 10, Nc = 3",
        View(),
        features_from="test1",
        controller={"Np": 10, "Nc": 3},
    ),
    Task(
        "horizon_test2_nc5",
        "Test 2's features with Np = 20, Nc = 5",
        View(),
        features_from="test2",
        controller={"Np": 20, "Nc": 5},
    ),
    Task(
        "horizon_rot090_nc2",
        "90 deg about the optical axis with Np = 10, Nc = 2",
        View(roll_deg=90.0),
        controller={"Np": 10, "Nc": 2},
    ),
    Task(
        "horizon_near_left_nc3",
        "start 15 px inside the left bound with Np = 20, Nc = 3",
        View(scale=0.8, roll_deg=20.0, near=("left", 15.0)),
        controller={"Np": 20, "Nc": 3},
    ),
    Task(
        "horizon_noise_nc3",
        "Test 1's features, heavy sensor (3 periods latency), Np = 10, Nc = 3",
        View(),
        sensor=HEAVY,
        features_from="test1",
        controller={"Np": 10, "Nc": 3},
    ),
    # moving targets (the servo starts from Test 2's features; the motion starts at 3 s)
    Task(
        "move_fast_diagonal",
        "slides 1.8 cm/s diagonally, lifts 1.5 cm, turns 12 deg",
        View(),
        duration_s=15.0,
        features_from="test2",
        motion=moving(
            velocity_m_s=[0.015, -0.01, 0.0],
            linear_duration_s=8.0,
            lift_m=0.015,
            lift_period_s=5.0,
            yaw_deg=12.0,
            yaw_period_s=7.0,
        ),
    ),
    Task(
        "move_turn_only",
        "only turns about its normal, 20 deg and back every 6 s",
        View(),
        duration_s=15.0,
        features_from="test2",
        motion=moving(yaw_deg=20.0, yaw_period_s=6.0),
    ),
    Task(
        "move_lift_only",
        "only lifts 3 cm and falls back every 5 s",
        View(),
        duration_s=15.0,
        features_from="test2",
        motion=moving(lift_m=0.03, lift_period_s=5.0),
    ),
    Task(
        "move_sudden_stop",
        "slides 2 cm/s sideways for 3 s and stops at once",
        View(),
        duration_s=12.0,
        features_from="test2",
        motion=moving(velocity_m_s=[0.0, 0.02, 0.0], linear_duration_s=3.0),
    ),
    Task(
        "move_slow_back",
        "slides 0.8 cm/s backwards, lifts 1 cm, turns 6 deg",
        View(),
        duration_s=15.0,
        features_from="test2",
        motion=moving(
            velocity_m_s=[-0.008, 0.0, 0.0],
            linear_duration_s=10.0,
            lift_m=0.01,
            lift_period_s=8.0,
            yaw_deg=6.0,
            yaw_period_s=10.0,
        ),
    ),
)
BUILTIN = ("test1", "test2", "visibility")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="scenarios/suite", help="folder of the task files")
    ap.add_argument("--only", nargs="+", default=None, metavar="NAME", help="only these tasks")
    ap.add_argument("--check", action="store_true", help="verify the files instead of writing")
    a = ap.parse_args(argv)
    texts = {t.name: task_toml(t) for t in TASKS}
    texts |= {n: builtin_task_toml(n) for n in BUILTIN}
    names = a.only or list(texts)
    out = Path(a.out)
    bad = []
    for n in names:
        if n not in texts:
            raise SystemExit(f"make_suite_task: unknown task {n!r}; known: {', '.join(texts)}")
        p = out / f"{n}.toml"
        if a.check:
            if not p.exists() or p.read_text() != texts[n]:
                bad.append(n)
        else:
            out.mkdir(parents=True, exist_ok=True)
            p.write_text(texts[n])
    if bad:
        print(f"out of date: {', '.join(bad)}", file=sys.stderr)
        return 1
    print(f"{'checked' if a.check else 'wrote'} {len(names)} tasks in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
