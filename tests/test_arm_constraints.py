"""Joint limits inside the controllers: rows checked against the joint motion they stand for."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.control.arm import (
    DAMPER_TIME_S,
    DRIFT_FRACTION,
    SPEED_MARGIN,
    ArmState,
    damper_floor,
    damper_rate,
    joint_rows,
    limiting_joint,
    lookahead_time,
    n_joint_rows,
)
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError

CFG = ControllerConfig()
TS = CFG.Ts
DU = CFG.du_max
VMAX = np.array([np.pi] * 3 + [2 * np.pi] * 3)
AMAX = np.full(6, 15.0)


def _random_arm(rng: np.random.Generator, scale: float = 0.3) -> ArmState:
    J = rng.normal(size=(6, 6)) * scale
    J += np.eye(6) * scale  # well conditioned
    qd = rng.uniform(-0.5, 0.5, 6) * VMAX  # within the speed limits
    return ArmState(J, qd, VMAX, AMAX)


def _joint_ok(arm: ArmState, u_prev: np.ndarray, u: np.ndarray, tol: float = 1e-9) -> bool:
    qd = np.linalg.solve(arm.jacobian, u)  # the joint motion that realizes u, independently
    speed = np.all(np.abs(qd) <= SPEED_MARGIN * arm.speed_limits + tol)
    accel = np.all(np.abs(qd - arm.joint_velocity) <= arm.accel_limits * TS + tol)
    return bool(speed and accel)


@pytest.mark.parametrize("seed", range(5))
def test_rows_are_the_joint_limits(seed: int) -> None:
    """For random z: inside the rows <=> the joint speeds and accelerations are in bounds."""
    rng = np.random.default_rng(seed)
    arm = _random_arm(rng, scale=0.05)  # small J: joint limits are reachable in one step
    u_prev = arm.jacobian @ arm.joint_velocity  # the arm realized the previous command
    A, lo, hi = joint_rows(arm, u_prev, DU, TS, 1)
    agree = inside = 0
    for _ in range(400):
        z = rng.uniform(-1, 1, 6)
        in_rows = bool(np.all(A[:6] @ z >= lo[:6] - 1e-9) and np.all(A[:6] @ z <= hi[:6] + 1e-9))
        agree += in_rows == _joint_ok(arm, u_prev, u_prev + DU * z)
        inside += in_rows
    assert agree == 400
    assert 0 < inside < 400  # both sides of the limits were sampled


def test_deceleration_always_admitted() -> None:
    """Even past every limit, the uniform deceleration of the last command stays admissible."""
    rng = np.random.default_rng(3)
    J = np.eye(6) * 0.02  # tiny J: the held command needs 15 rad/s, beyond the limits
    u_prev = np.full(6, 0.3)
    arm = ArmState(J, rng.uniform(-1, 1, 6), VMAX, AMAX)
    A, lo, hi = joint_rows(arm, u_prev, DU, TS, 1)
    z_dec = -(min(1.0, 1.0 / (np.abs(u_prev) / DU).max()) * u_prev) / DU
    assert np.all(A @ z_dec >= lo - 1e-12) and np.all(A @ z_dec <= hi + 1e-12)


def test_arm_state_is_validated() -> None:
    with pytest.raises(ConfigError, match="jacobian"):
        ArmState(np.zeros((5, 6)), np.zeros(6), VMAX, AMAX)
    with pytest.raises(ConfigError, match="speed_limits"):
        ArmState(np.eye(6), np.zeros(6), -VMAX, AMAX)
    with pytest.raises(ConfigError, match="joint_velocity"):
        ArmState(np.eye(6), np.full(6, np.nan), VMAX, AMAX)


def _task() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A view of the tag 0.4 m away, 60 px off the goal square (px, m)."""
    side = 0.065
    P = np.array([[1, 1, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]]) * side / 2
    feats = PAPER_INTRINSICS.project(P + np.array([0.03, 0.02, 0.4]))
    desired = np.array([[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]])
    return feats, np.full(4, 0.4), desired


