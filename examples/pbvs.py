"""Position-based visual servoing (PBVS) from the tag's pose: an outside controller.

This module is not part of the package: it shows the controller protocol
(:mod:`ibvs_sim.control.protocol`) on a baseline a visual-servoing study compares
against. Run it through any command with the examples folder on ``PYTHONPATH``::

    PYTHONPATH=examples ibvs-sim run test1 --controller pbvs:PBVS
    PYTHONPATH=examples ibvs-sim compare test1 --controller pbvs:PBVS

**Pose.** The tag's pose in the camera frame, ``T_c_o = (R, t)``, and its side come
from the four corners and their measured depths (an RGB-D camera): the corners
back-projected with their depths are fitted by a square, Umeyama's least-squares
similarity (rotation, translation, scale) of the unit square's corners onto them; the
tag's side is not among a controller's inputs (``tag_side_m`` fixes it instead). The
desired pose ``T_c*_o = (R*, t*)`` comes from the desired features by PnP, OpenCV's IPPE
for squares (``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE_SQUARE)``, the solution that
reprojects them best) on a square of that side. (The current pose by PnP alone works
too, but its tilt is ill-conditioned for a small tag seen from the front: 0.1 px of
corner noise moves it by degrees, and the camera sways by millimetres at the goal.)

**Law** (Chaumette and Hutchinson's PBVS with the error ``(c*t_c, theta u)``): the
current camera frame in the desired one is ``c*R_c = R* R^T``, ``c*t_c = t* - c*R_c t``;
with ``theta u`` the rotation vector of ``c*R_c`` the twist (OpenCV camera frame) is

    v = -lambda c*R_c^T c*t_c,    w = -lambda theta u,

which moves the camera's origin along the straight line to its goal (in the goal's
frame ``d/dt c*t_c = -lambda c*t_c``). The gain is ``config.ibvs_gain`` and the twist is
saturated as the classic IBVS law's is (:mod:`ibvs_sim.control.ibvs`): scaled uniformly
into the speed bounds (direction kept), then its change scaled into the velocity-change
bounds when ``config.ibvs_limit_accel``. A lost measurement decelerates the last command.
PBVS knows no output bounds: the tag may leave the image on large rotations.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.control import Controller, ControllerConfig, ControlOutput
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError

#: The corners p1..p4 of a unit square in the tag frame (+x right, +y up, z out).
_UNIT = np.array([[0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0], [-0.5, -0.5, 0.0]])
#: IPPE_SQUARE wants the corners as (-,+), (+,+), (+,-), (-,-): p3, p2, p1, p4.
_IPPE_ORDER = [2, 1, 0, 3]


def _scale_into(v: NDArray[np.float64], bound: NDArray[np.float64]) -> NDArray[np.float64]:
    """``v`` scaled down uniformly so that ``|v_j| <= bound_j`` for every component."""
    a = np.abs(v)
    over = a > bound
    if not over.any():
        return v
    return v * float(np.min(bound[over] / a[over]))


def square_poses(
    features: NDArray[np.float64], K: NDArray[np.float64]
) -> list[tuple[NDArray[np.float64], NDArray[np.float64], float]]:
    """Both IPPE poses ``(R, t, reprojection rms px)`` of a unit square seen at ``features``.

    Args:
        features: Corners p1..p4 (4, 2), px.
        K: Camera matrix (3, 3).
    """
    obj = _UNIT[_IPPE_ORDER]
    img = np.ascontiguousarray(features[_IPPE_ORDER], dtype=np.float64)
    n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    out = []
    for i in range(n):
        R = cv2.Rodrigues(rvecs[i])[0]
        out.append((R, tvecs[i].reshape(3), float(np.ravel(errs)[i])))
    return out


class PBVS(Controller):
    """Position-based visual servoing from the tag's PnP pose (see the module docstring).

    Args:
        config: Controller parameters (``ibvs_gain``, ``ibvs_limit_accel``, the speed and
            velocity-change bounds).
        intrinsics: Camera intrinsics.
        tag_side_m: The tag's side (m); None: from the measured depths at every step.
    """

    name = "pbvs"
    wants_arm = False

    def __init__(
        self, config: ControllerConfig, intrinsics: Intrinsics, *, tag_side_m: float | None = None
    ) -> None:
        super().__init__(config, intrinsics, n_points=4)
        if tag_side_m is not None and not (math.isfinite(tag_side_m) and tag_side_m > 0):
            raise ConfigError(f"tag_side_m={tag_side_m!r} must be a positive length (m)")
        self.tag_side_m = tag_side_m
        self._K = np.asarray(intrinsics.K, dtype=np.float64)
        self.reset()

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Start from ``u_prev`` (zero by default)."""
        self._u_prev = self._initial_command(u_prev)
        #: The last pose error ``(c*t_c (m), theta u (rad))`` (6,), for inspection.
        self.last_error = np.full(6, np.nan)

    def _current_pose(
        self, p: NDArray[np.float64], Z: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """``(R, t, side)``: the square fitted to the back-projected corners (Umeyama)."""
        P = self.intrinsics.unproject(p, Z)  # (4, 3), camera frame, m
        mp, mq = P.mean(axis=0), _UNIT.mean(axis=0)
        Pc, Qc = P - mp, _UNIT - mq
        U, D, Vt = np.linalg.svd(Pc.T @ Qc / len(P))
        S = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
        R = U @ S @ Vt
        side = self.tag_side_m
        if side is None:
            side = float(np.trace(np.diag(D) @ S) / (np.sum(Qc**2) / len(P)))
        if not (math.isfinite(side) and side > 0):
            raise ValueError("no pose")
        return R, mp - side * R @ mq, side

    def step(
        self,
        features: ArrayLike,
        depths: ArrayLike,
        desired: ArrayLike,
        arm: object = None,
    ) -> ControlOutput:
        """One PBVS step (see the module docstring); ``arm`` is ignored."""
        t0 = time.perf_counter()
        c = self.config
        p, Z, ref, usable = self._parse(features, depths, desired, 1)
        nan_pred = (c.Np, 8)
        if not usable:
            return self._fallback_output(
                t0, "invalid measurement", None, nan_pred, math.nan, math.nan, math.nan
            )
        try:
            R, t, side = self._current_pose(p, Z)
            goal = square_poses(ref[0].reshape(4, 2), self._K)
        except (cv2.error, ValueError):
            return self._fallback_output(
                t0, "no pose", None, nan_pred, math.nan, math.nan, math.nan
            )
        R_d, t_d_unit, _ = min(goal, key=lambda g: g[2])
        t_d = side * t_d_unit
        R_e = R_d @ R.T  # c*R_c
        t_e = t_d - R_e @ t  # c*t_c
        theta_u = Rotation.from_matrix(R_e).as_rotvec()
        self.last_error = np.concatenate([t_e, theta_u])
        lam = c.ibvs_gain
        v = _scale_into(np.concatenate([-lam * (R_e.T @ t_e), -lam * theta_u]), self._twist_max)
        if c.ibvs_limit_accel:
            v = self._u_prev + _scale_into(v - self._u_prev, self._du_max)
            u, clip = self._clip_command(v)
        else:
            u, clip = np.clip(v, -self._twist_max, self._twist_max), 0.0
        return self._commit(u, "ok", t0, None, solver_status="closed form", clip=clip)


__all__ = ["PBVS", "square_poses"]
