"""Point-feature model: interaction matrix, depth rate, linearization and ZOH.

Oracles: finite differences of the exact projection of 3D points under a small camera
motion on SE(3); finite differences of the feature dynamics; numerical integration of the
linear ODE with scipy's solve_ivp.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, se3_exp, transform_points
from ibvs_sim.core.model import (
    depth_rate_matrix,
    feature_dynamics,
    interaction_matrix,
    linearize,
    state_dynamics,
    zoh,
)

K = PAPER_INTRINSICS
# a camera with distinct focal lengths and an off-centre principal point
K2 = Intrinsics(fx=500.0, fy=420.0, cx=300.0, cy=250.0, width=640, height=480)

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def random_points(rng: np.random.Generator, n: int = 4) -> np.ndarray:
    """Points (n, 3) in the camera frame in front of it, within a wide field of view."""
    Z = rng.uniform(0.15, 1.5, n)
    xy = rng.uniform(-0.8, 0.8, (n, 2)) * Z[:, None]
    return np.column_stack([xy, Z])


def moved_points(P: np.ndarray, xi: np.ndarray, h: float) -> np.ndarray:
    """Static points seen from the camera after it moves under the body twist ``xi`` for h."""
    return transform_points(inv_T(se3_exp(xi * h)), P)


def fd_jacobian(P: np.ndarray, intr: Intrinsics, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of the projection (2N, 6) and of the depth (N, 6) per twist axis."""
    cols_p, cols_z = [], []
    for j in range(6):
        xi = np.zeros(6)
        xi[j] = 1.0
        Pp, Pm = moved_points(P, xi, h), moved_points(P, xi, -h)
        cols_p.append((intr.project(Pp) - intr.project(Pm)).reshape(-1) / (2 * h))
        cols_z.append((Pp[:, 2] - Pm[:, 2]) / (2 * h))
    return np.array(cols_p).T, np.array(cols_z).T


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@settings(max_examples=60, deadline=None)
@given(seed=seeds)
def test_interaction_matrix_equals_finite_differences_of_projection(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for intr in (K, K2):
        P = random_points(rng)
        L = interaction_matrix(intr.project(P), P[:, 2], intr)
        L_fd, _ = fd_jacobian(P, intr)
        assert L.shape == (8, 6)
        assert rel_err(L, L_fd) < 1e-5
        # per column as well, so a small column cannot hide behind a large one
        for j in range(6):
            assert np.linalg.norm(L[:, j] - L_fd[:, j]) <= 1e-5 * np.linalg.norm(L_fd[:, j]) + 1e-7


@settings(max_examples=60, deadline=None)
@given(seed=seeds)
def test_depth_rate_equals_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P = random_points(rng, 5)
    LZ = depth_rate_matrix(K2.project(P), P[:, 2], K2)
    _, LZ_fd = fd_jacobian(P, K2)
    assert LZ.shape == (5, 6)
    assert rel_err(LZ, LZ_fd) < 1e-5


def test_interaction_matrix_matches_normalized_form_and_principal_point() -> None:
    # L_p = diag(fx, fy) L_x with the normalized-coordinate matrix of ViSP / Corke
    rng = np.random.default_rng(3)
    P = random_points(rng, 3)
    x, y, Z = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], P[:, 2]
    Lx = np.zeros((6, 6))
    for i in range(3):
        Lx[2 * i] = [-1 / Z[i], 0, x[i] / Z[i], x[i] * y[i], -(1 + x[i] ** 2), y[i]]
        Lx[2 * i + 1] = [0, -1 / Z[i], y[i] / Z[i], 1 + y[i] ** 2, -x[i] * y[i], -x[i]]
    S = np.kron(np.eye(3), np.diag([K2.fx, K2.fy]))
    assert np.allclose(interaction_matrix(K2.project(P), Z, K2), S @ Lx, rtol=1e-12, atol=1e-9)
    # a point on the optical axis at Z = 0.5 m
    L0 = interaction_matrix([[K.cx, K.cy]], [0.5], K)
    expect = [[-K.fx / 0.5, 0, 0, 0, -K.fx, 0], [0, -K.fy / 0.5, 0, K.fy, 0, 0]]
    assert np.allclose(L0, expect)


