"""Cost per frame of each effect of a non-ideal camera (free-flying camera over the tag).

    python tools/bench_camera.py [--frames N] [--json]

Prints the median milliseconds per 640x480 frame, wall clock and CPU (this process's
threads, the renderer's included: on a shared machine the wall clock also counts the
other processes' turns), of: the ideal render, the lens (a wider
render and its remap), exposure and rolling shutter (``subframes`` renders), image noise,
stereo depth (the whole image, and the pixels the detector reads), the detection through
the lens, and the realsense profile's whole frame, alone and with its detection. The rows
run in turn, ``--frames`` times each after one warm-up frame, so a load that comes and goes
on a shared machine spreads over all of them.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import ibvs_sim  # noqa: F401  (selects the EGL backend)

# isort: split
import mujoco
import numpy as np

from ibvs_sim.core.frames import make_T
from ibvs_sim.sensor.camera import FrameFormer
from ibvs_sim.sensor.camera.image_noise import add_image_noise
from ibvs_sim.sensor.camera.moving import moving_scene
from ibvs_sim.sensor.camera.stereo import stereo_depth
from ibvs_sim.sensor.camera_config import REALSENSE, CameraConfig, DepthConfig
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.vision.detector import DetectorOptions, TagDetector


def _rows(frames: int) -> dict[str, dict[str, float]]:
    model = build_freecam_model()
    data = mujoco.MjData(model)
    T = make_T(np.diag([1.0, -1.0, -1.0]), [0.02, 0.01, 0.3])
    twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    scene = moving_scene(data, lambda d, P: set_camera_pose(model, d, P), T, twist)
    rng = np.random.default_rng(0)
    det = TagDetector(DetectorOptions(tag_side_m=0.1))
    ideal = FrameFormer(model, CAMERA, CameraConfig())
    lens = FrameFormer(model, CAMERA, CameraConfig(distortion=REALSENSE.distortion))
    rs = FrameFormer(model, CAMERA, REALSENSE)
    stereo = FrameFormer(
        model, CAMERA, CameraConfig(depth=DepthConfig(model="stereo")), renderer=ideal.renderer
    )
    frame = ideal.form(scene, 0.0)
    linear = frame.rgb.astype(np.float32)
    f_rs = rs.form(scene, 0.0, rng)

    def stereo_read() -> None:
        f = stereo.form(scene, 0.0, rng)
        det.detect(f.rgb, f.depth, stereo.intrinsics)

    def realsense_detect() -> None:
        f = rs.form(scene, 0.0, rng)
        det.detect(f.rgb, f.depth, rs.intrinsics, lens=rs.lens)

    jobs: dict[str, Callable[[], object]] = {
        "ideal render (one pass)": lambda: ideal.form(scene, 0.0),
        "lens: wider render + remap": lambda: lens.form(scene, 0.0),
    }
    for k in (4, 8, 16):
        cam = CameraConfig(exposure_s=0.008, readout_s=0.015, subframes=k)
        f = FrameFormer(model, CAMERA, cam, renderer=ideal.renderer)
        jobs[f"exposure 8 ms + rolling shutter 15 ms, {k} subframes"] = lambda f=f: f.form(
            scene, 0.0
        )
    glob = FrameFormer(model, CAMERA, CameraConfig(exposure_s=0.008), renderer=ideal.renderer)
    jobs["exposure 8 ms, global shutter, 8 subframes"] = lambda: glob.form(scene, 0.0)
    jobs["image noise"] = lambda: add_image_noise(linear, REALSENSE, rng)
    jobs["stereo depth, whole image"] = lambda: stereo_depth(
        frame.depth, REALSENSE.depth, 383.57, rng
    )
    jobs["stereo depth, pixels read: render + detection"] = stereo_read
    jobs["realsense frame (all effects)"] = lambda: rs.form(scene, 0.0, rng)
    jobs["realsense frame + detection"] = realsense_detect
    jobs["detection, pinhole"] = lambda: det.detect(frame.rgb, frame.depth, ideal.intrinsics)
    jobs["detection through the lens"] = lambda: det.detect(
        f_rs.rgb, np.asarray(f_rs.depth), rs.intrinsics, lens=rs.lens
    )
    wall: dict[str, list[float]] = {name: [] for name in jobs}
    cpu: dict[str, list[float]] = {name: [] for name in jobs}
    for fn in jobs.values():
        fn()  # warm-up
    for _ in range(frames):
        for name, fn in jobs.items():
            t, c = time.perf_counter(), time.process_time()
            fn()
            cpu[name].append(time.process_time() - c)
            wall[name].append(time.perf_counter() - t)
    return {
        name: {
            "wall_ms": 1e3 * float(np.median(wall[name])),
            "cpu_ms": 1e3 * float(np.median(cpu[name])),
        }
        for name in jobs
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--json", action="store_true", help="print the rows as JSON (ms)")
    args = ap.parse_args()
    rows = _rows(args.frames)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    width = max(len(r) for r in rows)
    print(f"{'':<{width}}  {'wall ms':>8}  {'CPU ms':>8}")
    for name, ms in rows.items():
        print(f"{name:<{width}}  {ms['wall_ms']:8.2f}  {ms['cpu_ms']:8.2f}")


if __name__ == "__main__":
    main()
