"""Every frame convention of the project, in one place.

Conventions:
    * Control and vision math use the **OpenCV camera frame** ("cv"): x right, y down,
      z forward along the optical axis.
    * A **MuJoCo camera frame** ("mjcam") looks along its -z with +y up. The two differ by
      a rotation of pi about x: ``R_mjcam_cv = diag(1, -1, -1)``.
    * Poses are 4x4 homogeneous matrices named ``T_a_b``: they map coordinates given in
      frame b into frame a (``p_a = T_a_b @ p_b``).
    * Twists are ``[v; w]`` (linear m/s first, then angular rad/s), expressed in the frame
      named by the variable (``xi_cv``: camera twist in the OpenCV camera frame).
    * MuJoCo quaternions are ``wxyz``; SciPy's are ``xyzw``. Convert only with the helpers
      below.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Rotation taking OpenCV-camera coordinates into MuJoCo-camera coordinates (its own inverse).
R_MJCAM_CV: NDArray[np.float64] = np.diag([1.0, -1.0, -1.0])
_EYE3 = np.eye(3)
_EYE4 = np.eye(4)


def quat_wxyz_to_xyzw(q: ArrayLike) -> NDArray[np.float64]:
    """Reorder a MuJoCo quaternion (w, x, y, z) into SciPy's (x, y, z, w)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def quat_xyzw_to_wxyz(q: ArrayLike) -> NDArray[np.float64]:
    """Reorder a SciPy quaternion (x, y, z, w) into MuJoCo's (w, x, y, z)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def make_T(R: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
    """Homogeneous transform from a rotation matrix (3, 3) and a translation (3,) in metres."""
    T = _EYE4.copy()
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def inv_T(T: ArrayLike) -> NDArray[np.float64]:
    """Inverse of a rigid transform: ``inv_T(T_a_b) == T_b_a``."""
    T = np.asarray(T, dtype=float)
    Rt = T[:3, :3].T
    out = _EYE4.copy()
    out[:3, :3] = Rt
    out[:3, 3] = -Rt @ T[:3, 3]
    return out


def transform_points(T_a_b: ArrayLike, points_b: ArrayLike) -> NDArray[np.float64]:
    """Map points (N, 3) given in frame b into frame a."""
    T_a_b = np.asarray(T_a_b, dtype=float)
    P = np.atleast_2d(np.asarray(points_b, dtype=float))
    return P @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def hat(w: ArrayLike) -> NDArray[np.float64]:
    """Skew-symmetric matrix of a 3-vector: ``hat(w) @ x == cross(w, x)``."""
    wx, wy, wz = np.asarray(w, dtype=float)
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])


def so3_exp(w: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of the rotation vector ``w`` (rad), by Rodrigues' formula."""
    w = np.asarray(w, dtype=float)
    th = _norm(w)
    return _so3_exp(th, hat(w))


def _norm(x: NDArray[np.float64]) -> float:
    """``np.linalg.norm`` of a float vector (the same: the square root of ``x . x``)."""
    return math.sqrt(x.dot(x))