@pytest.mark.parametrize("name", ["fampc", "mpc-l", "mpc-h", "nmpc"])
def test_controllers_keep_the_joint_speeds(name: str) -> None:
    """With a weak arm (small J), the command stays realizable; without it, it would not be."""
    feats, Z, desired = _task()
    J = np.diag([0.004, 0.004, 0.004, 0.01, 0.01, 0.01])  # max speed ~0.012 m/s
    arm = ArmState(J, np.zeros(6), VMAX, np.full(6, 1e3))
    free = make_controller(name, CFG, PAPER_INTRINSICS)
    held = make_controller(name, CFG, PAPER_INTRINSICS)
    worst_free = worst_held = 0.0
    for _ in range(15):
        u_free = free.step(feats, Z, desired).twist
        out = held.step(feats, Z, desired, arm=arm)
        assert out.status in ("ok", "soft")
        worst_free = max(worst_free, float(np.max(np.abs(np.linalg.solve(J, u_free)) / VMAX)))
        worst_held = max(worst_held, float(np.max(np.abs(np.linalg.solve(J, out.twist)) / VMAX)))
    assert worst_free > 1.5  # the free command would need more than the arm can do ...
    assert worst_held <= SPEED_MARGIN + 1e-4  # ... the arm-aware one never does


@pytest.mark.parametrize("name", ["fampc", "nmpc"])
def test_manipulability_damper(name: str) -> None:
    """The command's manipulability rate never falls below -(m - m_min) / T_d."""
    feats, Z, desired = _task()
    rng = np.random.default_rng(0)
    ctrl = make_controller(name, CFG, PAPER_INTRINSICS)
    J = np.eye(6) * 0.3
    g = rng.normal(size=6)  # dm/dq
    m, m_min = 0.01, 0.0095
    arm = ArmState(
        J,
        np.zeros(6),
        VMAX,
        np.full(6, 1e3),
        m,
        manipulability_gradient=g,
        manipulability_min=m_min,
    )
    free = make_controller(name, CFG, PAPER_INTRINSICS)
    rates_free, rates = [], []
    for _ in range(10):
        u = ctrl.step(feats, Z, desired, arm=arm).twist
        rates.append(g @ np.linalg.solve(J, u))
        rates_free.append(g @ np.linalg.solve(J, free.step(feats, Z, desired).twist))
    floor = damper_rate(arm)
    assert floor == pytest.approx(-(m * m - m_min * m_min) / (2 * m * DAMPER_TIME_S))
    assert min(rates_free) < floor  # the free command would run into the singularity
    assert min(rates) >= floor - 1e-5


def test_limiting_joint_names_what_binds() -> None:
    J = np.eye(6) * 0.1
    arm = ArmState(J, np.zeros(6), VMAX, AMAX)
    u = np.zeros(6)
    assert limiting_joint(arm, u) == -1
    u[2] = 0.1 * SPEED_MARGIN * VMAX[2]  # joint 2 exactly at its planned limit
    assert limiting_joint(arm, u) == 2
    g = np.zeros(6)
    g[0] = 1.0
    damped = ArmState(
        J, np.zeros(6), VMAX, AMAX, 0.01, manipulability_gradient=g, manipulability_min=0.005
    )
    v = np.zeros(6)
    v[0] = 0.1 * damper_rate(damped)  # joint 0 moves m down at the least admitted rate
    assert limiting_joint(damped, v, du_max=DU) == 6
    assert limiting_joint(damped, 0.1 * v, du_max=DU) == -1


def test_position_damper_stops_short_of_the_limit() -> None:
    """Driving a joint toward its limit: the command slows it so it never crosses."""
    from ibvs_sim.control.arm import POSITION_MARGIN

    J = np.eye(6) * 0.1
    lim = np.tile([-2 * np.pi, 2 * np.pi], (6, 1))
    q = np.zeros(6)
    q[0] = 2 * np.pi - 0.3  # 0.3 rad from the upper limit of joint 0
    u_prev = np.zeros(6)
    u_prev[0] = 0.1 * 0.3  # joint 0 moving up at 0.3 rad/s
    arm = ArmState(
        J, np.linalg.solve(J, u_prev), VMAX, AMAX, joint_positions=q, position_limits=lim
    )
    A, lo, hi = joint_rows(arm, u_prev, DU, TS, 1)
    # the largest joint-0 velocity the rows admit, from an independent LP over the z box
    from scipy.optimize import linprog

    c = -A[0]  # maximize row 0 (joint 0's velocity change, scaled)
    res = linprog(
        c,
        A_ub=np.vstack([A[:6], -A[:6]]),
        b_ub=np.concatenate([hi[:6], -lo[:6]]),
        bounds=[(-1, 1)] * 6,
    )
    qd0 = np.linalg.solve(J, u_prev + DU * res.x)[0]
    assert qd0 <= (0.3 - POSITION_MARGIN) / DAMPER_TIME_S + 1e-9
    assert limiting_joint(arm, u_prev + DU * res.x) == 0


