"""Soak test of the gymnasium environment: many episodes in one process.

Two phases, each ``--episodes`` long (rendered features, so every environment owns EGL
contexts):

* ``reuse``: one environment, ``reset`` + a few steps per episode;
* ``recreate``: ``gymnasium.make`` + ``reset`` + a few steps + ``close`` per episode.

Reports the growth of the resident set (MB, after a warm-up) and of the open file
descriptors (every EGL context holds some, so a leaked context shows up there). Before
each reading glibc is asked to return its free memory to the system (``malloc_trim``):
every environment's render thread allocates from its own malloc arena, and the arenas
keep what was freed, so without the trim 150 recreated environments read 350 MB more
and the same process 0.5 MB more after it (measured); the trim makes the reading a
leak's, not the allocator's.

Usage:
    python tools/soak_env.py [--episodes 300] [--steps 5] [--json]
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import functools
import gc
import json
import os
import time

import gymnasium as gym
import numpy as np

import ibvs_sim.gym  # noqa: F401  (registers the environment)
from ibvs_sim.sim.render import RgbdRenderer


@functools.cache
def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    return None if name is None else ctypes.CDLL(name)


def _trim() -> None:
    """Return glibc's free memory to the system (no-op without glibc)."""
    libc = _libc()
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


def rss_mb() -> float:
    """Resident set size of this process (MB), after collecting garbage and trimming
    the allocator's free memory."""
    gc.collect()
    _trim()
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def open_fds() -> int:
    """Number of open file descriptors of this process."""
    return len(os.listdir("/proc/self/fd"))


def _episode(env: gym.Env, seed: int, steps: int) -> None:
    env.reset(seed=seed)
    for _ in range(steps):
        env.step(np.zeros(6, dtype=np.float32))


def soak(episodes: int = 300, steps: int = 5, warmup: int = 20) -> dict[str, dict[str, float]]:
    """Run both phases; returns per phase RSS and fd counts before and after."""
    out: dict[str, dict[str, float]] = {}
    env = gym.make("ibvs_sim/UR3Servo-v0", oracle=False, random_start=True)
    for i in range(warmup):
        _episode(env, i, steps)
    gc.collect()
    r0, f0, t0 = rss_mb(), open_fds(), time.perf_counter()
    for i in range(episodes):
        _episode(env, warmup + i, steps)
    gc.collect()
    out["reuse"] = {
        "rss0_mb": r0,
        "rss1_mb": rss_mb(),
        "fds0": f0,
        "fds1": open_fds(),
        "seconds": time.perf_counter() - t0,
    }
    contexts_open = RgbdRenderer.live_contexts
    env.close()

    def cycle(seed: int) -> None:
        e = gym.make("ibvs_sim/UR3Servo-v0", oracle=False, random_start=False)
        _episode(e, seed, steps)
        e.close()

    for i in range(warmup):
        cycle(i)
    gc.collect()
    r0, f0, t0 = rss_mb(), open_fds(), time.perf_counter()
    for i in range(episodes):
        cycle(i)
    gc.collect()
    out["recreate"] = {
        "rss0_mb": r0,
        "rss1_mb": rss_mb(),
        "fds0": f0,
        "fds1": open_fds(),
        "seconds": time.perf_counter() - t0,
    }
    out["reuse"]["gl_contexts_while_open"] = contexts_open
    out["recreate"]["gl_contexts_left"] = RgbdRenderer.live_contexts
    for v in out.values():
        v["rss_growth_mb"] = v["rss1_mb"] - v["rss0_mb"]
        v["fd_growth"] = v["fds1"] - v["fds0"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = soak(args.episodes, args.steps)
    if args.json:
        print(json.dumps(res))
        return
    for phase, v in res.items():
        print(
            f"{phase:>9}: {args.episodes} episodes in {v['seconds']:.1f} s, RSS "
            f"{v['rss0_mb']:.1f} -> {v['rss1_mb']:.1f} MB ({v['rss_growth_mb']:+.1f}), "
            f"open fds {v['fds0']} -> {v['fds1']} ({v['fd_growth']:+d})"
        )
    print(
        f"GL contexts alive after closing every environment: {res['recreate']['gl_contexts_left']}"
    )


if __name__ == "__main__":
    main()
