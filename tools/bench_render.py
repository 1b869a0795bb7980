"""Benchmark the UR3 scene: one RGB + depth frame of the wrist camera, one control period.

Reports the median and the 90th / 99th percentiles (ms) of
  * ``render``: one 640x480 RGB + metric depth frame (:class:`RgbdRenderer`),
  * ``physics``: one 0.04 s control period of the velocity servo (20 steps of 2 ms),
with the arm moving so every frame differs.

Usage:
    python tools/bench_render.py [--n 500] [--warmup 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import ibvs_sim  # noqa: F401  (selects the EGL backend before mujoco is imported)

# isort: split
import mujoco
import numpy as np

from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA, build_scene, reset_scene
from ibvs_sim.sim.servo import VelocityServo

CONTROL_PERIOD = 0.04


def _stats(samples_s: list[float]) -> dict[str, float]:
    ms = np.asarray(samples_s) * 1e3
    return {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "n": int(ms.size),
    }


def run(n: int, warmup: int) -> dict[str, object]:
    """Time ``n`` frames and ``n`` control periods after ``warmup`` untimed ones."""
    model = build_scene()
    data = mujoco.MjData(model)
    reset_scene(model, data)
    servo = VelocityServo(model, data)
    renderer = RgbdRenderer(model, CAMERA)
    t_render, t_physics = [], []
    try:
        for k in range(warmup + n):
            # A slow sway of the wrist: the view changes, the arm stays near its start.
            qdot = 0.2 * np.sin(0.5 * k * CONTROL_PERIOD + np.arange(6))
            t0 = time.perf_counter()
            servo.step(qdot, CONTROL_PERIOD)
            t1 = time.perf_counter()
            renderer.render(data)
            t2 = time.perf_counter()
            if k >= warmup:
                t_physics.append(t1 - t0)
                t_render.append(t2 - t1)
    finally:
        renderer.close()
    return {
        "image": f"{renderer.width}x{renderer.height}",
        "mujoco": mujoco.__version__,
        "machine": platform.processor() or platform.machine(),
        "render_rgbd": _stats(t_render),
        "physics_control_period": _stats(t_physics),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=500, help="timed frames (default 500)")
    parser.add_argument("--warmup", type=int, default=20, help="untimed frames first")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.n < 1 or args.warmup < 0:
        parser.error("--n must be >= 1 and --warmup >= 0")
    result = run(args.n, args.warmup)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"UR3 scene, {result['image']}, mujoco {result['mujoco']}")
    for key, label in [
        ("render_rgbd", "RGB + depth frame"),
        ("physics_control_period", "physics, 0.04 s period (20 x 2 ms)"),
    ]:
        s = result[key]
        print(
            f"  {label:36s} median {s['median_ms']:7.3f} ms   p90 {s['p90_ms']:7.3f}"
            f"   p99 {s['p99_ms']:7.3f}   max {s['max_ms']:7.3f}   (n={s['n']})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
