"""Random image-space tasks of the suite's kinds, for checking generality on unseen cases.

Each task is drawn from one category (a rotation about the optical axis, a scale change,
a start near a bound, an off-centre or perspective goal, a tilt, heavy noise) with random
parameters, and written as a scenario file the way ``tools/make_suite_task.py`` writes
the suite (a projected square tag, every corner inside the output bounds; a draw that
leaves them is drawn again). Then run them like the suite:

    python tools/random_tasks.py --n 16 --seed 1 --out /tmp/holdout
    ibvs-sim suite /tmp/holdout --oracle --workers 2

With ``--moving`` the tasks are moving-target profiles of the suite's moving kinds
instead (slide, lift and turn together; turning only; lifting only; a slide that stops
at once), each from Test 2's features with the motion starting at 3 s; the suite then
judges them on tracking (see :mod:`ibvs_sim.studies.suite`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_suite_task import Task, View, moving, task_toml

CATEGORIES = ("rotation", "scale", "near", "offcentre", "perspective", "tilt", "noise")
#: Kinds of random moving-target profiles (``--moving``).
MOVING_CATEGORIES = ("mixed", "turn", "lift", "stop")


def draw_moving(rng: np.random.Generator, k: int) -> Task:
    """Moving-target task ``k`` (kinds in turn, parameters random; see the module docstring).

    Slides of 0.5 to 2 cm/s in a random direction of the table plane, lifts of 0.5 to
    3 cm every 4 to 10 s, turns of 5 to 20 deg every 5 to 10 s; a stop after 1.5 to 4 s of
    a 1 to 2.5 cm/s slide.
    """
    cat = MOVING_CATEGORIES[k % len(MOVING_CATEGORIES)]
    name = f"rand_move_{k:02d}_{cat}"
    heading = float(rng.uniform(0.0, 2.0 * np.pi))
    direction = [float(np.cos(heading)), float(np.sin(heading)), 0.0]
    if cat == "mixed":
        speed = float(rng.uniform(0.005, 0.02))
        lift, yaw = float(rng.uniform(0.005, 0.03)), float(rng.uniform(5.0, 20.0))
        motion = moving(
            velocity_m_s=[round(speed * c, 5) for c in direction],
            linear_duration_s=round(float(rng.uniform(4.0, 10.0)), 2),
            lift_m=round(lift, 4),
            lift_period_s=round(float(rng.uniform(4.0, 10.0)), 2),
            yaw_deg=round(yaw, 2),
            yaw_period_s=round(float(rng.uniform(5.0, 10.0)), 2),
        )
        desc = f"slides {100 * speed:.1f} cm/s, lifts {100 * lift:.1f} cm, turns {yaw:.0f} deg"
    elif cat == "turn":
        yaw = float(rng.uniform(5.0, 20.0))
        period = float(rng.uniform(5.0, 10.0))
        motion = moving(yaw_deg=round(yaw, 2), yaw_period_s=round(period, 2))
        desc = f"turns {yaw:.0f} deg and back every {period:.1f} s"
    elif cat == "lift":
        lift, period = float(rng.uniform(0.005, 0.03)), float(rng.uniform(4.0, 10.0))
        motion = moving(lift_m=round(lift, 4), lift_period_s=round(period, 2))
        desc = f"lifts {100 * lift:.1f} cm every {period:.1f} s"
    else:
        speed, dur = float(rng.uniform(0.01, 0.025)), float(rng.uniform(1.5, 4.0))
        motion = moving(
            velocity_m_s=[round(speed * c, 5) for c in direction],
            linear_duration_s=round(dur, 2),
        )
        desc = f"slides {100 * speed:.1f} cm/s for {dur:.1f} s and stops"
    return Task(name, desc, View(), duration_s=15.0, features_from="test2", motion=motion)


def draw(rng: np.random.Generator, k: int) -> Task:
    """Task ``k`` of a random sequence (categories in turn, parameters random)."""
    cat = CATEGORIES[k % len(CATEGORIES)]
    roll = float(rng.uniform(-180.0, 180.0))
    name = f"rand_{k:02d}_{cat}"
    if cat == "rotation":
        return Task(name, f"{roll:.0f} deg about the optical axis", View(roll_deg=roll))
    if cat == "scale":
        s = float(rng.uniform(0.5, 1.6))
        return Task(name, f"scale {s:.2f}", View(scale=s, roll_deg=roll / 4))
    if cat == "near":
        bound = str(rng.choice(["left", "right", "top", "bottom"]))
        px = float(rng.uniform(10.0, 30.0))
        view = View(scale=float(rng.uniform(0.75, 1.0)), roll_deg=roll / 3, near=(bound, px))
        return Task(name, f"{px:.0f} px inside the {bound} bound", view)
    if cat == "offcentre":
        c = (float(rng.uniform(220.0, 420.0)), float(rng.uniform(160.0, 320.0)))
        goal = View(center_px=c)
        return Task(
            name, f"goal centred at {c[0]:.0f}, {c[1]:.0f} px", View(roll_deg=roll / 3), goal
        )
    if cat == "perspective":
        tilt, d = float(rng.uniform(10.0, 30.0)), float(rng.uniform(0.0, 360.0))
        goal = View(depth_m=float(rng.uniform(0.2, 0.3)), tilt_deg=tilt, direction_deg=d)
        return Task(
            name, f"goal tilted {tilt:.0f} deg toward {d:.0f} deg", View(roll_deg=roll / 3), goal
        )
    if cat == "tilt":
        tilt, d = float(rng.uniform(10.0, 30.0)), float(rng.uniform(0.0, 360.0))
        start = View(roll_deg=roll / 2, tilt_deg=tilt, direction_deg=d)
        return Task(name, f"start tilted {tilt:.0f} deg, turned {roll / 2:.0f} deg", start)
    sensor = {"pixel_noise_px": 1.0, "drop_probability": 0.2, "latency_steps": 3}
    return Task(
        name, "1 px noise, 20 % drops, 3 periods latency", View(roll_deg=roll / 2), None, sensor
    )


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=14, help="number of tasks (default 14)")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--out", required=True, help="folder to write the task files into")
    ap.add_argument(
        "--moving", action="store_true", help="moving-target profiles instead of image tasks"
    )
    args = ap.parse_args(argv)
    make = draw_moving if args.moving else draw
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    for k in range(args.n):
        for _ in range(100):
            task = make(rng, k)
            try:
                text = task_toml(task)
            except (ValueError, SystemExit):  # a corner outside the bounds: draw again
                continue
            (out / f"{task.name}.toml").write_text(text)
            print(f"{task.name}: {task.description}")
            break
        else:
            print(f"{k}: no admissible draw in 100 tries", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
