"""Time ``detect_tag`` (detection + refinement + depth) on rendered 640x480 RGB-D frames.

Frames come from seeded random views of the tag (0.25-0.6 m, tilts up to 45 degrees, any
in-plane rotation), rendered once before timing; only the detection is timed. Stage
medians (gray + decoding, edge refinement, plane fit, occlusion test) are timed
separately on the same frames.

With ``--track`` the frames are short camera paths instead (each a random view followed
by frames that move the camera a few millimetres and a fraction of a degree per frame, as
in servoing): a :class:`~ibvs_sim.vision.TagTracker` detects along each path, and the
medians of the windowed frames (found near the previous corners) and of the full-frame
searches (the first frame of each path) are reported, with the same full-frame benchmark
run on the same frames for comparison.

Usage:
    python tools/bench_vision.py [--n 300] [--seed 0] [--backend opencv|apriltag3]
                                 [--track] [--path-length 10] [--json]
"""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import argparse
import json
import sys
import time
from collections import Counter

import cv2
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ibvs_sim.core.frames import inv_T, make_T, transform_points
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.target import TagSpec, corners_world
from ibvs_sim.vision import BACKENDS, DetectorOptions, TagTracker, detect_tag
from ibvs_sim.vision.depth import check_occlusion, fit_tag_plane
from ibvs_sim.vision.detector import TagDetector, _gray
from ibvs_sim.vision.edges import refine_corners_by_edges


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """Camera pose T_world_cv looking at a point near the face-up tag at the origin."""
    tilt = np.arccos(rng.uniform(np.cos(np.radians(45.0)), 1.0))
    az, roll = rng.uniform(0.0, 2 * np.pi, size=2)
    R = (
        Rotation.from_rotvec(tilt * np.array([np.cos(az), np.sin(az), 0.0])).as_matrix()
        @ np.diag([1.0, -1.0, -1.0])
        @ Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix()
    )
    look = np.array([*rng.uniform(-0.04, 0.04, size=2), 0.0])
    return make_T(R, look - rng.uniform(0.25, 0.6) * R[:, 2])


