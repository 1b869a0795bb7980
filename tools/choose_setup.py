"""Search the tag placement whose viewing poses an arm (the UR3 by default) reaches best.

The robot base stays at the world origin. By the base joint's symmetry (its range is
+-2 pi) only the tag's distance ``x`` (m, along the world x axis), height ``z`` (m above
the table top) and the direction of its face matter: the face normal is tilted by
``elev`` (deg) from the vertical toward the azimuth ``az`` (deg; 180: facing the base).
The tag frame is ``Rz(az) Ry(elev) Rz(-90 deg)`` (flat and upright seen from a camera
above it at ``elev = 0``). Each placement is scored on the envelope "depth 0.15-0.45 m,
every rotation about the optical axis, tilt <= 30 deg in eight directions"
(:mod:`ibvs_sim.experiment.workspace`, continuation only) over every IK branch, where a pose is
*good* when it is reachable with manipulability >= 2x the IK's threshold: first the size
(grid points of depth x tilt) of the largest fully good box "depth range around the goal's
depth, every roll, every direction, tilt <= t"
(:func:`ibvs_sim.experiment.workspace.measured_envelope`), then the good fraction of the whole
envelope. The search is SciPy's
differential evolution (seeded, so the result is reproducible).

The optimum is rounded (1 mm, 0.1 deg) and the tag's in-plane turn chosen by
:func:`choose_in_plane_yaw`; the IK seed is the branch's solution of the reference pose.

    python tools/choose_setup.py [--robot ur3] [--workers 2] [--maxiter 12] [--json]
    python tools/choose_setup.py --only 0.543 0.042 36.2 209.6   # skip the search
"""

from __future__ import annotations

import argparse
import functools
import json
import sys

import numpy as np
from scipy.optimize import differential_evolution
from scipy.spatial.transform import Rotation

from ibvs_sim.core.frames import make_T
from ibvs_sim.experiment import workspace as ws
from ibvs_sim.sim.ik import IkConfig
from ibvs_sim.sim.kinematics import arm_kinematics, manipulability_batch

#: The scoring envelope (coarser in roll than the analysis' default, eight directions).
SEARCH_GRID = ws.WorkspaceGrid(
    depths_m=(0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45),
    rolls_deg=tuple(np.arange(-180.0, 180.1, 30.0)),
    tilts_deg=(0.0, 15.0, 30.0),
    directions_deg=tuple(np.arange(0.0, 359.0, 45.0)),
)
#: Search bounds: x (m), z (m), elev (deg), az (deg) (the UR3's; a longer arm's x goes to
#: the table's far end, 0.75 m).
BOUNDS = [(0.15, 0.65), (0.0, 0.45), (0.0, 90.0), (0.0, 360.0)]
LONG_ARM_BOUNDS = [(0.15, 0.75), (0.0, 0.45), (0.0, 90.0), (0.0, 360.0)]
THRESHOLD = IkConfig().manipulability_threshold


def tag_pose(x: float, z: float, elev: float, az: float, psi: float = -90.0) -> np.ndarray:
    """``T_world_tag`` (4, 4) of a placement; ``psi`` (deg) turns the tag in its plane."""
    R = Rotation.from_euler("ZYZ", [az, elev, psi], degrees=True).as_matrix()
    return make_T(R, [x, 0.0, z])


