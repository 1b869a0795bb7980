"""Calibration errors: the oracle through the true lens and back, the IK through the believed
mount, every MPC converging with a calibration 20 % off and a 3 deg / 1 cm hand-eye error."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ibvs_sim.core.frames import adjoint, body_twist_between
from ibvs_sim.experiment.robust_bounds import rotation_gain
from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.sensor.camera_config import CalibrationConfig, CameraConfig
from ibvs_sim.studies.suite import ACCEL_TOLERANCE, SPEED_TOLERANCE, task_row

NO_NOISE = {"pixel_noise_px": 0.0, "depth_noise_k_per_m": 0.0, "drop_probability": 0.0}


def _scenario(name: str = "test1", camera: CameraConfig | None = None, **calibration: object):
    sc = load_scenario(name)
    return sc.replace(
        camera=camera or CameraConfig(),
        calibration=CalibrationConfig(**calibration),  # type: ignore[arg-type]
        sensor=dataclasses.replace(sc.sensor, **NO_NOISE),
    )


def _radial_undistort(r_b: float, k1: float) -> float:
    """The root near ``r_b`` of ``r (1 + k1 r^2) = r_b`` (radial lens, k1 only)."""
    roots = np.roots([k1, 0.0, 1.0, -r_b])
    real = roots[np.abs(roots.imag) < 1e-12].real
    return float(real[np.argmin(np.abs(real - r_b))])


@pytest.mark.parametrize("k1", [-0.2, 0.2])
def test_oracle_undistorted_with_the_true_lens_is_the_exact_pinhole_projection(k1: float) -> None:
    lens = (k1, 0.05, 0.001, -0.002, 0.01)
    sc = _scenario("test2", camera=CameraConfig(distortion=lens))
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        assert loop.source.lens is not None  # the round trip is taken
        for _ in range(6):
            det = loop.source.measure(loop.data)
            exact = sc.intrinsics.project(loop.exact_corners())
            assert det.status == "ok"
            np.testing.assert_allclose(det.corners_px, exact, atol=1e-6)
            # the image points themselves (OpenCV's projection through the lens) are not
            img, _ = cv2.projectPoints(
                loop.exact_corners(), np.zeros(3), np.zeros(3), sc.intrinsics.K, np.array(lens)
            )
            img = img.reshape(-1, 2)
            assert np.abs(img - exact).max() > 0.5
            loop.act(np.array([0.02, -0.01, 0.01, 0.05, 0.03, -0.04]))


def test_oracle_with_a_focal_length_error_undistorts_as_the_believed_lens_predicts() -> None:
    k1, sx, sy = -0.15, 1.2, 0.85
    sc = _scenario(
        "test1", camera=CameraConfig(distortion=(k1, 0, 0, 0, 0)), intrinsics_scale=(sx, sy)
    )
    K = sc.intrinsics
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        det = loop.source.measure(loop.data)
        P = loop.exact_corners()
    # the true image point, through the true lens (by hand)
    x, y = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]
    f = 1 + k1 * (x * x + y * y)
    u_d, v_d = K.fx * x * f + K.cx, K.fy * y * f + K.cy
    # the believed calibration's normalized point, undistorted with k1, in believed pixels
    xb, yb = (u_d - K.cx) / (sx * K.fx), (v_d - K.cy) / (sy * K.fy)
    for i in range(4):
        r_b = float(np.hypot(xb[i], yb[i]))
        s = _radial_undistort(r_b, k1) / r_b
        expected = (sx * K.fx * xb[i] * s + K.cx, sy * K.fy * yb[i] * s + K.cy)
        np.testing.assert_allclose(det.corners_px[i], expected, atol=1e-6)


def test_oracle_with_an_ideal_lens_sees_no_focal_length_error() -> None:
    """Pixels are measured in the true image: a wrong focal length alone leaves them as
    they are (it acts through the controller's interaction matrix)."""
    sc = _scenario("test1", intrinsics_scale=(0.7, 1.3), principal_offset_px=(15.0, -10.0))
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        det = loop.source.measure(loop.data)
        np.testing.assert_allclose(
            det.corners_px, sc.intrinsics.project(loop.exact_corners()), atol=1e-9
        )
        assert loop.believed_intrinsics.fx == pytest.approx(0.7 * sc.intrinsics.fx)
        assert loop.controller.intrinsics is loop.believed_intrinsics


def test_the_ik_moves_the_believed_camera_frame_with_the_commanded_twist() -> None:
    sc = _scenario("test1", hand_eye_xyz_m=(0.01, -0.005, 0.004), hand_eye_rpy_deg=(3.0, -2.0, 4.0))
    twist = np.array([0.03, -0.02, 0.025, 0.08, -0.06, 0.05])
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        T_err = sc.calibration.mount_error(loop._R_flange_cam())
        loop.act(twist)  # ramp in
        T_cam0 = loop.camera_pose()
        _, measured = loop.act(twist)
        T_cam1 = loop.camera_pose()
    believed = body_twist_between(T_cam0 @ T_err, T_cam1 @ T_err, sc.controller.Ts)
    # the believed frame moves as commanded, within the IK's tracking error (about 1e-4
    # without a mount error)
    np.testing.assert_allclose(believed, twist, atol=5e-4)
    # the true camera (measured from its simulated poses) moves otherwise, by the motion
    # of the same rigid body seen from the true frame: Ad(T_cam_believed) twist
    assert np.abs(measured - twist).max() > 2e-3
    np.testing.assert_allclose(measured, adjoint(T_err) @ twist, atol=5e-4)
    np.testing.assert_allclose(measured, body_twist_between(T_cam0, T_cam1, 0.04), atol=1e-12)
    # the believed mount is the true one moved by the error, in the flange frame
    R_fc = loop._R_flange_cam()
    np.testing.assert_allclose(R_fc @ T_err[:3, 3], [0.01, -0.005, 0.004], atol=1e-12)


def _rotated_box_factors(T_err: np.ndarray, v_max: float, w_max: float) -> tuple[float, float]:
    """How far the true camera's speed components can exceed a box bound that holds in the
    believed frame: the believed twist ``(v, w)`` is the true one ``Ad(T_err) (v, w)``, so
    ``|w_true_i| <= w_max sum_j |R_ij|`` and ``|v_true_i| <= v_max sum_j |R_ij| + w_max
    sum_j |([p]x R)_ij|``; returned over ``v_max`` and ``w_max``."""
    A = np.abs(adjoint(T_err))
    lin = float(np.max(A[:3, :3].sum(1) * v_max + A[:3, 3:].sum(1) * w_max)) / v_max
    ang = float(np.max(A[3:, 3:].sum(1)))
    return lin, ang


@pytest.mark.parametrize("name", ["test1", "test2"])
@pytest.mark.parametrize("controller", ["fampc", "mpc-l", "mpc-h", "nmpc"])
def test_every_mpc_converges_within_the_bounds_with_a_calibration_20_percent_off(
    name: str, controller: str
) -> None:
    """Converged, no stall, inside the image bounds, the acceleration within the suite's
    1.15x; the speed within the suite's 1.02x of the bound the controller can keep: its
    box holds in the believed camera frame, which a 3 deg mount error rotates against the
    true one (about 1.07x at most per component, :func:`_rotated_box_factors`)."""
    scale = (1.2, 1.2) if name == "test1" else (0.8, 0.8)
    sc = load_scenario(name)
    cal = CalibrationConfig(
        intrinsics_scale=scale,
        hand_eye_xyz_m=(0.01 / np.sqrt(3),) * 3,
        hand_eye_rpy_deg=(3.0 / np.sqrt(3),) * 3,
    )
    sc = sc.replace(calibration=cal)
    with ServoLoop(sc, controller, oracle=True) as loop:
        T_err = cal.mount_error(loop._R_flange_cam())
        tr = loop.run()
    c = sc.controller
    row = task_row(tr, sc, name)  # the suite's row: its checks, on the scenario's bounds
    assert row["converged"] and not row["stalled"], row
    assert row["visibility_violation_px"] == 0.0, row
    assert max(row["accel_ratio_linear"], row["accel_ratio_angular"]) <= ACCEL_TOLERANCE, row
    lin, ang = _rotated_box_factors(T_err, c.v_max, c.w_max)
    assert 1.05 < ang < 1.1  # the rotation's own effect, by hand
    assert row["speed_ratio_linear"] <= SPEED_TOLERANCE * lin, row
    assert row["speed_ratio_angular"] <= SPEED_TOLERANCE * ang, row
    # the error was real: the believed intrinsics are not the true ones
    assert tr.meta["calibration"]["intrinsics_scale"] == scale


def test_the_rotation_gain_bounds_every_turned_box_and_is_nearly_reached() -> None:
    rng = np.random.default_rng(7)
    for theta in (0.0, np.radians(1.0), np.radians(3.0), np.radians(10.0)):
        g = rotation_gain(theta)
        worst = 0.0
        for _ in range(4000):
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            R = Rotation.from_rotvec(n * theta * rng.uniform(0.0, 1.0) ** 0.1).as_matrix()
            worst = max(worst, float(np.abs(R).sum(axis=1).max()))
        assert worst <= g + 1e-12
        assert worst >= 1.0 + 0.85 * (g - 1.0) - 1e-12  # an upper bound, and close


@pytest.mark.parametrize("name", ["test1", "test2"])
@pytest.mark.parametrize("controller", ["fampc", "mpc-l", "mpc-h", "nmpc"])
def test_with_the_mount_uncertainty_declared_the_true_camera_keeps_the_bounds(
    name: str, controller: str
) -> None:
    """The same 20 % / 3 deg / 1 cm calibration error, with the uncertainty declared: the
    controller plans within the shrunk bounds, and the true camera keeps the scenario's
    (the suite's 1.02x speed and 1.15x acceleration) while it converges."""
    scale = (1.2, 1.2) if name == "test1" else (0.8, 0.8)
    sc = load_scenario(name)
    cal = CalibrationConfig(
        intrinsics_scale=scale,
        hand_eye_xyz_m=(0.01 / np.sqrt(3),) * 3,
        hand_eye_rpy_deg=(3.0 / np.sqrt(3),) * 3,
        mount_uncertainty_deg=3.0,
        mount_uncertainty_m=0.01,
    )
    sc = sc.replace(calibration=cal)
    tr = run_scenario(sc, controller, oracle=True)
    row = task_row(tr, sc, name)  # the suite's row: its checks, on the scenario's bounds
    assert row["converged"] and not row["stalled"], row
    assert row["visibility_violation_px"] == 0.0, row
    assert max(row["speed_ratio_linear"], row["speed_ratio_angular"]) <= SPEED_TOLERANCE, row
    assert max(row["accel_ratio_linear"], row["accel_ratio_angular"]) <= ACCEL_TOLERANCE, row