def test_later_blocks_bound_their_joint_speeds_and_changes() -> None:
    """Nc = 2: the rows of block 1 are its joint speeds and its change from block 0."""
    rng = np.random.default_rng(5)
    arm = _random_arm(rng, scale=0.05)
    u_prev = arm.jacobian @ arm.joint_velocity
    A, lo, hi = joint_rows(arm, u_prev, DU, TS, 2)
    assert A.shape == (n_joint_rows(6, 2), 12)
    agree = inside = 0
    for _ in range(400):
        z = rng.uniform(-1, 1, 12)
        u0 = u_prev + DU * z[:6]
        u1 = u0 + DU * z[6:]
        q0, q1 = np.linalg.solve(arm.jacobian, u0), np.linalg.solve(arm.jacobian, u1)
        ok = (
            _joint_ok(arm, u_prev, u0)
            and np.all(np.abs(q1) <= SPEED_MARGIN * VMAX + 1e-9)
            and np.all(np.abs(q1 - q0) <= AMAX * TS + 1e-9)
        )
        used = np.r_[0:6, 13:25]  # every row but the (absent) damper's and drift rows
        rows = A[used] @ z
        in_rows = bool(np.all(rows >= lo[used] - 1e-9))
        in_rows = in_rows and bool(np.all(rows <= hi[used] + 1e-9))
        agree += in_rows == ok
        inside += in_rows
    assert agree == 400 and 0 < inside < 400


def _drifting_arm(rng: np.random.Generator, change: float) -> ArmState:
    """A random arm whose Jacobian one look-ahead on differs by ``change`` (relative)."""
    arm = _random_arm(rng, scale=0.3)
    J_ahead = arm.jacobian + change * rng.normal(size=(6, 6)) * 0.3
    return ArmState(
        arm.jacobian, arm.joint_velocity, VMAX, AMAX, jacobian_ahead=J_ahead, lookahead_s=0.25
    )


@pytest.mark.parametrize("seed", range(4))
def test_drift_rows_bound_how_a_held_twist_changes_its_joint_velocities(seed: int) -> None:
    """Inside the drift rows <=> |J_a^-1 u - J^-1 u| <= f qdd_max T_a (solved independently)."""
    rng = np.random.default_rng(10 + seed)
    arm = _drifting_arm(rng, change=0.3)
    u_prev = np.zeros(6)  # at rest: the deceleration admits nothing extra
    A, lo, hi = joint_rows(arm, u_prev, DU, TS, 1)
    rows = slice(7, 13)
    cap = DRIFT_FRACTION * AMAX * 0.25
    agree = inside = 0
    for _ in range(400):
        z = rng.uniform(-1, 1, 6) * rng.uniform(0, 12)  # beyond one period: both sides
        u = u_prev + DU * z
        drift = np.linalg.solve(arm.jacobian_ahead, u) - np.linalg.solve(arm.jacobian, u)
        ok = bool(np.all(np.abs(drift) <= cap + 1e-9))
        r = A[rows] @ z
        in_rows = bool(np.all(r >= lo[rows] - 1e-9) and np.all(r <= hi[rows] + 1e-9))
        agree += in_rows == ok
        inside += in_rows
    assert agree == 400
    assert 0 < inside < 400


def test_drift_rows_admit_the_deceleration_of_a_command_they_forbid() -> None:
    rng = np.random.default_rng(7)
    arm = _drifting_arm(rng, change=2.0)  # the held command drifts far beyond the bound
    u_prev = np.full(6, 0.3)
    drift = np.linalg.solve(arm.jacobian_ahead, u_prev) - np.linalg.solve(arm.jacobian, u_prev)
    assert np.abs(drift).max() > DRIFT_FRACTION * 15.0 * 0.25  # the held command breaks it
    A, lo, hi = joint_rows(arm, u_prev, DU, TS, 1)
    z_dec = -(min(1.0, 1.0 / (np.abs(u_prev) / DU).max()) * u_prev) / DU
    assert np.all(A @ z_dec >= lo - 1e-12) and np.all(A @ z_dec <= hi + 1e-12)
    assert not np.all(A @ np.zeros(6) >= lo - 1e-12)  # holding it is not admitted


def test_lookahead_time_is_half_the_time_to_reach_the_speed_bound() -> None:
    # paper bounds: 0.3 m/s and 0.3 rad/s at 0.6 m/s^2 and 0.6 rad/s^2: 0.5 s to full speed
    assert lookahead_time(CFG.v_max, CFG.w_max, CFG.a_lin_max, CFG.a_ang_max) == pytest.approx(0.25)
    assert lookahead_time(0.3, 0.6, 0.6, 0.6) == pytest.approx(0.5)  # the slower one counts


