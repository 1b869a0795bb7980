"""Drive ``ibvs_sim/UR3Servo-v0`` with the fuzzy adaptive MPC (FAMPC) controller.

The controller reads the observation (measured features, their depths, the desired
features) and returns a camera twist; dividing it by the velocity limits gives the
environment's normalized action. A measurement that is not "ok" is passed as NaN, so the
controller decelerates as in the closed-loop runner.

Usage:
    python examples/fampc_gym.py [--scenario test1] [--random-start] [--seed 0] [--rendered]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import ibvs_sim  # noqa: F401  (selects the EGL backend)
from ibvs_sim.control import make_controller
from ibvs_sim.gym.registration import ENV_ID, register_envs


def run_episode(env: gym.Env, seed: int | None = None) -> dict[str, float]:
    """One FAMPC episode; returns its length, return, final error and success."""
    base = env.unwrapped
    sc = base.scenario
    ctrl = make_controller("fampc", sc.controller, sc.intrinsics)
    obs, info = env.reset(seed=seed)
    status = info["detection_status"]
    ret, steps = 0.0, 0
    while True:
        if status == "ok":
            feats, deps = obs["features"].reshape(4, 2), obs["depths"]
        else:
            feats, deps = np.full((4, 2), np.nan), np.full(4, np.nan)
        out = ctrl.step(feats, deps, obs["desired"].reshape(4, 2))
        action = (out.twist / base.twist_scale).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        status = info["detection_status"]
        ret += reward
        steps += 1
        if terminated or truncated:
            break
    return {
        "steps": steps,
        "t_s": info["t"],
        "return": ret,
        "final_error_px": info["mean_error_px"],
        "success": bool(info["is_success"]),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="test1")
    p.add_argument("--random-start", action="store_true", help="random initial pose")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rendered", action="store_true", help="render and detect (slower)")
    args = p.parse_args()
    register_envs()
    env = gym.make(
        ENV_ID,
        scenario=args.scenario,
        random_start=args.random_start,
        oracle=not args.rendered,
    )
    try:
        print(run_episode(env, seed=args.seed))
    finally:
        env.close()


if __name__ == "__main__":
    main()
