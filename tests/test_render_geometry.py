"""The wrist camera's rendered pixels and depth against the pinhole model.

Oracles: marker spheres placed at known 3D points (their image is the conic the pinhole
model predicts), AprilTag corners at known 3D points, and the exact planar depth of the
tag and table planes obtained by intersecting each pixel ray with the plane.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import ibvs_sim  # noqa: F401  (selects the EGL backend before mujoco is imported)

# isort: split
import cv2
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import RenderBackendError
from ibvs_sim.core.frames import inv_T, make_T, transform_points
from ibvs_sim.sim import scene, ur3_dh
from ibvs_sim.sim.render import RgbdRenderer
from ibvs_sim.sim.target import corners_in_tag
from ibvs_sim.vision import DetectorOptions, TagDetector

N_MARKERS = 12
MARKER_R = 0.004
#: Where unused markers wait: under the table, out of every view.
_PARK = [0.0, 0.0, -0.3]
#: Arm configurations: the default view and views tilted and turned away from it (rad).
CONFIGS = [
    scene.DEFAULT_Q,
    scene.DEFAULT_Q + np.array([0.05, 0.10, -0.15, 0.20, 0.15, 0.6]),
    scene.DEFAULT_Q + np.array([-0.08, -0.12, 0.10, -0.25, -0.10, -1.2]),
    scene.DEFAULT_Q + np.array([0.0, 0.05, 0.05, 0.1, 0.3, 2.5]),
]


@pytest.fixture(scope="module")
def marker_scene():
    """UR3 scene plus red mocap marker spheres; a renderer of its wrist camera."""
    spec = scene.build_scene_spec()
    spec.add_material(name="marker_red", rgba=[1, 0, 0, 1], emission=1.0, specular=0.0)
    for i in range(N_MARKERS):
        body = spec.worldbody.add_body(name=f"marker{i}", mocap=True, pos=_PARK)
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[MARKER_R, 0, 0],
            material="marker_red",
            contype=0,
            conaffinity=0,
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    with RgbdRenderer(model, scene.CAMERA) as renderer:
        yield model, data, renderer


def _park_markers(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    for i in range(N_MARKERS):
        data.mocap_pos[model.body(f"marker{i}").mocapid[0]] = _PARK


def _sphere_image_centre(K: np.ndarray, C: np.ndarray, r: float) -> np.ndarray:
    """Centre (px) of the ellipse imaging a sphere (centre C, camera frame, m; radius r, m)."""
    Q = np.outer(C, C) - (C @ C - r * r) * np.eye(3)  # tangent cone m^T Q m = 0
    Kinv = np.linalg.inv(K)
    Qp = Kinv.T @ Q @ Kinv
    return np.linalg.solve(Qp[:2, :2], -Qp[:2, 2])


def test_marker_spheres_land_on_their_pinhole_projection(marker_scene) -> None:
    model, data, renderer = marker_scene
    intr = renderer.intrinsics
    rng = np.random.default_rng(5)
    uu, vv = np.meshgrid(np.linspace(70, 570, 4), np.linspace(70, 410, 3))
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    errors = []
    for q in CONFIGS[:3]:
        scene.set_joint_positions(model, data, q)
        # Marker positions: chosen in the camera frame of the *DH* pose, so the MJCF
        # camera pose is part of what is tested.
        Z = rng.uniform(0.15, 0.28, size=N_MARKERS)
        P_cam = intr.unproject(pix + rng.uniform(-15, 15, size=pix.shape), Z)
        P_world = transform_points(ur3_dh.fk_camera(q), P_cam)
        for i, p in enumerate(P_world):
            data.mocap_pos[model.body(f"marker{i}").mocapid[0]] = p
        mujoco.mj_forward(model, data)
        rgb, _ = renderer.render(data)
        mask = ((rgb[..., 0] > 200) & (rgb[..., 1] < 60) & (rgb[..., 2] < 60)).astype(np.uint8)
        n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        assert n - 1 == N_MARKERS, f"expected {N_MARKERS} marker blobs, found {n - 1}"
        # Expected image centres from the pinhole model: Intrinsics and T_world_cam.
        P_model_cam = transform_points(inv_T(renderer.T_world_cam(data)), P_world)
        expected = np.array([_sphere_image_centre(intr.K, C, MARKER_R) for C in P_model_cam])
        # Perspective shifts the ellipse centre outward from the projected sphere centre by
        # about (r / Z)^2 times its distance from the principal point: at most ~0.2 px here.
        assert np.abs(expected - intr.project(P_model_cam)).max() < 0.25
        for c, area in zip(centroids[1:], stats[1:, cv2.CC_STAT_AREA], strict=True):
            assert area > 100
            d = np.linalg.norm(expected - c, axis=1)
            errors.append(d.min())
    errors = np.array(errors)
    assert errors.size == 3 * N_MARKERS
    print(f"marker error mean {errors.mean():.3f} px, max {errors.max():.3f} px")
    assert errors.max() < 0.5, f"max marker error {errors.max():.3f} px"
    assert errors.mean() < 0.15


def test_tag_corners_detected_at_their_pinhole_projection(marker_scene) -> None:
    model, data, renderer = marker_scene
    intr = renderer.intrinsics
    _park_markers(model, data)
    # OpenCV's ArUco corners with cornerSubPix (no edge refinement), named p1..p4 from the
    # tag's data cells (OpenCV's own order depends on how its dictionary stores the code).
    detector = TagDetector(DetectorOptions(refinement="subpix"))
    side = 0.10
    errors = []
    for q in CONFIGS:
        scene.set_joint_positions(model, data, q)
        rgb, _ = renderer.render(data)
        detected = detector.find_corners(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
        assert detected is not None
        T_cam_tag = inv_T(renderer.T_world_cam(data)) @ scene.tag_pose(model, data)
        expected = intr.project(transform_points(T_cam_tag, corners_in_tag(side)))
        errors.extend(np.linalg.norm(detected - expected, axis=1))
    errors = np.array(errors)
    assert errors.size == 4 * len(CONFIGS)
    print(f"corner error mean {errors.mean():.3f} px, max {errors.max():.3f} px")
    assert errors.max() < 0.5, f"max corner error {errors.max():.3f} px"


def _plane_depth(intr, T_cam_plane: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Planar depth Z (m) where each pixel ray meets the plane z = 0 of ``T_cam_plane``."""
    n = T_cam_plane[:3, 2]
    p0 = T_cam_plane[:3, 3]
    rays = np.column_stack([intr.pixel_to_normalized(pixels), np.ones(len(pixels))])
    return (n @ p0) / (rays @ n)


