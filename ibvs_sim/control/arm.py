"""What the arm can do, as linear constraints on the camera twist.

A controller that knows the arm keeps its command realizable. With ``J`` the camera's
body Jacobian (6, n) at the current joint angles (twist ``xi = J qd`` in the OpenCV
camera frame) and ``K`` its inverse (n, 6) (``qd = K xi`` is the joint motion that
realizes ``xi``; a tiny damping keeps ``K`` finite at a singularity), holding ``J`` over
the horizon turns the joint limits into linear bounds on the twist:

    -qd_max * margin <= K u(k+j) <= qd_max * margin          (joint speed, every block)
    (q_min + d - q) / T_d <= K u(k) <= (q_max - d - q) / T_d  (joint position damper)
    |K u(k) - qd(k-1)| <= qdd_max Ts                         (joint acceleration, block 0)
    |K (u(k+j) - u(k+j-1))| <= qdd_max Ts                    (joint acceleration, j >= 1)

where ``qd(k-1)`` is the joint velocity applied over the last period. Holding ``J``
misses how fast the joint motion of a held twist changes near a singularity, where
``K`` grows like ``1/m``: the IK then needs joint accelerations beyond the limits and has
to slow the camera abruptly. With ``K_a``, the inverse of the Jacobian at the angles the
joints reach when they keep their velocity for the look-ahead time ``T_a``
(:func:`lookahead_time`), a drift row per joint bounds that change:

    |(K_a - K) u(k)| <= f qdd_max T_a                        (joint velocity drift)

so that holding the command for ``T_a`` needs at most the fraction ``f``
(:data:`DRIFT_FRACTION`) of the acceleration limits, the rest being left for the
command's own changes. Near a singularity the row slows the camera in the directions
that are badly conditioned before the joints have to. With the
manipulability ``m(q)`` and its gradient ``g``, a velocity damper keeps the arm out of
its singularities (the camera motion stays exact there, instead of being bent by the
IK's singularity terms):

    d(m^2)/dt = 2 m g . K u(k) >= -(m^2 - m_min^2) / T_d     (manipulability)

so ``m^2`` can approach ``m_min^2`` no faster than exponentially with time constant
``T_d`` (:data:`DAMPER_TIME_S`); below the floor it must not fall further (the bound is
capped at zero: the damper never forces a motion, which could cost the visibility). It
acts on ``m^2`` because near a singularity ``m`` is proportional to the distance to it
and ``g K`` to ``1/m``: the constraint's gain stays nearly constant, so the approach can
be braked in time. The floor is a braking margin, so it follows the camera's speed
(:func:`damper_floor`): ``m_min`` at the speed bound, less at rest, where a goal below
``m_min`` can still be approached slowly. The controllers of :mod:`ibvs_sim.control`
take an :class:`ArmState` per step; on the free-flying camera there is none and the
constraints are absent. Nothing here imports MuJoCo: the Jacobian is a plain array.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.core import small_linalg
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.joint_weights import weighted_inverse

#: Damping (in the units of J's singular values) of the Jacobian inverse.
INVERSE_DAMPING = 1.0e-6
#: Fraction of the joint speed limits the controllers plan with, so that the IK's own
#: corrections (position limits, singularity terms) stay within the servo's limits.
SPEED_MARGIN = 0.95
#: Time constant of the manipulability and joint-position dampers (s).
DAMPER_TIME_S = 0.5
#: How far short of a joint position limit the position damper stops (rad).
POSITION_MARGIN = 0.05
#: Share of the joint acceleration limits a held twist may use for the joint velocity
#: drift over the look-ahead time (the rest is left for the command's own changes).
DRIFT_FRACTION = 0.5
#: How far from the table or the floor the clearance dampers stop a link (m).
CLEARANCE_MARGIN_M = 0.01
_INF = 1.0e30
#: ``d^2 I`` (6, 6) of the damped inverse.
_DAMPING_EYE = INVERSE_DAMPING**2 * np.eye(6)


@dataclass(frozen=True)
class ArmState:
    """The arm at the start of a control step.

    Attributes:
        jacobian: Camera body Jacobian (6, n): ``[v; w] = J qd`` in the OpenCV camera
            frame, m/s and rad/s per rad/s.
        joint_velocity: Joint velocities (n,) applied over the last period, rad/s.
        speed_limits: Joint speed limits (n,), rad/s.
        accel_limits: Joint acceleration limits (n,), rad/s^2.
        manipulability: ``m = sqrt(det(J J^T))`` now (nan: no damper).
        manipulability_gradient: ``dm/dq`` (n,) per rad, or None (no damper).
        manipulability_min: The damper's floor ``m_min`` at the camera's speed bound
            (0: no damper).
        manipulability_min_at_rest: The floor for a camera at rest (None: the same);
            in between it falls linearly with the speed (:func:`damper_floor`).
        joint_positions: Joint angles (n,) rad, or None (no position limits).
        position_limits: ``[lower, upper]`` per joint (n, 2) rad (``-inf, inf`` for a
            joint without limits), or None.
        jacobian_ahead: Camera body Jacobian (6, n) at ``q + joint_velocity *
            lookahead_s``, or None (no drift rows).
        lookahead_s: The look-ahead time ``T_a`` of ``jacobian_ahead`` (s).
        clearance_rates: Rates (k, n) of the distances of the links nearest the table
            and the floor per joint velocity (m/s per rad/s,
            :mod:`ibvs_sim.sim.clearance`), or None (no clearance dampers).
        clearances: Those distances (k,) m (``inf``: a zero row), or None.
        joint_weights: Weights (n,) of a redundant arm's weighted least-norm motion
            (:mod:`ibvs_sim.core.joint_weights`): the rows then map a twist to the joints
            by ``W^-1 J^T (J W^-1 J^T + d^2 I)^-1``; None: by the damped pseudo-inverse.
    """

    jacobian: NDArray[np.float64]
    joint_velocity: NDArray[np.float64]
    speed_limits: NDArray[np.float64]
    accel_limits: NDArray[np.float64]
    manipulability: float = float("nan")
    manipulability_gradient: NDArray[np.float64] | None = None
    manipulability_min: float = 0.0
    manipulability_min_at_rest: float | None = None
    joint_positions: NDArray[np.float64] | None = None
    position_limits: NDArray[np.float64] | None = None
    jacobian_ahead: NDArray[np.float64] | None = None
    lookahead_s: float = 0.0
    clearance_rates: NDArray[np.float64] | None = None
    clearances: NDArray[np.float64] | None = None
    joint_weights: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        J = np.asarray(self.jacobian, dtype=float)
        if J.ndim != 2 or J.shape[0] != 6:
            raise ConfigError(f"jacobian must have shape (6, n), got {J.shape}")
        n = J.shape[1]
        for name in ("joint_velocity", "speed_limits", "accel_limits"):
            v = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if v.shape != (n,) or not np.isfinite(v).all():
                raise ConfigError(f"{name} must be {n} finite numbers, got {v.tolist()}")
            if name != "joint_velocity" and np.any(v <= 0):
                raise ConfigError(f"{name} must be positive, got {v.tolist()}")
            object.__setattr__(self, name, v)
        if not np.isfinite(J).all():
            raise ConfigError("jacobian must be finite")
        object.__setattr__(self, "jacobian", J)
        if self.jacobian_ahead is not None:
            Ja = np.asarray(self.jacobian_ahead, dtype=float)
            if Ja.shape != J.shape or not np.isfinite(Ja).all():
                raise ConfigError(f"jacobian_ahead must be finite with shape {J.shape}")
            if not (math.isfinite(self.lookahead_s) and self.lookahead_s > 0):
                raise ConfigError(f"lookahead_s={self.lookahead_s!r} must be a positive time")
            object.__setattr__(self, "jacobian_ahead", Ja)
        if self.manipulability_gradient is not None:
            g = np.asarray(self.manipulability_gradient, dtype=float).reshape(-1)
            if g.shape != (n,) or not np.isfinite(g).all():
                raise ConfigError(f"manipulability_gradient must be {n} finite numbers")
            object.__setattr__(self, "manipulability_gradient", g)
        rest = self.manipulability_min_at_rest
        if rest is not None and not (0 <= rest <= self.manipulability_min):
            raise ConfigError(
                f"manipulability_min_at_rest={rest!r} must be in [0, manipulability_min]"
            )
        if (self.joint_positions is None) != (self.position_limits is None):
            raise ConfigError("joint_positions and position_limits come together")
        if self.joint_positions is not None:
            q = np.asarray(self.joint_positions, dtype=float).reshape(-1)
            lim = np.asarray(self.position_limits, dtype=float)
            if q.shape != (n,) or not np.isfinite(q).all():
                raise ConfigError(f"joint_positions must be {n} finite numbers")
            if lim.shape != (n, 2) or np.any(np.isnan(lim)) or np.any(lim[:, 0] > lim[:, 1]):
                raise ConfigError(f"position_limits must be (n, 2) [lower, upper], got {lim}")
            object.__setattr__(self, "joint_positions", q)
            object.__setattr__(self, "position_limits", lim)
        if self.joint_weights is not None:
            w = np.asarray(self.joint_weights, dtype=float).reshape(-1)
            if w.shape != (n,) or not np.isfinite(w).all() or np.any(w <= 0):
                raise ConfigError(f"joint_weights must be {n} positive finite numbers")
            object.__setattr__(self, "joint_weights", w)
        if (self.clearance_rates is None) != (self.clearances is None):
            raise ConfigError("clearance_rates and clearances come together")
        if self.clearance_rates is not None:
            C = np.asarray(self.clearance_rates, dtype=float)
            dist = np.asarray(self.clearances, dtype=float).reshape(-1)
            if C.ndim != 2 or C.shape[1] != n or dist.shape != (C.shape[0],):
                raise ConfigError(f"clearance_rates must be (k, {n}) with k clearances")
            if not np.isfinite(C).all() or np.isnan(dist).any():
                raise ConfigError("clearance_rates must be finite and clearances numbers")
            object.__setattr__(self, "clearance_rates", C)
            object.__setattr__(self, "clearances", dist)

    @classmethod
    def unchecked(
        cls,
        jacobian: NDArray[np.float64],
        joint_velocity: NDArray[np.float64],
        speed_limits: NDArray[np.float64],
        accel_limits: NDArray[np.float64],
        manipulability: float,
        manipulability_gradient: NDArray[np.float64] | None,
        manipulability_min: float,
        manipulability_min_at_rest: float | None,
        joint_positions: NDArray[np.float64] | None,
        position_limits: NDArray[np.float64] | None,
        jacobian_ahead: NDArray[np.float64] | None,
        lookahead_s: float,
        clearance_rates: NDArray[np.float64] | None = None,
        clearances: NDArray[np.float64] | None = None,
        joint_weights: NDArray[np.float64] | None = None,
    ) -> ArmState:
        """An arm state from arrays already of the right shapes, float64 and finite (the
        plant's own, every control period), without the checks of the constructor."""
        self = object.__new__(cls)
        values = (
            jacobian,
            joint_velocity,
            speed_limits,
            accel_limits,
            manipulability,
            manipulability_gradient,
            manipulability_min,
            manipulability_min_at_rest,
            joint_positions,
            position_limits,
            jacobian_ahead,
            lookahead_s,
            clearance_rates,
            clearances,
            joint_weights,
        )
        for name, value in zip(_UNCHECKED_FIELDS, values, strict=True):
            object.__setattr__(self, name, value)
        return self

    @functools.cached_property
    def _planned_speed(self) -> NDArray[np.float64]:
        return SPEED_MARGIN * self.speed_limits

    @functools.cached_property
    def _position_rates(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Joint velocity bounds (n,) x 2 of the position dampers (rad/s)."""
        q, lim = self.joint_positions, self.position_limits
        up = np.maximum((lim[:, 1] - POSITION_MARGIN - q) / DAMPER_TIME_S, 0.0)
        down = np.minimum((lim[:, 0] + POSITION_MARGIN - q) / DAMPER_TIME_S, 0.0)
        return up, down

    @functools.cached_property
    def _gK(self) -> NDArray[np.float64]:
        """``g K`` (6,): the manipulability rate per unit camera twist (1/s per m/s)."""
        return self.manipulability_gradient @ self._inverse

    @functools.cached_property
    def has_damper(self) -> bool:
        """Whether the manipulability damper applies."""
        return (
            self.manipulability_gradient is not None
            and self.manipulability_min > 0
            and bool(np.isfinite(self.manipulability))
        )

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.jacobian.shape[1])

    @functools.cached_property
    def _inverse(self) -> NDArray[np.float64]:
        return _damped_inverse(self.jacobian, self.joint_weights)

    @functools.cached_property
    def _drift(self) -> NDArray[np.float64] | None:
        """``K_a - K`` (n, 6): the change of a held twist's joint velocities over the
        look-ahead (rad/s per m/s), or None without ``jacobian_ahead``."""
        if self.jacobian_ahead is None:
            return None
        return _damped_inverse(self.jacobian_ahead, self.joint_weights) - self._inverse

    @functools.cached_property
    def _drift_bound(self) -> NDArray[np.float64]:
        """Largest drift (n,) the rows admit: ``f qdd_max T_a`` (rad/s; loose without)."""
        if self._drift is None:
            return np.full(self.n_joints, _INF)
        return DRIFT_FRACTION * self.accel_limits * self.lookahead_s

    @functools.cached_property
    def _block0(self) -> NDArray[np.float64]:
        """The maps (2 n + 1, 6) of :func:`joint_rows`' first rows: ``K``, ``g K`` and
        ``K_a - K`` (zero rows for a damper or drift that is absent)."""
        n = self.n_joints
        M = np.zeros((2 * n + 1, 6))
        M[:n] = self._inverse
        if self.has_damper:
            M[n] = self._gK
        if self._drift is not None:
            M[n + 1 :] = self._drift
        return M

    def inverse(self) -> NDArray[np.float64]:
        """``K`` (n, 6): joint velocities per unit camera twist (damped least squares)."""
        return self._inverse.copy()


def _damped_inverse(
    J: NDArray[np.float64], weights: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """``J^T (J J^T + d^2 I)^-1`` (n, 6), finite at a singularity; with joint weights
    ``w`` the weighted least-norm map ``W^-1 J^T (J W^-1 J^T + d^2 I)^-1``."""
    if weights is None:
        return J.T @ small_linalg.inv(J @ J.T + _DAMPING_EYE)
    return weighted_inverse(J, weights, INVERSE_DAMPING)


def lookahead_time(v_max: float, w_max: float, a_lin_max: float, a_ang_max: float) -> float:
    """The drift rows' look-ahead ``T_a`` (s): half the time the camera needs to reach
    its speed bound from rest (or to stop from it) at its acceleration bound, the slower
    of the linear and the angular one (0.25 s with the paper's bounds)."""
    return 0.5 * max(v_max / a_lin_max, w_max / a_ang_max)


def n_joint_rows(n: int, Nc: int, clearance_rows: int = 0) -> int:
    """Number of rows :func:`joint_rows` makes for ``n`` joints and ``Nc`` blocks (and
    ``clearance_rows`` clearance dampers)."""
    return 2 * n * Nc + 1 + clearance_rows


def joint_rows(
    arm: ArmState,
    u_prev: NDArray[np.float64],
    du_max: NDArray[np.float64],
    Ts: float,
    Nc: int,
    unit: bool = True,
    twist_max: NDArray[np.float64] | None = None,
    clearance: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Joint-limit rows on the scaled velocity changes ``z`` (``du = du_max * z``).

    Rows ``0 .. n - 1`` bound the joint velocities of ``u(k)`` (speed, acceleration from
    ``qd(k-1)``, position dampers), row ``n`` is the manipulability damper on ``u(k)``
    (zero and loose without one), rows ``n + 1 .. 2 n`` the joint velocity drift of
    ``u(k)`` (zero and loose without ``jacobian_ahead``); with ``Nc > 1`` the next
    ``n (Nc - 1)`` rows bound the joint speeds of ``u(k+1) .. u(k+Nc-1)`` and the last
    ``n (Nc - 1)`` their joint accelerations; with ``clearance`` and the arm's
    :attr:`ArmState.clearance_rates`, one last row per near link is its clearance damper
    on ``u(k)``, ``c K u(k) >= -(d - d_min) / T_d`` (``c`` the distance rate per joint
    velocity, ``d`` the distance, ``d_min`` :data:`CLEARANCE_MARGIN_M`), so a link
    approaches the table or the floor no faster than exponentially. The bounds always
    admit the command that decelerates ``u_prev`` uniformly within the velocity-change
    bounds (and then holds it), so the rows never make the problem infeasible on their
    own: when the arm is already past a limit they ask only for that deceleration. The
    damper row asks for at most 90 % of the change of the manipulability rate that one
    period's velocity changes can make. With ``unit``, every row has unit norm (the QP
    solver sees every constraint on the same scale; :func:`unit_rows`).

    Args:
        arm: The arm's state.
        u_prev: The previous twist (6,).
        du_max: Velocity-change bounds (6,) per period, m/s and rad/s.
        Ts: Control period (s).
        Nc: Control horizon (blocks of 6 in ``z``).
        unit: Scale every row to unit norm.
        twist_max: The twist bounds (6,): the damper's floor follows the speed of
            ``u_prev`` (:func:`damper_floor`); None: the full floor.
        clearance: Append the clearance dampers (when the arm has any near link).

    Returns:
        ``(A, lo, hi)``: (:func:`n_joint_rows`, 6 Nc) rows and their bounds.
    """
    n = arm.n_joints
    M = arm._block0  # K; g K; K_a - K: joint velocity, manipulability rate, drift per twist
    peak = float(small_linalg.max_reduce(np.abs(u_prev) / du_max))  # .max() without its wrapper
    u_dec = (1.0 - min(1.0, 1.0 / peak)) * u_prev if peak > 0 else u_prev * 0.0
    held, dec = (M @ np.array([u_prev, u_dec]).T).T  # the held and decelerated command
    amax = arm.accel_limits * Ts
    vplan = arm._planned_speed
    # block 0, in absolute values first: joint velocities, damper (set below), drift
    hi0 = np.empty(2 * n + 1)
    lo0 = np.empty(2 * n + 1)
    np.minimum(vplan, arm.joint_velocity + amax, out=hi0[:n])
    np.maximum(-vplan, arm.joint_velocity - amax, out=lo0[:n])
    if arm.joint_positions is not None:
        up, down = arm._position_rates
        np.minimum(hi0[:n], up, out=hi0[:n])
        np.maximum(lo0[:n], down, out=lo0[:n])
    hi0[n], lo0[n] = _INF, -_INF
    hi0[n + 1 :] = arm._drift_bound
    np.negative(arm._drift_bound, out=lo0[n + 1 :])
    np.maximum(hi0, dec, out=hi0)
    np.minimum(lo0, dec, out=lo0)
    rows = n_joint_rows(n, Nc)
    if Nc == 1:
        A = M * du_max
        lo = lo0 - held
        hi = hi0 - held
    else:
        A = np.zeros((rows, 6 * Nc))
        lo = np.empty(rows)
        hi = np.empty(rows)
        A[: 2 * n + 1, :6] = M * du_max
        np.subtract(lo0, held, out=lo[: 2 * n + 1])
        np.subtract(hi0, held, out=hi[: 2 * n + 1])
    if arm.has_damper:
        rate = damper_rate(arm, twist_speed(u_prev, twist_max))
        lo[n] = min(rate - held[n], 0.9 * float(small_linalg.add_reduce(np.abs(A[n, :6]))))
        hi[n] = _INF
    # later blocks (u held after the deceleration admits them: speed rows at dec, change 0)
    KD = A[:n, :6]  # joint velocity per unit z of one block
    qu, qdec = held[:n], dec[:n]
    for j in range(1, Nc):
        r = 2 * n + 1 + n * (j - 1)
        A[r : r + n, : 6 * (j + 1)] = np.tile(KD, j + 1)
        lo[r : r + n] = np.minimum(-vplan, qdec) - qu
        hi[r : r + n] = np.maximum(vplan, qdec) - qu
        r += n * (Nc - 1)
        A[r : r + n, 6 * j : 6 * (j + 1)] = KD
        lo[r : r + n] = -amax
        hi[r : r + n] = amax
    if clearance and arm.clearance_rates is not None:
        A, lo, hi = _with_clearance_rows(arm, A, lo, hi, u_prev, u_dec, du_max, Nc)
    return unit_rows(A, lo, hi) if unit else (A, lo, hi)


def _with_clearance_rows(
    arm: ArmState,
    A: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    u_prev: NDArray[np.float64],
    u_dec: NDArray[np.float64],
    du_max: NDArray[np.float64],
    Nc: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``A, lo, hi`` with the clearance dampers of :func:`joint_rows` appended."""
    CK = arm.clearance_rates @ arm._inverse  # (k, 6): distance rate per camera twist
    k = CK.shape[0]
    held, dec = CK @ u_prev, CK @ u_dec
    least = -(arm.clearances - CLEARANCE_MARGIN_M) / DAMPER_TIME_S  # -inf: a zero row
    least = np.maximum(np.minimum(least, dec), -_INF)  # the decelerating command stays admissible
    Ac = np.zeros((k, 6 * Nc))
    Ac[:, :6] = CK * du_max
    return (
        np.vstack([A, Ac]),
        np.concatenate([lo, least - held]),
        np.concatenate([hi, np.full(k, _INF)]),
    )


def unit_rows(
    A: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Rows ``lo <= A z <= hi`` scaled to unit norm (zero rows are left as they are)."""
    norm = np.sqrt(np.einsum("ij,ij->i", A, A))
    norm[norm == 0.0] = 1.0
    return A / norm[:, None], lo / norm, hi / norm


def damper_floor(arm: ArmState, speed: float = 1.0) -> float:
    """The damper's floor for a camera at ``speed`` (the largest twist component as a
    fraction of its bound, clipped to [0, 1]).

    The floor is a braking margin: a camera at its speed bound needs all of it to stop
    approaching a singularity within its acceleration bound, a camera at rest none. So it
    falls linearly from ``manipulability_min`` at the bound to
    ``manipulability_min_at_rest`` at rest, and a goal below the floor is approached
    slowly instead of stalling.
    """
    rest = arm.manipulability_min_at_rest
    if rest is None:
        return arm.manipulability_min
    return rest + (arm.manipulability_min - rest) * min(1.0, max(0.0, speed))


def twist_speed(twist: ArrayLike, twist_max: ArrayLike | None) -> float:
    """The largest component of ``twist`` (6,) as a fraction of ``twist_max`` (6,); 1
    when ``twist_max`` is None (the damper's full floor)."""
    if twist_max is None:
        return 1.0
    return float((np.abs(np.asarray(twist, dtype=float)) / np.asarray(twist_max)).max())


def damper_rate(arm: ArmState, speed: float = 1.0) -> float:
    """The least manipulability rate ``dm/dt`` the damper admits now for a camera at
    ``speed`` (:func:`damper_floor`; -inf without a damper)."""
    if not arm.has_damper:
        return -math.inf
    m, m_min = arm.manipulability, damper_floor(arm, speed)
    # on m^2: near a singularity m ~ distance and g K ~ 1/m, so d(m^2)/dt = 2 m g K u has
    # a nearly constant gain, and the approach can be braked in time
    # below the floor it forbids going further down, but never forces motion (which could
    # cost the features' visibility): the task then stalls, and that is reported
    return min(0.0, -(m * m - m_min * m_min) / (2.0 * max(m, 1e-9) * DAMPER_TIME_S))


def limiting_joint(
    arm: ArmState,
    twist: ArrayLike,
    tol: float = 0.98,
    du_max: NDArray[np.float64] | None = None,
    twist_max: NDArray[np.float64] | None = None,
) -> int:
    """What holds ``twist`` back: a joint index (its speed or acceleration limit), ``n``
    (:attr:`ArmState.n_joints`: the manipulability damper) or -1 (nothing).

    A joint counts when ``twist`` uses at least ``tol`` of its planned speed, its
    position damper's rate or its drift bound; the damper when the command's
    manipulability rate is within ``1 - tol`` of the rate change one period's velocity
    changes ``du_max`` (6,) can make (the command's own size when None) of the least it
    admits (its floor at the speed of ``twist`` against ``twist_max``).
    """
    K = arm._inverse
    qd = K @ np.asarray(twist, dtype=float)
    use = np.abs(qd) / (SPEED_MARGIN * arm.speed_limits)
    if arm.joint_positions is not None:
        q, lim = arm.joint_positions, arm.position_limits
        # up >= 1e-9 and down <= -1e-9: no division by zero (an unlimited joint's is inf)
        up = np.maximum((lim[:, 1] - POSITION_MARGIN - q) / DAMPER_TIME_S, 1e-9)
        down = np.minimum((lim[:, 0] + POSITION_MARGIN - q) / DAMPER_TIME_S, -1e-9)
        use = np.maximum(use, np.where(qd > 0, qd / up, qd / down))
    if arm._drift is not None:
        drift = np.abs(arm._drift @ np.asarray(twist, dtype=float))
        use = np.maximum(use, drift / arm._drift_bound)
    i = int(np.argmax(use))
    if use[i] >= tol:
        return i
    if arm.has_damper:
        gK = arm._gK
        rate = float(gK @ np.asarray(twist, dtype=float))
        # within (1 - tol) of the rate change one period of velocity changes can make
        if du_max is None:
            du_max = np.abs(np.asarray(twist, dtype=float)) + 1e-12
        least = damper_rate(arm, twist_speed(twist, twist_max))
        if rate - least <= (1 - tol) * float(np.abs(gK * du_max).sum()):
            return arm.n_joints
    return -1


#: The fields :meth:`ArmState.unchecked` sets, in its arguments' order.
_UNCHECKED_FIELDS = (
    "jacobian",
    "joint_velocity",
    "speed_limits",
    "accel_limits",
    "manipulability",
    "manipulability_gradient",
    "manipulability_min",
    "manipulability_min_at_rest",
    "joint_positions",
    "position_limits",
    "jacobian_ahead",
    "lookahead_s",
    "clearance_rates",
    "clearances",
    "joint_weights",
)
