"""Side-by-side speed of two checkouts: the oracle loop, the rendered loop and the start-up.

Each checkout runs with its own virtual environment (``CHECKOUT/.venv``); every
measurement alternates between the checkouts, ``--repeat`` times, and reports the best and
the median, so that both see the same load. Measured:

* ``oracle_loop_s``: the loop's own wall time of ``ibvs-sim run test1 --oracle --json``;
* ``rendered_loop_s``: the same with rendered features (``--rendered``);
* ``version_s``, ``help_s``, ``run_help_s``: ``ibvs-sim --version``, ``--help``,
  ``run --help`` as processes (wall time);
* ``one_period_s``: ``ibvs-sim run test1 --oracle --duration 0.04`` as a process;
* ``bare_import_s``: a fresh interpreter importing mujoco, numpy, cv2, osqp and mink
  (the floor of any run), from this checkout's venv.

    python tools/bench_speed.py --ref /work/ref-500bbea [--repeat 5] [--rendered] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parents[1]
BARE = "import mujoco, numpy, cv2, osqp, mink"


def _wall(cmd: list[str], cwd: Path) -> float:
    """Wall time of a process (s); nan when it fails (e.g. an option the checkout lacks)."""
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, capture_output=True)
    return time.perf_counter() - t0 if r.returncode == 0 else float("nan")


def _loop(ibvs: Path, cwd: Path, oracle: bool) -> float:
    cmd = [str(ibvs), "run", "test1", "--json"] + (["--oracle"] if oracle else [])
    out = subprocess.run(cmd, cwd=cwd, check=True, capture_output=True, text=True).stdout
    return float(json.loads(out)["wall_time_s"])


def measure(checkouts: dict[str, Path], repeat: int, rendered: bool) -> dict[str, dict]:
    """Best and median seconds per measurement and checkout (see the module docstring)."""
    env_cwd = Path(os.environ.get("TMPDIR", "/tmp"))
    items: dict[str, dict[str, list[float]]] = {name: {} for name in checkouts}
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
    return {
        name: {k: {"best": min(v), "median": median(v)} for k, v in got.items()}
        for name, got in items.items()
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ref", type=Path, required=True, help="reference checkout (with its .venv)")
    p.add_argument("--new", type=Path, default=ROOT, help="checkout to test (default: this one)")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--rendered", action="store_true", help="time the rendered loop too")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    res = measure({"ref": args.ref, "new": args.new}, args.repeat, args.rendered)
    ratios = {
        k: res["ref"][k]["median"] / res["new"][k]["median"]
        for k in res["new"]
        if res["new"][k]["median"] > 0
    }
    new = res["new"]
    res["ratio_ref_over_new_median"] = ratios
    res["one_period_over_bare_import"] = (
        new["one_period_s"]["median"] / new["bare_import_s"]["median"]
    )
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"{'':16} {'ref best':>9} {'ref med':>9} {'new best':>9} {'new med':>9} {'ref/new':>8}")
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
