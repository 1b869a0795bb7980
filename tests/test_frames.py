"""SE(3) helpers and frame conventions against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, logm
from scipy.spatial.transform import Rotation

from ibvs_sim.core import frames


def _twist_matrix(xi: np.ndarray) -> np.ndarray:
    M = np.zeros((4, 4))
    M[:3, :3] = frames.hat(xi[3:])
    M[:3, 3] = xi[:3]
    return M


@pytest.mark.parametrize("seed", range(20))
def test_se3_exp_equals_matrix_exponential_and_log_inverts_it(seed: int) -> None:
    rng = np.random.default_rng(seed)
    xi = rng.normal(size=6) * [0.3, 0.3, 0.3, 1.0, 1.0, 1.0]
    # The log returns the rotation angle in [0, pi]; keep the test twist in that range.
    xi[3:] *= min(1.0, 3.0 / np.linalg.norm(xi[3:]))
    if seed == 0:
        xi[3:] = 0.0
    T = frames.se3_exp(xi)
    np.testing.assert_allclose(T, expm(_twist_matrix(xi)), atol=1e-12)
    np.testing.assert_allclose(frames.se3_log(T), xi, atol=1e-9)


def test_so3_log_near_pi_and_against_scipy() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        R = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        np.testing.assert_allclose(
            frames.so3_log(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-6
        )
    w = np.array([0.0, 0.6, 0.8]) * (np.pi - 1e-6)
    np.testing.assert_allclose(frames.so3_log(frames.so3_exp(w)), w, atol=1e-5)


def test_adjoint_maps_body_twists_to_world_twists() -> None:
    rng = np.random.default_rng(1)
    T = frames.se3_exp(rng.normal(size=6))
    xi_b = rng.normal(size=6)
    # T exp(xi_b t) = exp((Ad xi_b) t) T
    lhs = T @ expm(_twist_matrix(xi_b) * 1e-3)
    rhs = expm(_twist_matrix(frames.adjoint(T) @ xi_b) * 1e-3) @ T
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_inverse_and_transform_points() -> None:
    rng = np.random.default_rng(2)
    T = frames.se3_exp(rng.normal(size=6))
    np.testing.assert_allclose(frames.inv_T(T), np.linalg.inv(T), atol=1e-12)
    P = rng.normal(size=(5, 3))
    Ph = np.c_[P, np.ones(5)] @ T.T
    np.testing.assert_allclose(frames.transform_points(T, P), Ph[:, :3], atol=1e-12)


def test_body_twist_between_recovers_a_constant_twist() -> None:
    rng = np.random.default_rng(4)
    T0 = frames.se3_exp(rng.normal(size=6))
    xi = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    T1 = T0 @ frames.se3_exp(xi * 0.04)
    np.testing.assert_allclose(frames.body_twist_between(T0, T1, 0.04), xi, atol=1e-9)


def test_mujoco_and_opencv_camera_frames() -> None:
    # A MuJoCo camera looks along its -z with +y up; the OpenCV frame looks along +z, y down.
    R = frames.R_MJCAM_CV
    np.testing.assert_allclose(R @ [0, 0, 1], [0, 0, -1])
    np.testing.assert_allclose(R @ [0, 1, 0], [0, -1, 0])
    xi_cv = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    xi_mj = frames.twist_cv_to_mjcam(xi_cv)
    np.testing.assert_allclose(xi_mj, [0.1, -0.2, -0.3, 0.4, -0.5, -0.6])
    np.testing.assert_allclose(frames.twist_mjcam_to_cv(xi_mj), xi_cv)
    # Same physical motion: moving along the optical axis
    q = Rotation.random(random_state=5).as_quat()
    np.testing.assert_allclose(frames.quat_xyzw_to_wxyz(q), [q[3], q[0], q[1], q[2]])
    np.testing.assert_allclose(frames.quat_wxyz_to_xyzw(frames.quat_xyzw_to_wxyz(q)), q)
    # logm check of se3_log on one case
    T = frames.se3_exp(xi_cv)
    L = np.real(logm(T))
    np.testing.assert_allclose(frames.se3_log(T), [*L[:3, 3], L[2, 1], L[0, 2], L[1, 0]], atol=1e-9)


@pytest.mark.parametrize("angle", [1e-9, 1e-6, 1e-4, 1e-3, 0.5, np.pi - 1e-5])
def test_logs_are_accurate_at_small_and_large_angles(angle: float) -> None:
    axis = np.array([0.48, -0.6, 0.64])
    xi = np.concatenate([[0.01, -0.02, 0.03], angle * axis])
    R = Rotation.from_rotvec(xi[3:]).as_matrix()
    np.testing.assert_allclose(frames.so3_log(R), xi[3:], rtol=1e-7, atol=1e-15)
    np.testing.assert_allclose(frames.se3_log(frames.se3_exp(xi)), xi, rtol=1e-6, atol=1e-14)
