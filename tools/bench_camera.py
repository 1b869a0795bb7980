"""Cost per frame of each effect of a non-ideal camera (free-flying camera over the tag).

    python tools/bench_camera.py [--frames N]

Prints the median milliseconds per 640x480 frame of: the ideal render, the lens (a wider
render and its remap), exposure and rolling shutter (``subframes`` renders), image noise,
stereo depth, the detection through the lens, and the realsense profile's whole frame.
"""

from __future__ import annotations

import argparse
import time

import ibvs_sim  # noqa: F401  (selects the EGL backend)

# isort: split
import mujoco
import numpy as np

from ibvs_sim.core.frames import make_T
from ibvs_sim.sensor.camera import FrameFormer
from ibvs_sim.sensor.camera.image_noise import add_image_noise
from ibvs_sim.sensor.camera.moving import moving_scene
from ibvs_sim.sensor.camera.stereo import stereo_depth
from ibvs_sim.sensor.camera_config import REALSENSE, CameraConfig
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.vision.detector import DetectorOptions, TagDetector


def _median_ms(fn, n: int) -> float:
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10)
    n = ap.parse_args().frames
    model = build_freecam_model()
    data = mujoco.MjData(model)
    T = make_T(np.diag([1.0, -1.0, -1.0]), [0.02, 0.01, 0.3])
    twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    scene = moving_scene(data, lambda d, P: set_camera_pose(model, d, P), T, twist)
    rng = np.random.default_rng(0)
    rows: list[tuple[str, float]] = []
    ideal = FrameFormer(model, CAMERA, CameraConfig())
    rows.append(("ideal render (one pass)", _median_ms(lambda: ideal.form(scene, 0.0), n)))
    lens = FrameFormer(model, CAMERA, CameraConfig(distortion=REALSENSE.distortion))
    rows.append(("lens: wider render + remap", _median_ms(lambda: lens.form(scene, 0.0), n)))
    for k in (4, 8, 16):
        cam = CameraConfig(exposure_s=0.008, readout_s=0.015, subframes=k)
        f = FrameFormer(model, CAMERA, cam, renderer=ideal.renderer)
        rows.append(
            (
                f"exposure + rolling shutter, {k} subframes",
                _median_ms(lambda f=f: f.form(scene, 0.0), n),
            )
        )
    frame = ideal.form(scene, 0.0)
    rows.append(("image noise", _median_ms(lambda: add_image_noise(frame.rgb, REALSENSE, rng), n)))
    rows.append(
        (
            "stereo depth",
            _median_ms(lambda: stereo_depth(frame.depth, REALSENSE.depth, 383.57, rng), n),
        )
    )
    rs = FrameFormer(model, CAMERA, REALSENSE)
    rows.append(("realsense frame (all effects)", _median_ms(lambda: rs.form(scene, 0.0, rng), n)))
    f_rs = rs.form(scene, 0.0, rng)
    det = TagDetector(DetectorOptions(tag_side_m=0.1))
    rows.append(
        (
            "detection, pinhole",
            _median_ms(lambda: det.detect(frame.rgb, frame.depth, ideal.intrinsics), n),
        )
    )
    rows.append(
        (
            "detection through the lens",
            _median_ms(lambda: det.detect(f_rs.rgb, f_rs.depth, rs.intrinsics, lens=rs.lens), n),
        )
    )
    width = max(len(r[0]) for r in rows)
    for name, ms in rows:
        print(f"{name:<{width}}  {ms:8.2f} ms")


if __name__ == "__main__":
    main()
