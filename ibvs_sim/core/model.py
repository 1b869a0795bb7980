"""Point-feature kinematics of IBVS: interaction matrix, depth rate, linearization, ZOH.

Frames and units: every point is in the OpenCV camera frame (x right, y down, z forward);
features are pixels ``(u, v)``; depths are the planar depths ``Z`` (m); the camera twist
``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s) is expressed in the same camera frame and moves
the camera past static points.

Two model states are used:

* **constant depth** (the default): ``x = p = [u1, v1, ..., uN, vN]`` (2N,), px; the depths
  are parameters held fixed over the horizon.
* **propagated depth**: ``x = [p; Z] = [u1, v1, ..., uN, vN, Z1, ..., ZN]`` (3N,), px and m;
  the depths evolve with ``Zdot = -vz + Z (x wy - y wx)``.

The feature dynamics ``pdot = F(p, u) = L(p, Z) u`` are linear in the twist, so the
linearization at ``(x_op, u_op)`` has ``K = -A_J x_op`` and ``A_J`` vanishes only when
``u_op`` does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError

#: Number of twist components.
N_TWIST = 6


def _points_and_depths(
    points_px: ArrayLike, depths: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    p = np.asarray(points_px, dtype=float)
    if p.ndim == 1 and p.size % 2 == 0:
        p = p.reshape(-1, 2)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ConfigError(f"points_px must have shape (N, 2) or (2N,), got {np.shape(points_px)}")
    z = np.asarray(depths, dtype=float).reshape(-1)
    if z.shape[0] != p.shape[0]:
        raise ConfigError(f"depths must have one value per point ({p.shape[0]}), got {z.shape[0]}")
    if not (np.all(np.isfinite(z)) and np.all(z > 0.0)):
        raise ConfigError(f"depths must be finite and > 0 m, got {z.tolist()}")
    return p, z


def _twist(twist: ArrayLike) -> NDArray[np.float64]:
    u = np.asarray(twist, dtype=float).reshape(-1)
    if u.shape[0] != N_TWIST:
        raise ConfigError(f"twist must have 6 components [v; w], got {u.shape[0]}")
    return u


def interaction_blocks(
    points_px: ArrayLike, depths: ArrayLike, intrinsics: Intrinsics
) -> NDArray[np.float64]:
    """Per-point pixel interaction matrices (N, 2, 6), px/s per (m/s, rad/s)."""
    p, Z = _points_and_depths(points_px, depths)
    return _interaction_blocks(p, Z, intrinsics)


def _interaction_blocks(
    p: NDArray[np.float64], Z: NDArray[np.float64], k: Intrinsics
) -> NDArray[np.float64]:
    fx, fy = k.fx, k.fy
    ub = p[:, 0] - k.cx
    vb = p[:, 1] - k.cy
    iz = 1.0 / Z
    L = np.empty((p.shape[0], 2, N_TWIST))
    L[:, 0, 0] = -fx * iz
    L[:, 0, 1] = 0.0
    L[:, 0, 2] = ub * iz
    L[:, 0, 3] = ub * vb / fy
    L[:, 0, 4] = -(fx + ub * ub / fx)
    L[:, 0, 5] = (fx / fy) * vb
    L[:, 1, 0] = 0.0
    L[:, 1, 1] = -fy * iz
    L[:, 1, 2] = vb * iz
    L[:, 1, 3] = fy + vb * vb / fy
    L[:, 1, 4] = -ub * vb / fx
    L[:, 1, 5] = -(fy / fx) * ub
    return L


def interaction_matrix(
    points_px: ArrayLike, depths: ArrayLike, intrinsics: Intrinsics
) -> NDArray[np.float64]:
    """Pixel interaction matrix ``L_p`` (2N, 6) of N points.

    Args:
        points_px: Pixel coordinates (N, 2), px.
        depths: Planar depths Z (N,), m.
        intrinsics: Camera intrinsics.

    Returns:
        ``L`` with ``pdot = L @ [v; w]``, rows ordered ``u1, v1, u2, v2, ...`` (px/s).
    """
    return interaction_blocks(points_px, depths, intrinsics).reshape(-1, N_TWIST)


def depth_rate_matrix(
    points_px: ArrayLike, depths: ArrayLike, intrinsics: Intrinsics
) -> NDArray[np.float64]:
    """Depth interaction rows ``L_Z`` (N, 6): ``Zdot = L_Z @ [v; w]`` (m/s)."""
    p, Z = _points_and_depths(points_px, depths)
    return _depth_rows(p, Z, intrinsics)


def _depth_rows(
    p: NDArray[np.float64], Z: NDArray[np.float64], k: Intrinsics
) -> NDArray[np.float64]:
    x = (p[:, 0] - k.cx) / k.fx
    y = (p[:, 1] - k.cy) / k.fy
    LZ = np.zeros((p.shape[0], N_TWIST))
    LZ[:, 2] = -1.0
    LZ[:, 3] = -y * Z
    LZ[:, 4] = x * Z
    return LZ


def feature_dynamics(
    points_px: ArrayLike, depths: ArrayLike, twist: ArrayLike, intrinsics: Intrinsics
) -> NDArray[np.float64]:
    """Feature velocity ``F(p, u) = L(p, Z) u`` (2N,), px/s, at fixed depths."""
    return interaction_matrix(points_px, depths, intrinsics) @ _twist(twist)


def state_dynamics(
    state: ArrayLike, twist: ArrayLike, intrinsics: Intrinsics
) -> NDArray[np.float64]:
    """Rate (3N,) of the propagated-depth state ``[p; Z]`` (3N,) under a twist."""
    x = np.asarray(state, dtype=float).reshape(-1)
    if x.size % 3:
        raise ConfigError(f"state must be [p (2N); Z (N)], got length {x.size}")
    n = x.size // 3
    p, Z = _points_and_depths(x[: 2 * n].reshape(n, 2), x[2 * n :])
    u = _twist(twist)
    L = _interaction_blocks(p, Z, intrinsics).reshape(-1, N_TWIST)
    return np.concatenate([L @ u, _depth_rows(p, Z, intrinsics) @ u])


def linearize_blocks(
    points_px: ArrayLike,
    depths: ArrayLike,
    u_op: ArrayLike,
    intrinsics: Intrinsics,
    *,
    propagate_depth: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-point Jacobians of the feature dynamics at ``(p_op, Z_op, u_op)``.

    Returns:
        ``A`` (N, nb, nb) and ``B`` (N, nb, 6) with ``nb = 2`` (state ``(u, v)`` per point)
        or ``nb = 3`` (state ``(u, v, Z)``) when ``propagate_depth``. Units: 1/s for the
        pixel block, px/(m s) and m/(px s) for the depth couplings.
    """
    p, Z = _points_and_depths(points_px, depths)
    return _jacobian_blocks(p, Z, _twist(u_op), intrinsics, propagate_depth)