def test_arm_state_checks_the_look_ahead() -> None:
    with pytest.raises(ConfigError, match="jacobian_ahead"):
        ArmState(np.eye(6), np.zeros(6), VMAX, AMAX, jacobian_ahead=np.eye(5), lookahead_s=0.2)
    with pytest.raises(ConfigError, match="lookahead_s"):
        ArmState(np.eye(6), np.zeros(6), VMAX, AMAX, jacobian_ahead=np.eye(6), lookahead_s=0.0)


def _damped_arm(m: float, rest: float | None) -> ArmState:
    g = np.zeros(6)
    g[0] = 1.0  # joint 0 alone changes m
    return ArmState(
        np.eye(6) * 0.1,
        np.zeros(6),
        VMAX,
        AMAX,
        m,
        manipulability_gradient=g,
        manipulability_min=0.0125,
        manipulability_min_at_rest=rest,
    )


def test_damper_floor_falls_with_the_speed_to_its_value_at_rest() -> None:
    arm = _damped_arm(0.01, rest=0.005)
    assert damper_floor(arm, 1.0) == pytest.approx(0.0125)
    assert damper_floor(arm, 3.0) == pytest.approx(0.0125)  # beyond the bound: the full floor
    assert damper_floor(arm, 0.0) == pytest.approx(0.005)
    assert damper_floor(arm, 0.4) == pytest.approx(0.005 + 0.4 * 0.0075)
    assert damper_floor(_damped_arm(0.01, rest=None), 0.0) == pytest.approx(0.0125)
    # below the full floor but above the one at rest: at rest m may fall, at speed not
    assert damper_rate(arm, 1.0) == 0.0
    m, f = 0.01, 0.005
    assert damper_rate(arm, 0.0) == pytest.approx(-(m * m - f * f) / (2 * m * DAMPER_TIME_S))


def test_damper_row_uses_the_floor_at_the_previous_commands_speed() -> None:
    """The row's bound on d(m)/dt, by hand: g K u >= rate(floor at |u_prev| / u_max)."""
    arm = _damped_arm(0.01, rest=0.005)
    K = np.linalg.inv(arm.jacobian)
    for frac in (0.0, 0.5, 1.0):
        u_prev = np.zeros(6)
        u_prev[0] = frac * CFG.v_max
        A, lo, _ = joint_rows(arm, u_prev, DU, TS, 1, unit=False, twist_max=CFG.twist_max)
        gK = arm.manipulability_gradient @ K
        want = min(damper_rate(arm, frac) - gK @ u_prev, 0.9 * float(np.abs(gK * DU).sum()))
        assert lo[6] == pytest.approx(want)
        np.testing.assert_allclose(A[6], gK * DU)


def test_arm_state_checks_the_floor_at_rest() -> None:
    with pytest.raises(ConfigError, match="manipulability_min_at_rest"):
        _damped_arm(0.01, rest=0.02)


@pytest.mark.parametrize(("name", "Nc"), [("fampc", 1), ("mpc-l", 2), ("nmpc", 1)])
def test_a_seven_joint_arm_gets_rows_of_its_own_size(name: str, Nc: int) -> None:
    """A redundant 7-joint arm: the rows follow its joint count, and the command's joint
    speeds (the minimum-norm map, numpy's pseudo-inverse) stay within the limits."""
    feats, Z, desired = _task()
    rng = np.random.default_rng(7)
    J = np.hstack([np.diag([0.004, 0.004, 0.004, 0.01, 0.01, 0.01]), rng.normal(0, 1e-3, (6, 1))])
    vmax = np.array([2.175] * 4 + [2.61] * 3)
    arm = ArmState(J, np.zeros(7), vmax, np.full(7, 1e3))
    cfg = dataclasses.replace(CFG, Nc=Nc)
    held = make_controller(name, cfg, PAPER_INTRINSICS)
    free = make_controller(name, cfg, PAPER_INTRINSICS)
    pinv = np.linalg.pinv(J)
    worst_free = worst_held = 0.0
    for _ in range(12):
        out = held.step(feats, Z, desired, arm=arm)
        assert out.status in ("ok", "soft")
        u_free = free.step(feats, Z, desired).twist
        worst_held = max(worst_held, float(np.max(np.abs(pinv @ out.twist) / vmax)))
        worst_free = max(worst_free, float(np.max(np.abs(pinv @ u_free) / vmax)))
    assert worst_free > 1.5
    assert worst_held <= SPEED_MARGIN + 1e-3