def _points_in_polygon(pixels: np.ndarray, poly: np.ndarray, margin: float) -> np.ndarray:
    contour = poly.astype(np.float32).reshape(-1, 1, 2)
    return np.array(
        [cv2.pointPolygonTest(contour, (float(u), float(v)), True) > margin for u, v in pixels]
    )


def test_depth_is_the_exact_planar_z_of_tag_and_table(marker_scene) -> None:
    model, data, renderer = marker_scene
    _park_markers(model, data)
    intr = renderer.intrinsics
    tag_half = 0.5 * 0.10 * 10 / 8  # printed face, white margin included
    vv, uu = np.mgrid[0 : intr.height : 4, 0 : intr.width : 4]
    pixels = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    tilted = make_T(Rotation.from_euler("xyz", [0.35, -0.25, 0.4]).as_matrix(), [0.30, 0.10, 0.06])
    checked = 0
    for q, T_world_tag in [
        (CONFIGS[0], scene.DEFAULT_T_WORLD_TAG),
        (CONFIGS[1], scene.DEFAULT_T_WORLD_TAG),
        (CONFIGS[0], tilted),
    ]:
        scene.set_joint_positions(model, data, q, forward=False)
        scene.set_tag_pose(model, data, T_world_tag)
        _, depth = renderer.render(data)
        z = depth[pixels[:, 1].astype(int), pixels[:, 0].astype(int)]
        T_cam_world = inv_T(renderer.T_world_cam(data))
        T_cam_tag = T_cam_world @ T_world_tag
        face = np.array([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]]) * tag_half
        tag_poly = intr.project(transform_points(T_cam_tag, face))
        on_tag = _points_in_polygon(pixels, tag_poly, margin=2.0)
        err_tag = np.abs(z[on_tag] - _plane_depth(intr, T_cam_tag, pixels[on_tag]))
        print(f"depth error tag {err_tag.max() * 1e3:.4f} mm", end=", ")
        assert on_tag.sum() > 300 and err_tag.max() < 1e-3, err_tag.max()
        # Table top (z = 0): away from the tag (and its shadowless plate) and the robot base.
        Z_table = _plane_depth(intr, T_cam_world, pixels)
        hit = np.column_stack([intr.pixel_to_normalized(pixels) * Z_table[:, None], Z_table])
        hit_world = transform_points(inv_T(T_cam_world), hit)
        plate_poly = intr.project(transform_points(T_cam_tag, face * 1.2 - [0, 0, 0.004]))
        on_table = (
            ~_points_in_polygon(pixels, plate_poly, margin=-4.0)
            & (np.linalg.norm(hit_world[:, :2], axis=1) > 0.09)
            & (np.abs(hit_world[:, 0] - 0.25) < 0.53)
            & (np.abs(hit_world[:, 1]) < 0.48)
        )
        err_table = np.abs(z[on_table] - Z_table[on_table])
        print(f"table {err_table.max() * 1e3:.4f} mm")
        assert on_table.sum() > 3000 and err_table.max() < 1e-3, err_table.max()
        checked += on_tag.sum() + on_table.sum()
    assert checked > 10000
    scene.set_tag_pose(model, data, scene.DEFAULT_T_WORLD_TAG)


