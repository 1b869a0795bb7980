"""Benchmark ``ibvs_sim/UR3Servo-v0`` in a single process: environment steps per second.

Configurations (each on test1, random starts, a smooth random policy, automatic resets):
  * ``oracle``: exact projected features, no rendering;
  * ``rendered``: wrist RGB-D render + AprilTag detection every step;
  * ``rendered+image``: the same with the RGB image in the observation.

Reports steps/s over all steps (resets included), by wall time and by the process's CPU
time (every thread; steadier on a shared machine), and the median step and reset times.
With ``--record`` also the ``run --record`` overhead per step (oracle and rendered FAMPC
runs of test1) and the file size per step.

Usage:
    python tools/bench_env.py [--steps 1000] [--json] [--record]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import ibvs_sim  # noqa: F401  (selects the EGL backend before mujoco is imported)

# isort: split
import numpy as np

from ibvs_sim.gym.env import UR3ServoEnv
from ibvs_sim.gym.registration import MAX_EPISODE_STEPS

CONFIGS = {
    "oracle": {"oracle": True},
    "rendered": {"oracle": False},
    "rendered+image": {"oracle": False, "image_obs": True},
}


def bench_env(steps: int, seed: int = 0, **kwargs: object) -> dict[str, float]:
    """Run ``steps`` environment steps; returns steps/s and median step / reset times."""
    env = UR3ServoEnv("test1", max_steps=MAX_EPISODE_STEPS, **kwargs)
    rng = np.random.default_rng(seed)
    t_step, t_reset = [], []
    try:
        t0 = time.perf_counter()
        env.reset(seed=seed)
        t_reset.append(time.perf_counter() - t0)
        a = np.zeros(6)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            # a smooth random walk at up to ~30 % of the velocity limits
            a = np.clip(0.9 * a + 0.1 * rng.uniform(-0.3, 0.3, 6), -1, 1)
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(a.astype(np.float32))
            t_step.append(time.perf_counter() - t0)
            if term or trunc:
                t0 = time.perf_counter()
                env.reset()
                t_reset.append(time.perf_counter() - t0)
                a = np.zeros(6)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    finally:
        env.close()
    return {
        "steps_per_s": steps / wall,
        "cpu_steps_per_s": steps / cpu,
        "median_step_ms": float(np.median(t_step) * 1e3),
        "median_reset_ms": float(np.median(t_reset) * 1e3),
        "resets": len(t_reset),
        "steps": steps,
    }


def bench_record(duration_s: float = 4.0) -> dict[str, dict[str, float]]:
    """Wall time per step of a test1 FAMPC run without and with ``--record``, and the file size."""
    from ibvs_sim.experiment.runner import ServoLoop
    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.record.recording import Recording

    sc = load_scenario("test1")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, oracle in (("oracle", True), ("rendered", False)):
            path = Path(tmp) / f"{name}.rrd"
            with ServoLoop(sc, "fampc", oracle=oracle) as loop:
                t0, c0 = time.perf_counter(), time.process_time()
                tr = loop.run(duration_s)
                n = len(tr.t)
                plain = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
                with Recording(path, ["fampc"]) as rec:
                    t0, c0 = time.perf_counter(), time.process_time()
                    tr = rec.record(loop, duration_s)
                recorded = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
            out[name] = {
                "plain_ms_per_step": plain[0] * 1e3,
                "recorded_ms_per_step": recorded[0] * 1e3,
                "overhead_ms_per_step": (recorded[0] - plain[0]) * 1e3,
                "cpu_overhead_ms_per_step": (recorded[1] - plain[1]) * 1e3,
                "kb_per_step": path.stat().st_size / n / 1e3,
            }
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--json", action="store_true")
    p.add_argument("--record", action="store_true", help="also time the --record overhead")
    args = p.parse_args()
    res: dict[str, object] = {name: bench_env(args.steps, **kw) for name, kw in CONFIGS.items()}
    if args.record:
        res["record"] = bench_record()
    res["machine"] = f"{platform.processor() or platform.machine()}, {platform.python_version()}"
    if args.json:
        print(json.dumps(res))
        return
    for name in CONFIGS:
        r = res[name]
        print(
            f"{name:>15}: {r['steps_per_s']:7.1f} steps/s ({r['cpu_steps_per_s']:.1f} by CPU time; "
            f"step {r['median_step_ms']:.2f} ms, "
            f"reset {r['median_reset_ms']:.1f} ms, {r['resets']} resets in {r['steps']} steps)"
        )
    if args.record:
        for name, r in res["record"].items():
            print(
                f"{'record ' + name:>15}: {r['plain_ms_per_step']:.2f} -> "
                f"{r['recorded_ms_per_step']:.2f} ms/step "
                f"(+{r['overhead_ms_per_step']:.2f} ms wall, "
                f"+{r['cpu_overhead_ms_per_step']:.2f} ms CPU), {r['kb_per_step']:.1f} kB/step"
            )
    print(f"machine: {res['machine']}")


if __name__ == "__main__":
    main()