def _so3_exp(th: float, W: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues' formula for the angle ``th`` and ``W = hat(w)``."""
    if th < 1e-8:
        return _EYE3 + W + 0.5 * W @ W
    return _EYE3 + np.sin(th) / th * W + (1.0 - np.cos(th)) / th**2 * W @ W


def se3_exp(xi: ArrayLike) -> NDArray[np.float64]:
    """Exponential of a twist ``xi = [v; w]`` (a displacement, m and rad) as a 4x4 transform.

    ``T_a_b @ se3_exp(xi_b * dt)`` moves frame b by the body twist ``xi_b`` held for ``dt``.
    """
    xi = np.asarray(xi, dtype=float)
    v, w = xi[:3], xi[3:]
    th = _norm(w)
    W = hat(w)
    R = _so3_exp(th, W)
    if th < 1e-8:
        V = _EYE3 + 0.5 * W + W @ W / 6.0
    else:
        V = _EYE3 + (1.0 - np.cos(th)) / th**2 * W + (th - np.sin(th)) / th**3 * W @ W
    return make_T(R, V @ v)


def adjoint(T_a_b: ArrayLike) -> NDArray[np.float64]:
    """Adjoint (6, 6) mapping a twist ``[v; w]`` in frame b to the same motion in frame a."""
    T_a_b = np.asarray(T_a_b, dtype=float)
    R, p = T_a_b[:3, :3], T_a_b[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[:3, 3:] = hat(p) @ R
    Ad[3:, 3:] = R
    return Ad


def twist_cv_to_mjcam(xi_cv: ArrayLike) -> NDArray[np.float64]:
    """Re-express a camera twist from the OpenCV camera frame in the MuJoCo camera frame.

    The two frames share an origin, so both halves rotate by ``R_mjcam_cv``.
    """
    xi_cv = np.asarray(xi_cv, dtype=float)
    return np.concatenate([R_MJCAM_CV @ xi_cv[:3], R_MJCAM_CV @ xi_cv[3:]])


def twist_mjcam_to_cv(xi_mj: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`twist_cv_to_mjcam` (the rotation is its own inverse)."""
    return twist_cv_to_mjcam(xi_mj)


def T_world_cv_from_mjcam(xpos: ArrayLike, xmat: ArrayLike) -> NDArray[np.float64]:
    """OpenCV-convention camera pose from MuJoCo's ``cam_xpos`` (3,) and ``cam_xmat`` (9,)."""
    R_world_mj = np.asarray(xmat, dtype=float).reshape(3, 3)
    return make_T(R_world_mj @ R_MJCAM_CV, xpos)


def rotation_error(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Angle (rad) of the rotation ``R_a^T R_b``."""
    R = np.asarray(R_a, dtype=float).T @ np.asarray(R_b, dtype=float)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.arccos(c))


def so3_log(R: ArrayLike) -> NDArray[np.float64]:
    """Rotation vector (rad) of a rotation matrix; inverse of :func:`so3_exp`."""
    R = np.asarray(R, dtype=float)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = 0.5 * _norm(w)  # sin(theta)
    c = 0.5 * (float(R.trace()) - 1.0)  # cos(theta)
    th = float(np.arctan2(s, c))  # accurate at every angle, unlike arccos(c)
    if th < 1e-4:
        return (0.5 + th**2 / 12.0) * w
    if np.pi - th < 1e-4:
        # Near pi the antisymmetric part vanishes; read the axis off the symmetric part.
        B = (0.5 * (R + R.T) - c * np.eye(3)) / (1.0 - c)  # = axis axis^T
        k = int(np.argmax(np.diag(B)))
        axis = B[k] / np.sqrt(max(B[k, k], 1e-300))
        axis /= np.linalg.norm(axis)
        if axis @ w < 0:
            axis = -axis
        return th * axis
    return th / (2.0 * s) * w


def se3_log(T: ArrayLike) -> NDArray[np.float64]:
    """Twist displacement ``[v; w]`` of a rigid transform; inverse of :func:`se3_exp`."""
    T = np.asarray(T, dtype=float)
    w = so3_log(T[:3, :3])
    th = _norm(w)
    W = hat(w)
    if th < 1e-3:
        a = 1.0 / 12.0 + th**2 / 720.0  # series: the closed form cancels badly here
    else:
        a = (1.0 - th / 2.0 * np.sin(th) / (1.0 - np.cos(th))) / th**2
    V_inv = _EYE3 - 0.5 * W + a * W @ W
    out = np.empty(6)
    out[:3] = V_inv @ T[:3, 3]
    out[3:] = w
    return out


def body_twist_between(T_w_a: ArrayLike, T_w_b: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Constant body twist (in frame a) that moves pose ``T_w_a`` to ``T_w_b`` in ``dt`` s."""
    return se3_log(inv_T(T_w_a) @ np.asarray(T_w_b, dtype=float)) / dt
