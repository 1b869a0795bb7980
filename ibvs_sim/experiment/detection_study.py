"""Detection under motion: detection rate and corner error against camera speed, exposure
and rolling shutter, for each detector backend (free-flying camera over the tag).

Each of ``views`` seeded random views (distance, tilt, roll, where the tag sits in the
image) gets one random direction of linear and one of angular velocity; at speed ``s`` the
camera moves with the twist ``(s * d_v, s * d_w)`` (m/s, rad/s, OpenCV camera frame) for
every combination of exposure and readout, so every cell sees the same views and
directions (paired). The camera is the scenario's (the realsense profile by default: lens,
image noise, stereo depth) with the exposure and readout of the cell; its frame's time
(the middle row's exposure middle) is when the camera is at the view's pose. The corners
are detected through the true lens (the believed calibration is exact here) and compared
with the exact pinhole projection of the true corners at the frame's time; a detection
counts when its status is "ok". The frame's noise is seeded by (seed, view, cell).
The figure: :func:`ibvs_sim.plots.detection_study.figure`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, make_T, se3_exp, transform_points
from ibvs_sim.sensor.camera.formation import FrameFormer
from ibvs_sim.sensor.camera.moving import moving_scene
from ibvs_sim.sensor.camera_config import REALSENSE, CameraConfig
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.sim.target import TagSpec, corners_world
from ibvs_sim.vision.backends import BACKENDS
from ibvs_sim.vision.detector import DetectorOptions, TagDetector

#: OpenCV camera orientation that sees the face-up tag upright.
_R_UPRIGHT = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class StudyConfig:
    """What the study sweeps.

    Attributes:
        views: Random views (each seen in every cell).
        seed: Seed of the views, the directions and the frames' noise.
        speeds: Speeds ``s``: ``s`` m/s of linear and ``s`` rad/s of angular velocity.
        exposures_s: Exposure times (s).
        readouts_s: Rolling-shutter readouts (s; 0 = a global shutter).
        backends: Detector backends.
        camera: The camera (its exposure and readout are each cell's).
        dist_m: Range of the distance from the camera to the point it looks at (m).
        max_tilt_deg: Largest angle between the optical axis and the tag's normal (deg).
        margin_px: The tag's corners lie this far inside the (distorted) image at least.
        worst: How many worst cases to keep (largest corner errors, and misses).
    """

    views: int = 24
    seed: int = 0
    speeds: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3)
    exposures_s: tuple[float, ...] = (0.002, 0.008, 0.020)
    readouts_s: tuple[float, ...] = (0.0, 0.015)
    backends: tuple[str, ...] = ("opencv", "apriltag3")
    camera: CameraConfig = field(default_factory=lambda: REALSENSE)
    dist_m: tuple[float, float] = (0.25, 0.6)
    max_tilt_deg: float = 40.0
    margin_px: float = 20.0
    worst: int = 8

    def __post_init__(self) -> None:
        if self.views < 1:
            raise ConfigError(f"views = {self.views!r} is invalid: at least 1")
        for b in self.backends:
            if b not in BACKENDS:
                raise ConfigError(f"backend {b!r} is invalid: allowed: {', '.join(BACKENDS)}")
        for name, values in (
            ("speeds", self.speeds),
            ("exposures_s", self.exposures_s),
            ("readouts_s", self.readouts_s),
        ):
            if not values or not all(math.isfinite(v) and v >= 0.0 for v in values):
                raise ConfigError(f"{name} = {list(values)!r} is invalid: numbers >= 0")

    def cells(self) -> list[tuple[float, float]]:
        """The (exposure_s, readout_s) combinations."""
        return list(itertools.product(self.exposures_s, self.readouts_s))


@dataclass(frozen=True)
class View:
    """A camera pose at the frame's time and the directions it moves in.

    Attributes:
        T_world_cam: OpenCV camera pose (4, 4) in the world at the frame's time.
        direction_v: Unit direction of the linear velocity (3,), camera frame.
        direction_w: Unit direction of the angular velocity (3,), camera frame.
        dist_m: Distance to the point looked at (m).
        tilt_deg: Angle between the optical axis and the tag's normal (deg).
    """

    T_world_cam: NDArray[np.float64]
    direction_v: NDArray[np.float64]
    direction_w: NDArray[np.float64]
    dist_m: float
    tilt_deg: float

    def twist(self, speed: float) -> NDArray[np.float64]:
        """The twist (6,) at ``speed`` (m/s and rad/s)."""
        return np.concatenate([speed * self.direction_v, speed * self.direction_w])


def _unit(rng: np.random.Generator) -> NDArray[np.float64]:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def sample_views(config: StudyConfig, former: FrameFormer, corners: NDArray) -> list[View]:
    """Seeded views whose tag corners (world, (4, 3)) lie ``margin_px`` inside the lens's
    image, with their directions of motion."""
    rng = np.random.default_rng([config.seed, 0])
    K, lens = former.intrinsics, former.lens
    out: list[View] = []
    cos_max = math.cos(math.radians(config.max_tilt_deg))
    while len(out) < config.views:
        dist = float(rng.uniform(*config.dist_m))
        tilt = math.degrees(math.acos(rng.uniform(cos_max, 1.0)))
        az = rng.uniform(0.0, 2.0 * math.pi)
        axis = np.array([math.cos(az), math.sin(az), 0.0])
        R = (
            Rotation.from_rotvec(axis * math.radians(tilt)).as_matrix()
            @ _R_UPRIGHT
            @ Rotation.from_rotvec([0.0, 0.0, rng.uniform(0.0, 2.0 * math.pi)]).as_matrix()
        )
        target = np.array([*rng.uniform(-0.05, 0.05, size=2), 0.0])
        T = make_T(R, target - dist * R[:, 2])
        px = K.project(transform_points(inv_T(T), corners))
        direction_v, direction_w = _unit(rng), _unit(rng)
        if K.in_image(lens.distort(px), margin=config.margin_px).all():
            out.append(View(T, direction_v, direction_w, dist, tilt))
    return out


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def run_study(
    config: StudyConfig, progress: Callable[[int, int], None] | None = None
) -> dict[str, Any]:
    """Run the study (module docstring); returns the JSON-ready results.

    Returns:
        ``config``; ``rows``: one per (backend, exposure_s, readout_s, speed) with
        ``frames``, ``detected``, ``rate``, the corner error's ``median_px``, ``p95_px``
        and ``max_px`` (all corners of the detected frames) and the corner depths'
        ``depth_median_m``; ``worst``: the largest mean corner errors; ``misses``: the
        frames without a detection (status and reason).
    """
    model = build_freecam_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    side = TagSpec().side_m
    corners = corners_world(model, data, side)
    cells = config.cells()
    formers = {
        cell: FrameFormer(
            model,
            CAMERA,
            dataclasses.replace(config.camera, exposure_s=cell[0], readout_s=cell[1]),
        )
        for cell in cells
    }
    detectors = {
        b: TagDetector(DetectorOptions(backend=b, tag_side_m=side)) for b in config.backends
    }
    first = next(iter(formers.values()))
    views = sample_views(config, first, corners)
    K = first.intrinsics
    errors: dict[tuple, list[float]] = {}
    depth_errors: dict[tuple, list[float]] = {}
    counts: dict[tuple, list[int]] = {}
    worst: list[dict[str, Any]] = []
    misses: list[dict[str, Any]] = []
    total = len(views) * len(cells) * len(config.speeds)
    done = 0
    place = lambda d, T: set_camera_pose(model, d, T)  # noqa: E731
    try:
        for i, view in enumerate(views):
            P_cam = transform_points(inv_T(view.T_world_cam), corners)
            truth_px, truth_z = K.project(P_cam), P_cam[:, 2]
            for ci, cell in enumerate(cells):
                former = formers[cell]
                t_mid = former.frame_time_s(0.0)
                for si, speed in enumerate(config.speeds):
                    xi = view.twist(speed)
                    T0 = view.T_world_cam @ se3_exp(-t_mid * xi)
                    rng = np.random.default_rng([config.seed, 1, i, ci, si])
                    frame = former.form(moving_scene(data, place, T0, xi), 0.0, rng)
                    for b, det in detectors.items():
                        key = (b, cell[0], cell[1], speed)
                        found = det.detect(frame.rgb, frame.depth, K, lens=former.lens)
                        c = counts.setdefault(key, [0, 0])
                        c[0] += 1
                        case = {
                            "view": i,
                            "backend": b,
                            "exposure_s": cell[0],
                            "readout_s": cell[1],
                            "speed": speed,
                            "dist_m": view.dist_m,
                            "tilt_deg": view.tilt_deg,
                            "image_speed_px_s": _image_speed(view, speed, K.fx),
                        }
                        if not found.ok:
                            misses.append({**case, "status": found.status, "detail": found.detail})
                            continue
                        c[1] += 1
                        err = np.linalg.norm(found.corners_px - truth_px, axis=1)
                        errors.setdefault(key, []).extend(err.tolist())
                        depth_errors.setdefault(key, []).extend(
                            np.abs(found.depths - truth_z).tolist()
                        )
                        worst.append({**case, "mean_error_px": float(err.mean())})
                    done += 1
                    if progress is not None:
                        progress(done, total)
    finally:
        for f in formers.values():
            f.close()
    rows = []
    for key, (frames, detected) in counts.items():
        b, exposure, readout, speed = key
        e = errors.get(key, [])
        rows.append(
            {
                "backend": b,
                "exposure_s": exposure,
                "readout_s": readout,
                "speed": speed,
                "frames": frames,
                "detected": detected,
                "rate": detected / frames,
                "median_px": _percentile(e, 50),
                "p95_px": _percentile(e, 95),
                "max_px": max(e) if e else None,
                "depth_median_m": _percentile(depth_errors.get(key, []), 50),
            }
        )
    worst.sort(key=lambda w: -w["mean_error_px"])
    return {
        "config": {
            **{k: v for k, v in dataclasses.asdict(config).items() if k not in ("camera", "worst")},
            "camera": {
                k: v
                for k, v in dataclasses.asdict(config.camera).items()
                if k not in ("exposure_s", "readout_s")
            },
        },
        "rows": rows,
        "worst": worst[: config.worst],
        "misses": misses[: config.worst],
        "miss_count": len(misses),
    }


def _image_speed(view: View, speed: float, fx: float) -> float:
    """A rough image speed (px/s) of the tag's centre: ``fx (|v_xy| / Z + |w_xy|)``."""
    v, w = speed * view.direction_v, speed * view.direction_w
    return float(fx * (np.linalg.norm(v[:2]) / view.dist_m + np.linalg.norm(w[:2])))


def table(results: dict[str, Any]) -> str:
    """The rows as a Markdown table (rate, median and p95 corner error)."""
    lines = [
        "| backend | exposure (ms) | readout (ms) | speed | rate | median (px) | p95 (px) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(
        results["rows"], key=lambda r: (r["backend"], r["readout_s"], r["exposure_s"], r["speed"])
    ):
        med = "-" if r["median_px"] is None else f"{r['median_px']:.3f}"
        p95 = "-" if r["p95_px"] is None else f"{r['p95_px']:.3f}"
        lines.append(
            f"| {r['backend']} | {1e3 * r['exposure_s']:g} | {1e3 * r['readout_s']:g} | "
            f"{r['speed']:g} | {r['rate']:.2f} | {med} | {p95} |"
        )
    return "\n".join(lines)


__all__ = ["StudyConfig", "View", "run_study", "sample_views", "table"]