def test_bad_inputs_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="depths"):
        interaction_matrix([[1.0, 2.0]], [0.0], K)
    with pytest.raises(ConfigError, match="one value per point"):
        interaction_matrix([[1.0, 2.0], [3.0, 4.0]], [1.0], K)
    with pytest.raises(ConfigError, match="twist"):
        feature_dynamics([[1.0, 2.0]], [1.0], np.zeros(5), K)
    with pytest.raises(ConfigError, match="Ts"):
        zoh(np.zeros((2, 2)), np.zeros((2, 6)), np.zeros(2), 0.0)


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    P = random_points(rng)
    u = rng.uniform(-0.3, 0.3, 6)
    return K2.project(P), P[:, 2], u


@settings(max_examples=40, deadline=None)
@given(seed=seeds, propagate=st.booleans())
def test_linearization_equals_finite_differences_of_dynamics(seed: int, propagate: bool) -> None:
    rng = np.random.default_rng(seed)
    p, Z, u = _random_state(rng)
    lin = linearize(p, Z, u, K2, propagate_depth=propagate)

    def F(x: np.ndarray, uu: np.ndarray) -> np.ndarray:
        if propagate:
            return state_dynamics(x, uu, K2)
        return feature_dynamics(x.reshape(-1, 2), Z, uu, K2)

    x0 = lin.x_op
    n = x0.size
    h_x = np.where(np.arange(n) < 8, 1e-4, 1e-7)  # px steps, and m steps for depths
    A_fd = np.column_stack(
        [
            (F(x0 + h_x[i] * e, u) - F(x0 - h_x[i] * e, u)) / (2 * h_x[i])
            for i, e in enumerate(np.eye(n))
        ]
    )
    B_fd = np.column_stack([(F(x0, u + 1e-6 * e) - F(x0, u - 1e-6 * e)) / 2e-6 for e in np.eye(6)])
    assert np.allclose(lin.A_J, A_fd, rtol=1e-6, atol=1e-6)
    assert np.allclose(lin.B_J, B_fd, rtol=1e-6, atol=1e-6)
    # Eq. 9: the affine term keeps the model exact at the operating point
    assert np.allclose(lin.A_J @ x0 + lin.B_J @ u + lin.K, F(x0, u), atol=1e-8)
    assert np.allclose(lin.K, -lin.A_J @ x0, atol=1e-8)


def test_state_jacobian_vanishes_only_without_motion() -> None:
    rng = np.random.default_rng(7)
    p, Z, u = _random_state(rng)
    assert np.abs(linearize(p, Z, np.zeros(6), K).A_J).max() == 0.0
    assert np.abs(linearize(p, Z, u, K).A_J).max() > 1e-3


@settings(max_examples=25, deadline=None)
@given(seed=seeds, propagate=st.booleans())
def test_zoh_equals_numerical_integration(seed: int, propagate: bool) -> None:
    rng = np.random.default_rng(seed)
    p, Z, u_op = _random_state(rng)
    lin = linearize(p, Z, u_op, K2, propagate_depth=propagate)
    Ts = 0.04
    Ak, Bk, Mk = zoh(lin.A_J, lin.B_J, lin.K, Ts)
    x0 = lin.x_op + rng.normal(0, 5.0, lin.x_op.size) * np.where(
        np.arange(lin.x_op.size) < 8, 1.0, 0.002
    )
    u = rng.uniform(-0.3, 0.3, 6)
    sol = solve_ivp(
        lambda t, x: lin.A_J @ x + lin.B_J @ u + lin.K,
        (0.0, Ts),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    )
    assert np.allclose(Ak @ x0 + Bk @ u + Mk, sol.y[:, -1], rtol=1e-10, atol=1e-9)
    # the matrices themselves: Phi' = A Phi, Gamma' = Phi B (Gamma = int_0^t e^{A s} ds B)
    n = lin.A_J.shape[0]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        Phi = y[: n * n].reshape(n, n)
        return np.concatenate([(lin.A_J @ Phi).reshape(-1), (Phi @ lin.B_J).reshape(-1)])

    y0 = np.concatenate([np.eye(n).reshape(-1), np.zeros(n * 6)])
    sol = solve_ivp(rhs, (0.0, Ts), y0, method="DOP853", rtol=1e-12, atol=1e-13)
    assert np.allclose(sol.y[: n * n, -1].reshape(n, n), Ak, rtol=1e-10, atol=1e-11)
    assert np.allclose(sol.y[n * n :, -1].reshape(n, 6), Bk, rtol=1e-9, atol=1e-9)
