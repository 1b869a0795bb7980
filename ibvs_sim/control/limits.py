"""Keeping a camera twist within a controller's speed and velocity-change bounds.

Public helpers for controllers written outside the package (see
:mod:`ibvs_sim.control.protocol`): twists are ``[vx, vy, vz, wx, wy, wz]`` in the OpenCV
camera frame (m/s, rad/s); the bounds are per component, ``config.twist_max`` for the
speed and ``config.du_max = a_max Ts`` for the change over one period.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.config import ControllerConfig


def scale_into(v: ArrayLike, bound: ArrayLike) -> NDArray[np.float64]:
    """``v`` scaled down uniformly (direction kept) so that ``|v_j| <= bound_j`` for all j.

    Args:
        v: A vector (n,).
        bound: Positive per-component bounds (n,).
    """
    v = np.asarray(v, dtype=float)
    b = np.asarray(bound, dtype=float)
    a = np.abs(v)
    over = a > b
    if not over.any():
        return v.copy()
    return v * float(np.min(b[over] / a[over]))


def limit_twist(
    twist: ArrayLike, u_prev: ArrayLike, config: ControllerConfig
) -> NDArray[np.float64]:
    """The command nearest in direction to ``twist`` that the bounds allow after ``u_prev``.

    ``twist`` (6,) is scaled uniformly into the speed bounds, then its change from the
    previous command ``u_prev`` (6,) is scaled uniformly into the velocity-change bounds
    (as the classic IBVS law does); the result is clipped into the speed bounds. A
    ``twist`` of zeros gives the deceleration toward a stop.
    """
    v = scale_into(twist, config.twist_max)
    up = np.asarray(u_prev, dtype=float)
    v = up + scale_into(v - up, config.du_max)
    return np.clip(v, -config.twist_max, config.twist_max)


__all__ = ["limit_twist", "scale_into"]
