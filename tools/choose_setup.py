"""Search the tag placement whose viewing poses the UR3 reaches best.

The robot base stays at the world origin. The tag sits on a stand facing the robot: its
centre at horizontal distance ``r`` (m) from the base axis along the azimuth of the
current default set-up, at height ``h`` (m) above the table top, its face tilted by
``beta`` (deg) toward the base about the tag's own x axis (``beta = 0``: flat on the
table, in the default in-plane orientation). Each placement is scored on the envelope
"depth 0.15-0.45 m, every rotation about the optical axis, tilt <= 30 deg in eight
directions" (:mod:`ibvs_sim.workspace`) over every IK branch: first the fraction of the
envelope reachable with manipulability >= 2x the IK's threshold, then the smallest
manipulability there. A coarse grid is searched first, then a finer grid around the best.

    python tools/choose_setup.py [--workers 2] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ibvs_sim import workspace as ws
from ibvs_sim.frames import make_T
from ibvs_sim.ik import IkConfig
from ibvs_sim.progress import ProgressBar
from ibvs_sim.scenario import TargetConfig

#: The scoring envelope (coarser in roll than the analysis' default, eight directions).
SEARCH_GRID = ws.WorkspaceGrid(
    depths_m=(0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45),
    rolls_deg=tuple(np.arange(-180.0, 180.1, 30.0)),
    tilts_deg=(0.0, 15.0, 30.0),
    directions_deg=tuple(np.arange(0.0, 359.0, 45.0)),
)
FLAT = TargetConfig()
AZIMUTH = math.atan2(FLAT.position_m[1], FLAT.position_m[0])


@dataclass(frozen=True)
class Placement:
    """A tag placement: distance ``r`` (m), height ``h`` (m), stand tilt ``beta`` (deg)."""

    r: float
    h: float
    beta: float

    def T_world_tag(self) -> np.ndarray:
        R_flat = Rotation.from_euler("xyz", FLAT.rpy_deg, degrees=True).as_matrix()
        R = R_flat @ Rotation.from_euler("x", self.beta, degrees=True).as_matrix()
        p = [self.r * math.cos(AZIMUTH), self.r * math.sin(AZIMUTH), self.h]
        return make_T(R, p)

    def rpy_deg(self) -> list[float]:
        return Rotation.from_matrix(self.T_world_tag()[:3, :3]).as_euler("xyz", degrees=True)


def score(pl: Placement) -> dict:
    """Best branch's envelope coverage for one placement."""
    thr = IkConfig().manipulability_threshold
    res = ws.analyse_workspace(
        pl.T_world_tag(), None, grid=SEARCH_GRID, threshold=thr, ref_depth_m=0.25, exact=False
    )
    env = ws.envelope_mask(res.grid, 0.45, 30.0, 0.15)
    best = {"good": -1.0, "min_manipulability": -1.0}
    for bm in res.branches:
        s = ws.branch_summary(res, bm, env)
        m = -1.0 if math.isnan(s["min_manipulability"]) else s["min_manipulability"]
        if (s["good"], m) > (best["good"], best["min_manipulability"]):
            best = {**s, "min_manipulability": m, "q_root": bm.q_root.round(4).tolist()}
    return {"r": pl.r, "h": pl.h, "beta": pl.beta, **best}


def search(placements: list[Placement], workers: int, label: str) -> list[dict]:
    bar = ProgressBar(label)
    out = []
    with ProcessPoolExecutor(workers) as ex:
        for i, row in enumerate(ex.map(score, placements), 1):
            out.append(row)
            bar(i, len(placements))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    coarse = [
        Placement(r, h, b)
        for r, h, b in itertools.product(
            np.arange(0.15, 0.451, 0.05), np.arange(0.0, 0.351, 0.05), np.arange(0, 91, 15)
        )
    ]
    rows = search(coarse, a.workers, "coarse")
    key = lambda d: (round(d["good"], 6), d["min_manipulability"])  # noqa: E731
    top = max(rows, key=key)
    fine = [
        Placement(round(top["r"] + dr, 4), round(max(top["h"] + dh, 0.0), 4), top["beta"] + db)
        for dr, dh, db in itertools.product(
            (-0.025, 0.0, 0.025), (-0.025, 0.0, 0.025), (-7.5, 0.0, 7.5)
        )
    ]
    rows_f = search(fine, a.workers, "fine")
    best = max([*rows_f, top], key=key)
    pl = Placement(best["r"], best["h"], best["beta"])
    T = pl.T_world_tag()
    best["position_m"] = T[:3, 3].round(4).tolist()
    best["rpy_deg"] = np.round(pl.rpy_deg(), 3).tolist()
    ranked = sorted(rows + rows_f, key=key, reverse=True)[:10]
    if a.json:
        print(json.dumps({"best": best, "top10": ranked}))
    else:
        for row in ranked:
            print(row)
        print("best:", best)
    return 0


if __name__ == "__main__":
    sys.exit(main())
