"""The classic IBVS law ``v = -lambda L^+ e``, the textbook baseline.

The error is ``e = s - s*`` in pixels with the pixel interaction matrix, so the law is
the same as in normalized coordinates when ``fx = fy``. The gain is constant or adaptive,
``lambda(x) = (l0 - linf) exp(-l0' x / (l0 - linf)) + linf`` with ``x = ||e||_inf`` (px).
With feed-forward on, the law acts on the estimated current features and compensates
the target's estimated image motion ``d``: ``v = -lambda L^+ e - L^+ d`` (the ``de/dt``
term of a moving target). The twist is scaled (direction kept) into the speed bounds
and, optionally, its change into the velocity-change bounds.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.base import Controller
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.output import ControlOutput
from ibvs_sim.control.prediction import HorizonPredictor
from ibvs_sim.control.step_input import StepInput
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.model import interaction_matrix


def adaptive_gain(x: float, gain_zero: float, gain_inf: float, slope_zero: float) -> float:
    """``lambda(x)``: ``gain_zero`` at ``x = 0``, slope ``-slope_zero`` there, ``gain_inf`` far."""
    d = gain_zero - gain_inf
    return d * math.exp(-slope_zero * x / d) + gain_inf


def _scale_into(v: NDArray[np.float64], bound: NDArray[np.float64]) -> NDArray[np.float64]:
    """``v`` scaled down uniformly so that ``|v_j| <= bound_j`` for every component."""
    a = np.abs(v)
    over = a > bound
    if not over.any():
        return v
    return v * float(np.min(bound[over] / a[over]))


class ClassicIBVS(Controller):
    """``v = -lambda L^+ (s - s*)`` with the current, desired or mean interaction matrix.

    Args:
        config: Controller parameters (``ibvs_*`` fields, speed and acceleration bounds).
        intrinsics: Camera intrinsics.
        n_points: Number of feature points.
        desired_depths: Depths of the desired features (N,), m, for the "desired" and
            "mean" matrices; ``config.ibvs_desired_depth_m`` for every point when None.
    """

    uses_feedforward = True

    name = "ibvs"

    def __init__(
        self,
        config: ControllerConfig,
        intrinsics: Intrinsics,
        *,
        n_points: int = 4,
        desired_depths: ArrayLike | None = None,
    ) -> None:
        super().__init__(config, intrinsics, n_points)
        if desired_depths is None:
            zd = np.full(self.n_points, config.ibvs_desired_depth_m)
        else:
            zd = np.asarray(desired_depths, dtype=float).reshape(-1)
            if zd.shape != (self.n_points,) or not (np.isfinite(zd).all() and (zd > 0).all()):
                raise ConfigError(
                    f"desired_depths must be {self.n_points} finite depths > 0 m, got {zd.tolist()}"
                )
        self.desired_depths = zd
        self.predictor = HorizonPredictor(intrinsics, config.Ts, config.Np)
        self.reset()

    def reset(self, u_prev: ArrayLike | None = None) -> None:
        """Set the previous command (zero by default) and forget the previous ``S``."""
        self._u_prev = self._initial_command(u_prev)
        self._s_prev = math.nan
        self._reset_feedforward()

    def gain(self, e_inf_px: float) -> float:
        """Gain (1/s) at the error's largest absolute component (px)."""
        c = self.config
        if not c.ibvs_adaptive:
            return c.ibvs_gain
        return adaptive_gain(e_inf_px, c.ibvs_gain_zero, c.ibvs_gain_inf, c.ibvs_gain_slope)

    def _command(self, s: StepInput) -> ControlOutput:
        """One step of the classic law (see :meth:`Controller.step`); ``s.arm`` is unused."""
        c = self.config
        t0, p, Z, ref, d = s.t0, s.p, s.Z, s.ref, s.d
        target = ref[0]
        e = p.reshape(-1) - target  # (2N,)
        if c.ibvs_matrix == "current":
            L = interaction_matrix(p, Z, self.intrinsics)
        else:
            Ld = interaction_matrix(target.reshape(-1, 2), self.desired_depths, self.intrinsics)
            if c.ibvs_matrix == "desired":
                L = Ld
            else:
                L = 0.5 * (interaction_matrix(p, Z, self.intrinsics) + Ld)
        lam = self.gain(float(np.abs(e).max()))
        Lp = np.linalg.pinv(L)
        v = -lam * (Lp @ e)
        if d is not None:
            v -= Lp @ d  # the target's estimated image motion, compensated
        v = _scale_into(v, self._twist_max)
        if c.ibvs_limit_accel:
            v = self._u_prev + _scale_into(v - self._u_prev, self._du_max)
        u, clip = (
            self._clip_command(v)
            if c.ibvs_limit_accel
            else (
                np.clip(v, -self._twist_max, self._twist_max),
                0.0,
            )
        )
        G, Y0 = self.predictor.predict(p, Z, self._u_prev)
        predicted = self._with_target_motion(Y0 + G @ (u - self._u_prev), d)
        S = float(np.abs(ref - predicted).sum()) / c.Np
        M = 0.0 if math.isnan(self._s_prev) else abs(S - self._s_prev) / c.Ts
        self._s_prev = S
        return self._commit(
            u, "ok", t0, predicted, S=S, M=M, solver_status="closed form", clip=clip
        )
