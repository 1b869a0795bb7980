"""Side-by-side speed of two checkouts: the oracle loop, the rendered loop and the start-up.

Each checkout runs with its own virtual environment (``CHECKOUT/.venv``); every
measurement alternates between the checkouts, ``--repeat`` times, and reports the best and
the median, so that both see the same load; "faster" is how many times faster the new
checkout is by medians. Measured:

* ``oracle_loop_s``: the loop's own wall time of ``ibvs-sim run test1 --oracle --json``;
* ``rendered_loop_s``: the same with rendered features (``--rendered``);
* ``version_s``, ``help_s``, ``run_help_s``: ``ibvs-sim --version``, ``--help``,
  ``run --help`` as processes (wall time);
* ``one_period_s``: ``ibvs-sim run test1 --oracle --duration 0.04`` as a process;
* ``bare_import_s``: a fresh interpreter importing mujoco, numpy, cv2, osqp and mink
  (the floor of any run), from this checkout's venv.

With ``--throughput`` also (each alternating as above):

* ``gym_steps_per_s``: the gym environment on test1 with oracle features, 600 steps of a
  smooth random policy with automatic resets, by the process's CPU time;
* ``fampc_step_ms``: the median FAMPC step of ``ibvs-sim bench --n 1000 --json``;

and once per checkout (the sweep saturates both cores):

* ``sweep_episodes_per_min``: ``ibvs-sim sweep example --workers 2`` as a process, its 8
  episodes over the wall time, cluster start included.

Processes run with bytecode caching on (``PYTHONDONTWRITEBYTECODE`` unset, a warm-up run
first), as on a user's machine.

    python tools/bench_speed.py --ref /work/ref-500bbea [--repeat 5] [--rendered]
        [--throughput] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parents[1]
BARE = "import mujoco, numpy, cv2, osqp, mink"
#: Measurements that are rates (more is faster); the others are times.
RATES = ("gym_steps_per_s", "sweep_episodes_per_min")


#: The environment of every measured process: bytecode cached as on a user's machine.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

#: One checkout's gym environment: oracle steps per CPU second (either module layout).
GYM = """
import time, numpy as np
try:
    from ibvs_sim.gym.env import UR3ServoEnv
except ImportError:
    from ibvs_sim.env import UR3ServoEnv
env = UR3ServoEnv("test1", oracle=True, max_steps=300)
rng = np.random.default_rng(0)
env.reset(seed=0)
a = np.zeros(6)
cpu0 = time.process_time()
for _ in range(600):
    a = np.clip(0.9 * a + 0.1 * rng.uniform(-0.3, 0.3, 6), -1, 1)
    _, _, term, trunc, _ = env.step(a.astype(np.float32))
    if term or trunc:
        env.reset()
        a = np.zeros(6)
print(600 / (time.process_time() - cpu0))
env.close()
"""


def _wall(cmd: list[str], cwd: Path) -> float:
    """Wall time of a process (s); nan when it fails (e.g. an option the checkout lacks)."""
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, env=ENV)
    return time.perf_counter() - t0 if r.returncode == 0 else float("nan")


def _stdout(cmd: list[str], cwd: Path) -> str:
    return subprocess.run(cmd, cwd=cwd, check=True, capture_output=True, text=True, env=ENV).stdout


def _sweep_rate(ibvs: Path, cwd: Path) -> float:
    """Episodes per minute of ``sweep example --workers 2`` (8 episodes), wall time."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [str(ibvs), "sweep", "example", "--workers", "2", "--no-plots", "--out", out]
        wall = _wall(cmd, cwd)
    return 8 / wall * 60.0


def _loop(ibvs: Path, cwd: Path, oracle: bool) -> float:
    cmd = [str(ibvs), "run", "test1", "--json"] + (["--oracle"] if oracle else [])
    return float(json.loads(_stdout(cmd, cwd))["wall_time_s"])


def measure(
    checkouts: dict[str, Path], repeat: int, rendered: bool, throughput: bool = False
) -> dict[str, dict]:
    """Best and median per measurement and checkout (see the module docstring)."""
    env_cwd = Path(os.environ.get("TMPDIR", "/tmp"))
    items: dict[str, dict[str, list[float]]] = {name: {} for name in checkouts}
    for root in checkouts.values():  # warm-up: bytecode written, caches filled
        warm = ["run", "test1", "--oracle", "--duration", "0.04"]
        _wall([str(root / ".venv/bin/ibvs-sim"), *warm], env_cwd)
    if throughput:
        for name, root in checkouts.items():
            rate = _sweep_rate(root / ".venv/bin/ibvs-sim", env_cwd)
            items[name]["sweep_episodes_per_min"] = [rate]
    for _ in range(repeat):
        for name, root in checkouts.items():
            ibvs = root / ".venv/bin/ibvs-sim"
            py = root / ".venv/bin/python"
            got = items[name]
            got.setdefault("oracle_loop_s", []).append(_loop(ibvs, env_cwd, True))
            if rendered:
                got.setdefault("rendered_loop_s", []).append(_loop(ibvs, env_cwd, False))
            for key, args in (
                ("version_s", ["--version"]),
                ("help_s", ["--help"]),
                ("run_help_s", ["run", "--help"]),
                ("one_period_s", ["run", "test1", "--oracle", "--duration", "0.04"]),
            ):
                got.setdefault(key, []).append(_wall([str(ibvs), *args], env_cwd))
            got.setdefault("bare_import_s", []).append(_wall([str(py), "-c", BARE], env_cwd))
            if throughput:
                rate = float(_stdout([str(py), "-c", GYM], env_cwd).split()[-1])
                got.setdefault("gym_steps_per_s", []).append(rate)
                bench = json.loads(_stdout([str(ibvs), "bench", "--n", "1000", "--json"], env_cwd))
                got.setdefault("fampc_step_ms", []).append(bench["fampc"]["median_ms"])
    return {
        name: {
            k: {"best": max(v) if k in RATES else min(v), "median": median(v)}
            for k, v in got.items()
        }
        for name, got in items.items()
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ref", type=Path, required=True, help="reference checkout (with its .venv)")
    p.add_argument("--new", type=Path, default=ROOT, help="checkout to test (default: this one)")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--rendered", action="store_true", help="time the rendered loop too")
    p.add_argument("--throughput", action="store_true", help="gym, FAMPC step and sweep too")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    roots = {"ref": args.ref.resolve(), "new": args.new.resolve()}
    for name, root in roots.items():
        if not (root / ".venv" / "bin" / "ibvs-sim").exists():
            p.error(f"--{name} {str(root)!r} has no .venv/bin/ibvs-sim (make its venv first)")
    res = measure(roots, args.repeat, args.rendered, args.throughput)
    ratios = {}  # how many times faster the new checkout is, by medians
    for k, n in res["new"].items():
        r = res["ref"][k]["median"]
        ratios[k] = n["median"] / r if k in RATES else r / n["median"]
    new = res["new"]
    res["new_faster_by_median"] = ratios
    res["one_period_over_bare_import"] = (
        new["one_period_s"]["median"] / new["bare_import_s"]["median"]
    )
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"{'':16} {'ref best':>9} {'ref med':>9} {'new best':>9} {'new med':>9} {'faster':>8}")
    for k in new:
        r, n = res["ref"][k], new[k]
        print(
            f"{k:16} {r['best']:9.3f} {r['median']:9.3f} {n['best']:9.3f} {n['median']:9.3f} "
            f"{ratios[k]:8.2f}"
        )
    print(f"one period / bare import (new): {res['one_period_over_bare_import']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
