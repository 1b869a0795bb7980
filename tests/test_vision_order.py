"""Feature order p1..p4 (marker's BR, TR, TL, BL) at every in-plane rotation."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before MuJoCo is imported)

# isort: split
import mujoco
import numpy as np
import pytest
from vision_scenes import SIDE, truth, view_pose

from ibvs_sim.sim.freecam_scene import set_camera_pose
from ibvs_sim.vision import FEATURE_NAMES, detect_tag


def test_feature_names():
    assert FEATURE_NAMES == ("bottom_right", "top_right", "top_left", "bottom_left")


@pytest.mark.parametrize(("dist", "tilt_deg"), [(0.35, 0.0), (0.45, 35.0)])
def test_order_through_a_full_turn(scene, dist, tilt_deg):
    """Rotating the camera about its optical axis every 15 degrees keeps p_i on corner i."""
    model, data, renderer = scene
    K = renderer.intrinsics
    for roll in range(0, 360, 15):
        set_camera_pose(
            model, data, view_pose(dist, tilt_deg=tilt_deg, tilt_azimuth_deg=60.0, roll_deg=roll)
        )
        det = detect_tag(*renderer.render(data), K)
        px, _ = truth(model, data, renderer)
        assert det.ok, (roll, det.detail)
        # Each detected corner is nearest its own true corner, and close to it.
        d = np.linalg.norm(det.corners_px[:, None, :] - px[None, :, :], axis=2)
        assert np.array_equal(d.argmin(axis=1), np.arange(4)), roll
        assert np.diag(d).max() < 0.8, roll


def test_upright_layout(scene):
    """Seen upright, p1 is bottom-right, p2 top-right, p3 top-left, p4 bottom-left."""
    model, data, renderer = scene
    set_camera_pose(model, data, view_pose(0.35))
    det = detect_tag(*renderer.render(data), renderer.intrinsics)
    (u1, v1), (u2, v2), (u3, v3), (u4, v4) = det.corners_px
    c = det.corners_px.mean(axis=0)
    assert u1 > c[0] and v1 > c[1]
    assert u2 > c[0] and v2 < c[1]
    assert u3 < c[0] and v3 < c[1]
    assert u4 < c[0] and v4 > c[1]


def test_tag_rotated_instead_of_camera(scene):
    """Turning the tag itself (not the camera) gives the same order."""
    model, data, renderer = scene
    bid = model.body("tag").mocapid[0]
    q0 = data.mocap_quat[bid].copy()
    try:
        for yaw in np.radians([40.0, 130.0, 220.0, 310.0]):
            data.mocap_quat[bid] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            set_camera_pose(model, data, view_pose(0.4, tilt_deg=20.0))
            det = detect_tag(*renderer.render(data), renderer.intrinsics, tag_side_m=SIDE)
            px, _ = truth(model, data, renderer)
            assert det.ok, det.detail
            assert np.linalg.norm(det.corners_px - px, axis=1).max() < 0.8
    finally:
        data.mocap_quat[bid] = q0
        mujoco.mj_forward(model, data)