def choose_in_plane_yaw(p: np.ndarray, q_root: np.ndarray, robot: str = "ur3") -> dict:
    """The tag's in-plane turn ``psi`` (deg) for a placement ``(x, z, elev, az)``.

    It does not change the envelope (every roll is in it). It is chosen so that Test 2's
    initial camera yaw (world, fixed-axis x-y-z) equals Table 4's -1.648 rad: the roots
    of that equation on a 1 deg scan, refined by Brent's method; among them the one whose
    Test 1, Test 2 and visibility starts have the largest smallest manipulability.
    """
    from scipy.optimize import brentq

    from ibvs_sim.experiment.scenario import load_scenario
    from ibvs_sim.experiment.setup_pose import camera_pose_for_features, solve_joint_angles

    t2 = load_scenario("test2", robot=robot)
    T_tag_cam2 = camera_pose_for_features(t2, t2.initial_px)

    def yaw_err(psi: float) -> float:
        R = (tag_pose(*p, psi=psi) @ T_tag_cam2)[:3, :3]
        e = Rotation.from_matrix(R).as_euler("xyz")[2] + 1.648
        return (e + np.pi) % (2 * np.pi) - np.pi

    grid = np.arange(-180.0, 180.0, 1.0)
    vals = np.array([yaw_err(g) for g in grid])
    roots = [
        brentq(yaw_err, a, b)
        for a, b, va, vb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True)
        if va * vb < 0 and abs(va - vb) < 1.0
    ]
    q_range = ws.model_joint_ranges(robot)
    best: dict = {"psi": None, "min_start_manipulability": -1.0}
    for psi in roots:
        T = tag_pose(*p, psi=psi)
        seeds = ws.find_branches(
            T @ ws.viewing_pose(0.2, 0, 0, 0), q_root, q_range, n_seeds=0, robot=robot
        )
        if not seeds:
            continue
        ms = []
        for name in ("test1", "test2", "visibility"):
            sc = load_scenario(name, robot=robot)
            try:
                q = solve_joint_angles(
                    T @ camera_pose_for_features(sc, sc.initial_px), seeds[0], robot=robot
                )
            except Exception:
                ms.append(0.0)
                continue
            chain = arm_kinematics(robot)
            ms.append(float(manipulability_batch(chain.camera_jacobian(chain.poses(q)))[0]))
        if min(ms) > best["min_start_manipulability"]:
            best = {
                "psi": float(psi),
                "min_start_manipulability": min(ms),
                "q_seed": seeds[0].round(2).tolist(),
            }
    return best


def score(p: np.ndarray, robot: str = "ur3") -> dict:
    """Best branch's envelope coverage for one placement ``(x, z, elev, az)``."""
    res = ws.analyse_workspace(
        tag_pose(*p),
        None,
        grid=SEARCH_GRID,
        threshold=THRESHOLD,
        ref_depth_m=0.2,
        exact=False,
        robot=robot,
    )
    env = ws.envelope_mask(res.grid, 0.45, 30.0, 0.15)
    best = {"box_points": 0, "good": 0.0, "q_root": None}
    for bm in res.branches:
        s = ws.branch_summary(res, bm, env)
        box = ws.measured_envelope(res, bm)
        if (box["points"], s["good"]) > (best["box_points"], best["good"]):
            best = {
                **s,
                "box_points": int(box["points"]),
                "box": box,
                "q_root": bm.q_root.round(4).tolist(),
            }
    return {"x": float(p[0]), "z": float(p[1]), "elev": float(p[2]), "az": float(p[3]), **best}


def objective(p: np.ndarray, robot: str = "ur3") -> float:
    s = score(p, robot)
    return -(s["box_points"] + s["good"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="ur3", help="the arm (a key of ROBOTS)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--maxiter", type=int, default=12)
    ap.add_argument("--popsize", type=int, default=8)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", nargs=4, type=float, default=None, metavar=("X", "Z", "ELEV", "AZ"))
    a = ap.parse_args(argv)
    if a.only is not None:
        from types import SimpleNamespace

        sol = SimpleNamespace(x=np.array(a.only), nfev=0)
    else:
        sol = differential_evolution(
            functools.partial(objective, robot=a.robot),
            BOUNDS if a.robot == "ur3" else LONG_ARM_BOUNDS,
            seed=0,
            maxiter=a.maxiter,
            popsize=a.popsize,
            tol=1e-4,
            polish=False,
            workers=a.workers,
            updating="deferred",
            disp=not a.json,
        )
    x = np.array([round(float(v), n) for v, n in zip(sol.x, (3, 3, 1, 1), strict=True)])
    best = score(x, a.robot)
    yaw = choose_in_plane_yaw(x, np.array(best["q_root"]), a.robot)
    best |= yaw
    T = tag_pose(*x, psi=yaw["psi"])
    best["position_m"] = T[:3, 3].round(4).tolist()
    best["rpy_deg"] = (
        Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True).round(3).tolist()
    )
    best["evaluations"] = int(sol.nfev)
    best["optimum"] = sol.x.tolist()
    print(json.dumps(best) if a.json else best)
    return 0


if __name__ == "__main__":
    sys.exit(main())
