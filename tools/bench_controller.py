"""Time the FAMPC step on the states of a free-flying Test 1 run.

A free-flying camera is servoed from Table 3's Test 1 by FAMPC, its measured states
(features, depths) are recorded, and ``step()`` (linearize, predict, fuzzy weight, QP) is
then timed on those states, cycling through the run and resetting the controller at the
start of each cycle.

    python tools/bench_controller.py --n 5000 [--json out.json] [--controller fampc]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ibvs_sim.cli.args import controller_spec
from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, paper_scenario, simulate


def record_states(
    controller_name: str, duration_s: float, config: ControllerConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Features (K, 4, 2) and depths (K, 4) seen by the controller during a Test 1 run."""
    ctrl = make_controller(controller_name, config)
    run = simulate(ctrl, paper_scenario("test1"), DESIRED_FEATURES, duration_s)
    return run.features[:-1], run.depths[:-1]


def bench(
    controller_name: str, n: int, duration_s: float, config: ControllerConfig
) -> dict[str, object]:
    """Statistics (ms) of ``n`` timed steps."""
    feats, deps = record_states(controller_name, duration_s, config)
    t0 = time.perf_counter()
    ctrl = make_controller(controller_name, config)
    build_s = time.perf_counter() - t0
    times = np.empty(n)
    statuses: dict[str, int] = {}
    k = len(feats)
    for i in range(n):
        j = i % k
        if j == 0:
            ctrl.reset()
        t0 = time.perf_counter()
        out = ctrl.step(feats[j], deps[j], DESIRED_FEATURES)
        times[i] = time.perf_counter() - t0
        statuses[out.status] = statuses.get(out.status, 0) + 1
    ms = times * 1e3
    return {
        "controller": controller_name,
        "propagate_depth": config.propagate_depth,
        "steps": n,
        "states": k,
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_ms": float(ms.mean()),
        "max_ms": float(ms.max()),
        "construction_s": build_s,
        **{f"status_{s}": c for s, c in sorted(statuses.items())},
    }


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5000, help="timed steps (default 5000)")
    ap.add_argument(
        "--controller",
        default="fampc",
        type=controller_spec,
        help="a built-in name, package.module:Class or an entry point (default: fampc)",
    )
    ap.add_argument("--duration", type=float, default=10.0, help="recorded run length (s)")
    ap.add_argument("--propagate-depth", action="store_true", help="predict the depths too")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be >= 1")
    config = ControllerConfig(propagate_depth=args.propagate_depth)
    stats = bench(args.controller, args.n, args.duration, config)
    if args.json:
        print(json.dumps(stats))
        return 0
    print(
        f"{stats['controller']}: {stats['steps']} steps over {stats['states']} states: "
        f"median {stats['median_ms']:.3f} ms, p99 {stats['p99_ms']:.3f} ms, "
        f"mean {stats['mean_ms']:.3f} ms, max {stats['max_ms']:.3f} ms; "
        f"construction {stats['construction_s']:.3f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