def _jacobian_blocks(
    p: NDArray[np.float64],
    Z: NDArray[np.float64],
    u: NDArray[np.float64],
    k: Intrinsics,
    propagate_depth: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    fx, fy = k.fx, k.fy
    vx, vy, vz, wx, wy, wz = (float(c) for c in u)
    ub = p[:, 0] - k.cx
    vb = p[:, 1] - k.cy
    iz = 1.0 / Z
    n = p.shape[0]
    nb = 3 if propagate_depth else 2
    A = np.zeros((n, nb, nb))
    A[:, 0, 0] = vz * iz + (wx / fy) * vb - (2.0 * wy / fx) * ub
    A[:, 0, 1] = (wx / fy) * ub + (fx / fy) * wz
    A[:, 1, 0] = -(wy / fx) * vb - (fy / fx) * wz
    A[:, 1, 1] = vz * iz + (2.0 * wx / fy) * vb - (wy / fx) * ub
    L = _interaction_blocks(p, Z, k)
    if not propagate_depth:
        return A, L
    B = np.zeros((n, 3, N_TWIST))
    B[:, :2, :] = L
    B[:, 2, :] = _depth_rows(p, Z, k)
    iz2 = iz * iz
    A[:, 0, 2] = (fx * vx - ub * vz) * iz2
    A[:, 1, 2] = (fy * vy - vb * vz) * iz2
    A[:, 2, 0] = Z * wy / fx
    A[:, 2, 1] = -Z * wx / fy
    A[:, 2, 2] = (wy / fx) * ub - (wx / fy) * vb
    return A, B


@dataclass(frozen=True)
class Linearization:
    """Continuous linear model ``xdot = A_J x + B_J u + K`` around ``(x_op, u_op)`` (Eq. 9).

    Attributes:
        A_J: State Jacobian (n, n), 1/s (n = 2N, or 3N with propagated depth).
        B_J: Input Jacobian (n, 6).
        K: Affine term (n,), ``F(x_op, u_op) - A_J x_op - B_J u_op``.
        x_op: Operating state (n,), px (and m for depths).
        u_op: Operating twist (6,).
    """

    A_J: NDArray[np.float64]
    B_J: NDArray[np.float64]
    K: NDArray[np.float64]
    x_op: NDArray[np.float64]
    u_op: NDArray[np.float64]


def _block_diag_dense(blocks: NDArray[np.float64], propagate_depth: bool) -> NDArray[np.float64]:
    """Dense matrix in the module's state order from per-point blocks (N, nb, m)."""
    n, nb, m = blocks.shape
    order = _state_order(n, propagate_depth)
    if m == nb:
        out = np.zeros((n * nb, n * nb))
        for i in range(n):
            out[i * nb : (i + 1) * nb, i * nb : (i + 1) * nb] = blocks[i]
        return out[np.ix_(order, order)]
    return blocks.reshape(n * nb, m)[order]


def _state_order(n: int, propagate_depth: bool) -> NDArray[np.intp]:
    """Indices that reorder point-interleaved ``(u, v[, Z])`` rows into the state order."""
    if not propagate_depth:
        return np.arange(2 * n)
    uv = np.array([[3 * i, 3 * i + 1] for i in range(n)]).reshape(-1)
    return np.concatenate([uv, 3 * np.arange(n) + 2])


def linearize(
    points_px: ArrayLike,
    depths: ArrayLike,
    u_op: ArrayLike,
    intrinsics: Intrinsics,
    *,
    propagate_depth: bool = False,
) -> Linearization:
    """Linearize the feature dynamics at ``(p_op, u_op)`` (Eq. 8-9).

    Args:
        points_px: Operating features (N, 2), px.
        depths: Depths (N,), m (held fixed, or part of the state if ``propagate_depth``).
        u_op: Operating twist (6,), typically the previous command ``u(k-1)``.
        intrinsics: Camera intrinsics.
        propagate_depth: Use the state ``[p; Z]`` instead of ``p``.
    """
    p, Z = _points_and_depths(points_px, depths)
    u = _twist(u_op)
    Ab, Bb = _jacobian_blocks(p, Z, u, intrinsics, propagate_depth)
    A_J = _block_diag_dense(Ab, propagate_depth)
    B_J = _block_diag_dense(Bb, propagate_depth)
    x_op = np.concatenate([p.reshape(-1), Z]) if propagate_depth else p.reshape(-1)
    f_op = B_J @ u  # F(x_op, u_op): the dynamics are linear in the twist
    K = f_op - A_J @ x_op - B_J @ u
    return Linearization(A_J=A_J, B_J=B_J, K=K, x_op=x_op, u_op=u.copy())


def zoh(
    A_J: ArrayLike, B_J: ArrayLike, K: ArrayLike, Ts: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-order-hold discretization of ``xdot = A_J x + B_J u + K`` (Eq. 10).

    Returns:
        ``A_k = e^{A_J Ts}`` (n, n), ``B_k = int_0^Ts e^{A_J t} dt B_J`` (n, m) and
        ``M_k = int_0^Ts e^{A_J t} dt K`` (n,), from one matrix exponential of the
        augmented system.
    """
    if not (np.isfinite(Ts) and Ts > 0):
        raise ConfigError(f"Ts={Ts!r} must be a positive, finite sample time in seconds")
    A = np.asarray(A_J, dtype=float)
    B = np.asarray(B_J, dtype=float)
    Kv = np.asarray(K, dtype=float).reshape(-1)
    n, m = B.shape
    aug = np.zeros((n + m + 1, n + m + 1))
    aug[:n, :n] = A
    aug[:n, n : n + m] = B
    aug[:n, n + m] = Kv
    E = scipy.linalg.expm(aug * Ts)
    return E[:n, :n], E[:n, n : n + m], E[:n, n + m]
