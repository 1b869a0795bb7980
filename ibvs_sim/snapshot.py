"""Render the default scene from the wrist camera: a check that the stack works."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import cv2
import mujoco
import numpy as np

from ibvs_sim.frames import inv_T, transform_points
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.scene import CAMERA, DEFAULT_Q, build_scene, reset_scene
from ibvs_sim.sim.target import TagSpec, corners_world


def depth_to_png(depth: np.ndarray) -> np.ndarray:
    """Colour-mapped uint8 BGR image of a metric depth map (near = warm), for viewing."""
    finite = np.isfinite(depth)
    lo, hi = np.percentile(depth[finite], [1, 99]) if finite.any() else (0.0, 1.0)
    scaled = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
    img = cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)
    img[~finite] = 0
    return img


def render_snapshot(out_dir: Path, tag: TagSpec | None = None) -> dict[str, Any]:
    """Render the default scene at :data:`~ibvs_sim.sim.scene.DEFAULT_Q` and write PNGs.

    Returns:
        A JSON-ready summary: file paths, camera name, intrinsics (px), the tag corners
        p1..p4 projected from ground truth (px), and the depth at the image centre (m).
    """
    tag = tag or TagSpec()
    model = build_scene(tag)
    data = mujoco.MjData(model)
    reset_scene(model, data, DEFAULT_Q)
    with RgbdRenderer(model, CAMERA) as renderer:
        rgb, depth = renderer.render(data)
        T_world_cam = renderer.T_world_cam(data)
        K = renderer.intrinsics
    out_dir.mkdir(parents=True, exist_ok=True)
    rgb_path, depth_path = out_dir / "wrist_rgb.png", out_dir / "wrist_depth.png"
    cv2.imwrite(str(rgb_path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(depth_path), depth_to_png(depth))
    corners_cam = transform_points(inv_T(T_world_cam), corners_world(model, data, tag.side_m))
    return {
        "rgb_png": str(rgb_path),
        "depth_png": str(depth_path),
        "camera": CAMERA,
        "intrinsics": asdict(K),
        "tag_corners_px": np.round(K.project(corners_cam), 2).tolist(),
        "center_depth_m": float(depth[K.height // 2, K.width // 2]),
    }
