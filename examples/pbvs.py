"""Position-based visual servoing (PBVS) from the tag's pose: an outside controller.

This module is not part of the package: it shows the controller protocol
(:mod:`ibvs_sim.control.protocol`) on a baseline a visual-servoing study compares
against, with the package's public API only (no base class). Run it through any command
with the examples folder on ``PYTHONPATH``::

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
saturated as the classic IBVS law's is (:func:`ibvs_sim.control.limits.limit_twist`):
scaled uniformly into the speed bounds (direction kept), then its change scaled into the
velocity-change bounds when ``config.ibvs_limit_accel``. A lost measurement decelerates
the last command toward a stop within the velocity-change bounds (status "fallback").
PBVS knows no output bounds: the tag may leave the image on large rotations.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ibvs_sim.control import ControllerConfig, ControlOutput
from ibvs_sim.control.limits import limit_twist, scale_into
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError

#: The corners p1..p4 of a unit square in the tag frame (+x right, +y up, z out).
_UNIT = np.array([[0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0], [-0.5, -0.5, 0.0]])
#: IPPE_SQUARE wants the corners as (-,+), (+,+), (+,-), (-,-): p3, p2, p1, p4.
_IPPE_ORDER = [2, 1, 0, 3]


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


class PBVS:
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
        if tag_side_m is not None and not (math.isfinite(tag_side_m) and tag_side_m > 0):
            raise ConfigError(f"tag_side_m={tag_side_m!r} must be a positive length (m)")
        self.config = config
        self.intrinsics = intrinsics
        self.tag_side_m = tag_side_m
        self._K = np.asarray(intrinsics.K, dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        """Forget the last command (zero) and the last pose error."""
        #: The last command (6,), m/s and rad/s: the next step's previous command.
        self.u_prev = np.zeros(6)
        #: The last pose error ``(c*t_c (m), theta u (rad))`` (6,), for inspection.
        self.last_error = np.full(6, np.nan)

    def set_applied(self, twist: ArrayLike) -> None:
        """The twist (6,) the arm realized in place of the last command (it could not
        follow): the previous command of the next step, clipped into the speed bounds."""
        u = np.asarray(twist, dtype=float).reshape(-1)
        if u.shape != (6,) or not np.isfinite(u).all():
            raise ConfigError(f"twist must be 6 finite numbers, got {u.tolist()}")
        self.u_prev = np.clip(u, -self.config.twist_max, self.config.twist_max)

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

    def _stop(self, t0: float, reason: str) -> ControlOutput:
        """Decelerate the last command toward zero (a lost measurement, no pose)."""
        self.u_prev = limit_twist(np.zeros(6), self.u_prev, self.config)
        return ControlOutput(
            twist=self.u_prev.copy(),
            status="fallback",
            solver_status=reason,
            solve_time_s=time.perf_counter() - t0,
        )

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
        p = np.asarray(features, dtype=float).reshape(4, 2)
        Z = np.asarray(depths, dtype=float).reshape(4)
        goal_px = np.asarray(desired, dtype=float).reshape(4, 2)
        if not (np.isfinite(p).all() and np.isfinite(Z).all() and (Z > 0).all()):
            return self._stop(t0, "invalid measurement")
        try:
            R, t, side = self._current_pose(p, Z)
            goal = square_poses(goal_px, self._K)
        except (cv2.error, ValueError):
            return self._stop(t0, "no pose")
        R_d, t_d_unit, _ = min(goal, key=lambda g: g[2])
        t_d = side * t_d_unit
        R_e = R_d @ R.T  # c*R_c
        t_e = t_d - R_e @ t  # c*t_c
        theta_u = Rotation.from_matrix(R_e).as_rotvec()
        self.last_error = np.concatenate([t_e, theta_u])
        lam = c.ibvs_gain
        v = scale_into(np.concatenate([-lam * (R_e.T @ t_e), -lam * theta_u]), c.twist_max)
        if c.ibvs_limit_accel:
            self.u_prev = limit_twist(v, self.u_prev, c)
        else:
            self.u_prev = np.clip(v, -c.twist_max, c.twist_max)
        return ControlOutput(
            twist=self.u_prev.copy(),
            solver_status="closed form",
            solve_time_s=time.perf_counter() - t0,
        )


__all__ = ["PBVS", "square_poses"]
