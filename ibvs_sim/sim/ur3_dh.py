"""UR3 (CB3) forward kinematics from the standard Denavit-Hartenberg table, pure numpy.

Independent of the MJCF model (it serves as its test oracle) and free of MuJoCo.

Frames:
    * ``base``: DH frame 0 of the robot, on the mounting face, z up along the base joint.
    * ``flange``: DH frame 6, at the centre of the tool flange, z out of the flange.
    * ``cam``: the wrist camera's OpenCV frame (x right, y down, z along the optical axis),
      rigidly offset from the flange by :data:`T_FLANGE_CAM`.

Joint angles are the DH ``theta`` (rad), ordered base, shoulder, elbow, wrist 1, 2, 3;
the UR convention has no angle offsets, so they equal the controller's joint readings.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Standard DH link lengths a_i (m).
DH_A: NDArray[np.float64] = np.array([0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0])
#: Standard DH link offsets d_i (m).
DH_D: NDArray[np.float64] = np.array([0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819])
#: Standard DH link twists alpha_i (rad).
DH_ALPHA: NDArray[np.float64] = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

#: Camera origin in the flange frame (m): 0.06 m out along the tool axis, 0.04 m toward
#: the flange's -y, so a tool can sit on the axis beside it. Must match ``assets/ur3.xml``.
P_FLANGE_CAM: NDArray[np.float64] = np.array([0.0, -0.04, 0.06])
#: Orientation of the camera's OpenCV frame in the flange frame: axes parallel, so the
#: optical axis is the tool z.
R_FLANGE_CAM: NDArray[np.float64] = np.eye(3)
#: Flange-to-camera transform (4, 4): maps OpenCV-camera coordinates into the flange frame.
T_FLANGE_CAM: NDArray[np.float64] = np.block(
    [[R_FLANGE_CAM, P_FLANGE_CAM[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]
)


def dh_transform(a: float, d: float, alpha: float, theta: float) -> NDArray[np.float64]:
    """Standard DH link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _check_q(q: ArrayLike) -> NDArray[np.float64]:
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (6,):
        raise ValueError(f"UR3 joint vector must have 6 entries, got shape {q.shape}")
    return q


def fk_frames(q: ArrayLike) -> list[NDArray[np.float64]]:
    """Poses ``T_base_i`` (4, 4) of the DH frames 1..6 for joint angles ``q`` (6,) rad."""
    q = _check_q(q)
    T = np.eye(4)
    out = []
    for i in range(6):
        T = T @ dh_transform(DH_A[i], DH_D[i], DH_ALPHA[i], q[i])
        out.append(T)
    return out


def fk_flange(q: ArrayLike, T_world_base: ArrayLike | None = None) -> NDArray[np.float64]:
    """Flange pose ``T_world_flange`` (4, 4); the world is the base frame when omitted."""
    T = fk_frames(q)[-1]
    if T_world_base is not None:
        T = np.asarray(T_world_base, dtype=float) @ T
    return T


def fk_camera(q: ArrayLike, T_world_base: ArrayLike | None = None) -> NDArray[np.float64]:
    """Wrist camera pose ``T_world_cam`` (4, 4, OpenCV camera frame) for joint angles ``q``."""
    return fk_flange(q, T_world_base) @ T_FLANGE_CAM


def camera_lever_arms() -> NDArray[np.float64]:
    """Upper bounds (6,) m of the camera's distance from each joint's axis, any ``q``.

    The camera is at most the length of the chain beyond joint i's axis from it,
    ``r_i = |a_i| + sum_{j>i} (|d_j| + |a_j|) + |p_cam|`` (``d_i`` runs along axis i itself
    and adds nothing); for the last joint only the camera's offset across the flange's
    axis counts.
    """
    cam = float(np.linalg.norm(P_FLANGE_CAM))
    out = np.empty(6)
    for i in range(6):
        beyond = sum(abs(DH_D[j]) + abs(DH_A[j]) for j in range(i + 1, 6))
        out[i] = abs(DH_A[i]) + beyond + cam
    out[5] = abs(DH_A[5]) + float(np.hypot(P_FLANGE_CAM[0], P_FLANGE_CAM[1]))
    return out
