"""How well does the linearized horizon prediction match the exact camera motion?

For camera states near the tag, the features predicted over the horizon by the
successively linearized model (Eq. 13-14) with the measured depths held fixed (the
paper's choice) and with the depths propagated are compared to an exact free-flying
rollout of the same twist, held over the horizon. Two sets of states:

* ``random``: random camera poses seeing the tag, random ``u(k-1)`` and ``du`` within the
  bounds of :class:`~ibvs_sim.control.config.ControllerConfig`;
* ``test1``: the states and commands of a FAMPC run from Table 3's Test 1.

    python tools/compare_depth_prediction.py [--samples 500] [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.control.prediction import HorizonPredictor
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.frames import make_T, so3_exp
from ibvs_sim.core.tag_geometry import R_TAG_CV_UPRIGHT, corners_in_tag
from ibvs_sim.experiment.freeflyer import (
    DESIRED_FEATURES,
    FreeFlyingCamera,
    paper_scenario,
    simulate,
)


def random_camera(rng: np.random.Generator, config: ControllerConfig) -> FreeFlyingCamera:
    """A camera at a random pose from which the whole tag is inside the output bounds."""
    corners = corners_in_tag(0.10)
    lo, hi = config.output_bounds(4)
    while True:
        z = rng.uniform(0.25, 0.6)
        t = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), z])
        R = R_TAG_CV_UPRIGHT @ so3_exp(rng.uniform(-0.35, 0.35, 3))
        cam = FreeFlyingCamera(corners, make_T(R, t))
        f = cam.features().reshape(-1)
        if np.all(cam.depths() > 0.05) and np.all(f > lo) and np.all(f < hi):
            return cam


def prediction_errors(
    cam: FreeFlyingCamera,
    u_prev: np.ndarray,
    u: np.ndarray,
    predictors: dict[str, HorizonPredictor],
) -> dict[str, np.ndarray]:
    """Per-step largest pixel error (Np,) of each predictor against the exact rollout."""
    Np = next(iter(predictors.values())).Np
    Ts = next(iter(predictors.values())).Ts
    p, Z = cam.features(), cam.depths()
    exact = []
    sim = cam.copy()
    for _ in range(Np):
        sim.step(u, Ts)
        exact.append(sim.features().reshape(-1))
    exact_arr = np.array(exact)  # (Np, 8)
    out = {}
    for name, pred in predictors.items():
        G, Y0 = pred.predict(p, Z, u_prev)
        Y = Y0 + G @ (u - u_prev)
        out[name] = np.abs(Y - exact_arr).reshape(Np, -1, 2).max(axis=(1, 2))
    return out


def study(samples: int, seed: int) -> dict[str, dict[str, float]]:
    """Error statistics (px) per state set and predictor."""
    cfg = ControllerConfig()
    preds = {
        "constant_depth": HorizonPredictor(PAPER_INTRINSICS, cfg.Ts, cfg.Np),
        "propagated_depth": HorizonPredictor(
            PAPER_INTRINSICS, cfg.Ts, cfg.Np, propagate_depth=True
        ),
    }
    rng = np.random.default_rng(seed)
    results: dict[str, dict[str, list[np.ndarray]]] = {"random": {}, "test1": {}}
    tmax, dmax = cfg.twist_max, cfg.du_max
    for _ in range(samples):
        cam = random_camera(rng, cfg)
        u_prev = rng.uniform(-tmax, tmax)
        u = np.clip(u_prev + rng.uniform(-dmax, dmax), -tmax, tmax)
        for k, v in prediction_errors(cam, u_prev, u, preds).items():
            results["random"].setdefault(k, []).append(v)
    run = simulate(make_controller("fampc", cfg), paper_scenario("test1"), DESIRED_FEATURES, 6.0)
    cam = paper_scenario("test1")
    u_prev = np.zeros(6)
    for u in run.twists:
        for k, v in prediction_errors(cam, u_prev, u, preds).items():
            results["test1"].setdefault(k, []).append(v)
        cam.step(u, cfg.Ts)
        u_prev = u
    stats: dict[str, dict[str, float]] = {}
    for set_name, per in results.items():
        for name, errs in per.items():
            e = np.array(errs)  # (K, Np)
            stats[f"{set_name}/{name}"] = {
                "mean_final_step_px": float(e[:, -1].mean()),
                "p95_final_step_px": float(np.percentile(e[:, -1], 95)),
                "max_px": float(e.max()),
                "mean_over_horizon_px": float(e.mean()),
            }
    return stats


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=500, help="random states (default 500)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print one JSON object instead")
    args = ap.parse_args(argv)
    if args.samples < 1:
        ap.error("--samples must be >= 1")
    stats = study(args.samples, args.seed)
    if args.json:
        print(json.dumps(stats))
        return 0
    print(f"{'states/predictor':36s} {'mean@Np':>9s} {'p95@Np':>9s} {'max':>9s} {'mean':>9s}  (px)")
    for k, v in stats.items():
        print(
            f"{k:36s} {v['mean_final_step_px']:9.4f} {v['p95_final_step_px']:9.4f} "
            f"{v['max_px']:9.4f} {v['mean_over_horizon_px']:9.4f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