def step_pose(T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``T`` moved by up to 3 mm and turned by up to 0.6 degrees (one servo period)."""
    dR = Rotation.from_rotvec(rng.uniform(-1.0, 1.0, size=3) * np.radians(0.35)).as_matrix()
    return make_T(T[:3, :3] @ dR, T[:3, 3] + rng.uniform(-1.0, 1.0, size=3) * 0.0017)


def render_frames(n: int, seed: int, path_length: int = 1) -> tuple[list, list, object]:
    """``n`` frames (rgb, depth) with the whole tag in view, their true corners, intrinsics.

    With ``path_length`` > 1 the frames come in camera paths of that many frames.
    """
    side = TagSpec().side_m
    model = build_freecam_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    frames, truths = [], []
    with RgbdRenderer(model, CAMERA) as renderer:
        K = renderer.intrinsics
        T = random_pose(rng)
        while len(frames) < n:
            T = random_pose(rng) if len(frames) % path_length == 0 else step_pose(T, rng)
            set_camera_pose(model, data, T)
            T_cv_world = inv_T(renderer.T_world_cam(data))
            px = K.project(transform_points(T_cv_world, corners_world(model, data, side)))
            if not K.in_image(px, margin=15.0).all():
                if len(frames) % path_length:
                    del (
                        frames[-(len(frames) % path_length) :],
                        truths[-(len(truths) % path_length) :],
                    )
                continue
            frames.append(renderer.render(data))
            truths.append(px)
    return frames, truths, K


def percentiles_ms(seconds: list[float], cpu_seconds: list[float] | None = None) -> dict:
    """Wall-clock percentiles (ms) and, when given, the median process CPU time (ms).

    On a shared machine the CPU time (all of the process's threads) is not inflated by
    waiting for a core, so it is reported next to the wall-clock times.
    """
    ms = 1e3 * np.asarray(seconds)
    out = {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_ms": float(ms.mean()),
        "max_ms": float(ms.max()),
    }
    if cpu_seconds is not None:
        out["cpu_median_ms"] = float(1e3 * np.median(cpu_seconds))
    return out


class Clock:
    """Wall-clock and process CPU time of a block, appended to two lists (s)."""

    def __init__(self, wall: list[float], cpu: list[float]) -> None:
        self.wall, self.cpu = wall, cpu

    def __enter__(self) -> None:
        self._w, self._c = time.perf_counter(), time.process_time()

    def __exit__(self, *exc: object) -> None:
        self.wall.append(time.perf_counter() - self._w)
        self.cpu.append(time.process_time() - self._c)


def time_stages(frames: list, K: object, backend: str) -> dict[str, float]:
    """Median time (ms) of each pipeline stage on the frames (full-frame search)."""
    det = TagDetector(DetectorOptions(backend=backend))
    opt = det.options.depth
    t = {"gray_and_decode": [], "edge_refinement": [], "plane_fit": [], "occlusion_test": []}
    for rgb, depth in frames:
        t0 = time.perf_counter()
        corners = det.find_corners(_gray(rgb))
        t1 = time.perf_counter()
        if corners is None:
            continue
        gray = _gray(rgb)
        t1b = time.perf_counter()
        refined = refine_corners_by_edges(gray, corners).corners
        t2 = time.perf_counter()
        plane = fit_tag_plane(depth, refined, K, opt)
        t3 = time.perf_counter()
        if plane.ok:
            check_occlusion(depth, refined, K, plane, opt)
        t4 = time.perf_counter()
        t["gray_and_decode"].append(t1 - t0)
        t["edge_refinement"].append(t2 - t1b)
        t["plane_fit"].append(t3 - t2)
        t["occlusion_test"].append(t4 - t3)
    return {k: float(1e3 * np.median(v)) for k, v in t.items()}


def full_frame_run(frames: list, truths: list, K: object, backend: str) -> dict:
    """``detect_tag`` on every frame, full frame: times, statuses, corner errors."""
    for rgb, depth in frames[:10]:  # warm up: build the cached detector, touch the code
        detect_tag(rgb, depth, K, backend=backend)
    times, cpu, statuses, errors = [], [], Counter(), []
    for (rgb, depth), px in zip(frames, truths, strict=True):
        with Clock(times, cpu):
            det = detect_tag(rgb, depth, K, backend=backend)
        statuses[det.status] += 1
        errors.append(np.linalg.norm(det.corners_px - px, axis=1))
    err = np.asarray(errors)
    return {
        "detect_tag": percentiles_ms(times, cpu),
        "statuses": dict(statuses),
        "corner_error_px": {"mean": float(np.nanmean(err)), "max": float(np.nanmax(err))},
    }


def tracking_run(frames: list, truths: list, K: object, backend: str, path_length: int) -> dict:
    """A tracker along each path: times of windowed and full-frame frames, errors."""
    tracker = TagTracker(TagDetector(DetectorOptions(backend=backend)))
    for rgb, depth in frames[:10]:  # warm up
        tracker.detect(rgb, depth, K)
    times: dict[bool, tuple[list[float], list[float]]] = {True: ([], []), False: ([], [])}
    statuses, errors = Counter(), []
    for i, ((rgb, depth), px) in enumerate(zip(frames, truths, strict=True)):
        if i % path_length == 0:
            tracker.reset()
        wall: list[float] = []
        cpu: list[float] = []
        with Clock(wall, cpu):
            det = tracker.detect(rgb, depth, K)
        kind = times[tracker.detector.last_windowed]
        kind[0].extend(wall)
        kind[1].extend(cpu)
        statuses[det.status] += 1
        errors.append(np.linalg.norm(det.corners_px - px, axis=1))
    err = np.asarray(errors)

    def summary(wall: list[float], cpu: list[float]) -> dict:
        return {"frames": len(wall), **(percentiles_ms(wall, cpu) if wall else {})}

    return {
        "windowed": summary(*times[True]),
        "full_frame": summary(*times[False]),
        "statuses": dict(statuses),
        "corner_error_px": {"mean": float(np.nanmean(err)), "max": float(np.nanmax(err))},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="number of frames (default 300)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random views")
    ap.add_argument("--backend", default="opencv", choices=sorted(BACKENDS))
    ap.add_argument("--track", action="store_true", help="camera paths and a TagTracker")
    ap.add_argument("--path-length", type=int, default=10, help="frames per path (--track)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.n < 1 or args.path_length < 2:
        print("error: --n must be >= 1 and --path-length >= 2", file=sys.stderr)
        return 2

    path_length = args.path_length if args.track else 1
    frames, truths, K = render_frames(args.n, args.seed, path_length)
    result = {
        "frames": args.n,
        "image": f"{K.width}x{K.height}",
        "backend": args.backend,
        **full_frame_run(frames, truths, K, args.backend),
        "stage_median_ms": time_stages(frames, K, args.backend),
        "opencv": cv2.__version__,
    }
    if args.track:
        result["tracking"] = tracking_run(frames, truths, K, args.backend, path_length)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    d = result["detect_tag"]
    print(
        f"detect_tag ({args.backend}) on {args.n} rendered {result['image']} frames, full "
        f"frame: median {d['median_ms']:.2f} ms, p90 {d['p90_ms']:.2f} ms, "
        f"p99 {d['p99_ms']:.2f} ms, max {d['max_ms']:.2f} ms; CPU median "
        f"{d['cpu_median_ms']:.2f} ms"
    )
    stages = ", ".join(f"{k} {v:.2f}" for k, v in result["stage_median_ms"].items())
    print(f"stage medians (ms): {stages}")
    e = result["corner_error_px"]
    print(
        f"statuses {result['statuses']}; corner error mean {e['mean']:.3f} px, "
        f"max {e['max']:.3f} px"
    )
    if args.track:
        tr = result["tracking"]
        for key in ("windowed", "full_frame"):
            t = tr[key]
            if t["frames"]:
                print(
                    f"tracking, {key}: {t['frames']} frames, median {t['median_ms']:.2f} ms, "
                    f"p90 {t['p90_ms']:.2f} ms, p99 {t['p99_ms']:.2f} ms; CPU median "
                    f"{t['cpu_median_ms']:.2f} ms"
                )
        e = tr["corner_error_px"]
        print(
            f"tracking statuses {tr['statuses']}; corner error mean {e['mean']:.3f} px, "
            f"max {e['max']:.3f} px"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