def test_overview_camera_sees_the_robot() -> None:
    model = scene.build_scene()
    data = mujoco.MjData(model)
    scene.reset_scene(model, data)
    with RgbdRenderer(model, scene.OVERVIEW_CAMERA) as renderer:
        rgb, depth = renderer.render(data)
        base = transform_points(inv_T(renderer.T_world_cam(data)), [[0.0, 0.0, 0.05]])
        u, v = np.round(PAPER_INTRINSICS.project(base)[0]).astype(int)
        # The base housing is 0.045 m in radius; its centre pixel shows the base, not the table.
        Z = base[0, 2]
        assert abs(depth[v, u] - Z) < 0.05
        assert 0 < rgb.mean() < 250


_BACKEND_SCRIPT = textwrap.dedent(
    """
    import sys
    from ibvs_sim.core.errors import RenderBackendError
    try:
        from ibvs_sim.sim.render import RgbdRenderer
        from ibvs_sim.sim.scene import CAMERA, build_scene
        import mujoco  # (after the package's guarded import of it)
        model = build_scene()
        RgbdRenderer(model, CAMERA).render(mujoco.MjData(model))  # the context: 1st frame
    except RenderBackendError as exc:
        print("RenderBackendError:", exc)
        sys.exit(3)
    sys.exit(0)
    """
)


@pytest.mark.parametrize("backend", ["osmesa", "no-such-backend", "disable"])
def test_unusable_gl_backend_raises_an_actionable_error(backend: str) -> None:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = backend
    proc = subprocess.run(
        [sys.executable, "-c", _BACKEND_SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    # (osmesa: the library is not installed on the machines this project runs on)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "MUJOCO_GL=egl" in proc.stdout
    assert "apt-get install libegl1" in proc.stdout
    assert repr(backend) in proc.stdout


def test_render_backend_error_is_a_runtime_error() -> None:
    assert issubclass(RenderBackendError, RuntimeError)
