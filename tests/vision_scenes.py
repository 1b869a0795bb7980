"""Scenes, camera poses and ground truth shared by the vision tests."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.frames import inv_T, make_T, transform_points
from ibvs_sim.sim.freecam_scene import build_freecam_spec
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.target import TagSpec, corners_world

SIDE = TagSpec().side_m
#: OpenCV camera orientation that sees the face-up tag upright (R_world_cv = R_tag_cv).
R_UPRIGHT = np.diag([1.0, -1.0, -1.0])
OCCLUDER = "occluder"
#: Where the occluder waits when a test does not use it (far below the floor).
OCCLUDER_AWAY = (0.0, 0.0, -5.0)


def view_pose(
    dist: float,
    tilt_deg: float = 0.0,
    tilt_azimuth_deg: float = 0.0,
    roll_deg: float = 0.0,
    look_at: tuple[float, float] = (0.0, 0.0),
) -> NDArray[np.float64]:
    """Camera pose T_world_cv looking at ``look_at`` on the tag plane from ``dist`` metres.

    The optical axis makes ``tilt_deg`` with the tag normal (tilted about a horizontal
    axis at ``tilt_azimuth_deg``); ``roll_deg`` turns the camera about its optical axis,
    which turns the tag the other way in the image.
    """
    az = np.radians(tilt_azimuth_deg)
    axis = np.array([np.cos(az), np.sin(az), 0.0])
    R = (
        Rotation.from_rotvec(axis * np.radians(tilt_deg)).as_matrix()
        @ R_UPRIGHT
        @ Rotation.from_rotvec([0.0, 0.0, np.radians(roll_deg)]).as_matrix()
    )
    target = np.array([look_at[0], look_at[1], 0.0])
    return make_T(R, target - dist * R[:, 2])


def project_corners(
    T_world_cv: NDArray, intrinsics: Intrinsics, side_m: float = SIDE
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pixels (4, 2) and planar depths (4,) of the face-up tag's corners p1..p4 at the origin."""
    h = 0.5 * side_m
    P_world = np.array([[h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0]])
    P = transform_points(inv_T(T_world_cv), P_world)
    return intrinsics.project(P), P[:, 2]


def random_views(
    rng: np.random.Generator,
    n: int,
    intrinsics: Intrinsics = PAPER_INTRINSICS,
    dist: tuple[float, float] = (0.25, 0.6),
    max_tilt_deg: float = 45.0,
    margin_px: float = 15.0,
) -> list[NDArray[np.float64]]:
    """``n`` seeded camera poses with the whole tag at least ``margin_px`` inside the image."""
    poses = []
    while len(poses) < n:
        T = view_pose(
            dist=rng.uniform(*dist),
            tilt_deg=np.degrees(np.arccos(rng.uniform(np.cos(np.radians(max_tilt_deg)), 1.0))),
            tilt_azimuth_deg=rng.uniform(0.0, 360.0),
            roll_deg=rng.uniform(0.0, 360.0),
            look_at=tuple(rng.uniform(-0.04, 0.04, size=2)),
        )
        px, _ = project_corners(T, intrinsics)
        if intrinsics.in_image(px, margin=margin_px).all():
            poses.append(T)
    return poses


def truth(
    model: mujoco.MjModel, data: mujoco.MjData, renderer: RgbdRenderer, side_m: float = SIDE
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ground-truth pixels (4, 2) and planar depths (4,) of p1..p4 from the simulator state."""
    P = transform_points(inv_T(renderer.T_world_cam(data)), corners_world(model, data, side_m))
    return renderer.intrinsics.project(P), P[:, 2]


def build_occluder_model(
    rgba: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 1.0),
    half_size: tuple[float, float, float] = (0.015, 0.015, 0.005),
    intrinsics: Intrinsics = PAPER_INTRINSICS,
) -> mujoco.MjModel:
    """The free-camera scene plus a movable (mocap) box ``occluder`` of the given colour."""
    spec = build_freecam_spec(TagSpec(), intrinsics)
    spec.modelname = "ibvs_freecam_occluder"
    body = spec.worldbody.add_body(name=OCCLUDER, mocap=True, pos=list(OCCLUDER_AWAY))
    body.add_geom(
        name=OCCLUDER,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half_size),
        rgba=list(rgba),
        contype=0,
        conaffinity=0,
    )
    return spec.compile()


def place_occluder(model: mujoco.MjModel, data: mujoco.MjData, pos: NDArray | tuple) -> None:
    """Move the occluder box's centre to ``pos`` (world, m) and update kinematics."""
    data.mocap_pos[model.body(OCCLUDER).mocapid[0]] = np.asarray(pos, dtype=float)
    mujoco.mj_forward(model, data)


def corner_hidden(
    model: mujoco.MjModel, data: mujoco.MjData, renderer: RgbdRenderer, side_m: float = SIDE
) -> NDArray[np.bool_]:
    """Whether the ray from the camera to each true corner (4,) hits the occluder first."""
    origin = renderer.T_world_cam(data)[:3, 3]
    gid = model.geom(OCCLUDER).id
    hidden = np.zeros(4, dtype=bool)
    geomid = np.zeros(1, dtype=np.int32)
    for k, p in enumerate(corners_world(model, data, side_m)):
        vec = p - origin
        dist = mujoco.mj_ray(model, data, origin, vec, None, 1, -1, geomid)
        hidden[k] = geomid[0] == gid and 0 <= dist < 1.0
    return hidden
