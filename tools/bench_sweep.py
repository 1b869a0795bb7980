"""Episodes per second of a sweep on a LocalCluster with 1, 2, ... worker processes.

For each worker count a fresh LocalCluster is started (not timed), every worker imports
the package and runs one warm-up episode (not timed), then the same sweep (test1, FAMPC
and MPC-L from random initial poses, oracle features) runs into an empty folder; the time
from the first submission to the last written row gives episodes per second.

    python tools/bench_sweep.py [--workers 1 2] [--poses 8] [--duration 12] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from ibvs_sim.sweep.run import plan_episodes, run_episode, run_sweep, sweep_client
from ibvs_sim.sweep.spec import loads_sweep_spec


def _spec_text(poses: int, duration_s: float) -> str:
    return (
        'name = "bench"\nscenarios = ["test1"]\ncontrollers = ["fampc", "mpc-l"]\n'
        f'poses = {poses}\nduration_s = {duration_s}\nfeatures = "oracle"\n'
    )


def _warm(ep: object) -> int:
    """Import everything and run one short episode on this worker."""
    import dataclasses

    run_episode(dataclasses.replace(ep, duration_s=0.4))
    return 0


def bench(workers: int, poses: int, duration_s: float) -> dict[str, float]:
    """Run the sweep once on ``workers`` local worker processes; return its rates."""
    spec = loads_sweep_spec(_spec_text(poses, duration_s))
    first = plan_episodes(spec)[0]
    t0 = time.perf_counter()
    with sweep_client(workers=workers) as client:
        client.wait_for_workers(workers)
        startup = time.perf_counter() - t0
        addrs = list(client.scheduler_info()["workers"])
        client.gather([client.submit(_warm, first, workers=[a], pure=False) for a in addrs])
        with tempfile.TemporaryDirectory() as out:
            t1 = time.perf_counter()
            res = run_sweep(spec, Path(out), client=client)
            elapsed = time.perf_counter() - t1
    wall = [r["wall_time_s"] for r in res.table.to_pylist()]
    return {
        "workers": workers,
        "episodes": res.table.num_rows,
        "elapsed_s": elapsed,
        "episodes_per_s": res.table.num_rows / elapsed,
        "mean_episode_wall_s": sum(wall) / len(wall),
        "cluster_startup_s": startup,
    }


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts")
    ap.add_argument("--poses", type=int, default=8, help="poses (x 2 controllers episodes)")
    ap.add_argument("--duration", type=float, default=12.0, help="simulated s per episode")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    args = ap.parse_args(argv)
    if min(args.workers) < 1 or args.poses < 1:
        ap.error("--workers and --poses must be >= 1")
    results = [bench(n, args.poses, args.duration) for n in args.workers]
    base = results[0]["episodes_per_s"]
    for r in results:
        r["speedup"] = r["episodes_per_s"] / base
        print(
            f"{r['workers']} worker(s): {r['episodes']} episodes in {r['elapsed_s']:.2f} s = "
            f"{r['episodes_per_s']:.2f} episodes/s (x{r['speedup']:.2f}; "
            f"{r['mean_episode_wall_s']:.2f} s per episode loop, cluster start "
            f"{r['cluster_startup_s']:.1f} s)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
