"""Camera-twist IK on the UR3: tracking, limits, and the manipulability term."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np
import pytest

from ibvs_sim.core.frames import body_twist_between
from ibvs_sim.sim.ik import CameraTwistIK, IkConfig, manipulability, site_body_jacobian
from ibvs_sim.sim.robots import robot_spec
from ibvs_sim.sim.scene import DEFAULT_Q, build_scene
from ibvs_sim.sim.ur3_dh import fk_camera

UR3 = robot_spec("ur3")
CAMERA_SITE, JOINT_NAMES = UR3.camera_site, UR3.joint_names

DT = 0.04


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_scene()


def _ik(model: mujoco.MjModel, **kw: float) -> CameraTwistIK:
    limits = dict(zip(JOINT_NAMES, UR3.speed_limit_array(), strict=True))
    return CameraTwistIK(model, CAMERA_SITE, limits, IkConfig(**kw))


def _jacobian(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_forward(model, d)
    return site_body_jacobian(model, d, model.site(CAMERA_SITE).id)


def test_body_jacobian_matches_differentiated_dh_kinematics(model: mujoco.MjModel) -> None:
    rng = np.random.default_rng(0)
    q = np.asarray(DEFAULT_Q) + rng.uniform(-0.5, 0.5, 6)
    J = _jacobian(model, q)
    h = 1e-6
    J_fd = np.column_stack(
        [body_twist_between(fk_camera(q), fk_camera(q + h * np.eye(6)[i]), h) for i in range(6)]
    )
    np.testing.assert_allclose(J, J_fd, atol=1e-5)
    assert manipulability(J) == pytest.approx(abs(np.linalg.det(J_fd)), rel=1e-4)


def test_twist_is_tracked_away_from_singularities(model: mujoco.MjModel) -> None:
    ik = _ik(model)
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 30:
        q = np.asarray(DEFAULT_Q) + rng.uniform(-0.6, 0.6, 6)
        J = _jacobian(model, q)
        if manipulability(J) < 2 * ik.config.manipulability_threshold:
            continue
        xi = rng.uniform(-0.3, 0.3, 6)
        ik.reset(np.linalg.solve(J, xi))  # already moving so: no acceleration limit binds
        qd = ik.solve(q, xi, DT)
        # the twist realized over the period, from the independent DH kinematics
        realized = body_twist_between(fk_camera(q), fk_camera(q + qd * DT), DT)
        assert np.linalg.norm(realized - xi) <= 5e-3 * np.linalg.norm(xi)
        assert ik.last_scale == 1.0 and ik.last_limiting_joint == -1
        checked += 1


def _ik_limited(model: mujoco.MjModel, accel: float = 15.0) -> CameraTwistIK:
    limits = dict(zip(JOINT_NAMES, UR3.speed_limit_array(), strict=True))
    acc = dict.fromkeys(JOINT_NAMES, accel)
    return CameraTwistIK(model, CAMERA_SITE, limits, IkConfig(), accel_limits=acc)


def _fast_twist_solves(
    model: mujoco.MjModel, ik: CameraTwistIK, seed: int, draws: int
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(q, xi, qd)``: the IK's solves of random twists up to 3 m/s, rad/s (mostly too
    fast for the joints) at random angles near the default pose, away from singularities."""
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        q = np.asarray(DEFAULT_Q) + rng.uniform(-0.5, 0.5, 6)
        if manipulability(_jacobian(model, q)) < 2 * ik.config.manipulability_threshold:
            continue
        xi = rng.uniform(-3, 3, 6)
        ik.reset()
        yield q, xi, ik.solve(q, xi, DT)


def test_unrealizable_twist_is_scaled_keeping_its_direction(model: mujoco.MjModel) -> None:
    """Too fast for the joints: the realized twist is s xi (same direction), s reported."""
    ik = _ik_limited(model, accel=1e6)
    vmax = UR3.speed_limit_array()
    scaled = 0
    for q, xi, qd in _fast_twist_solves(model, ik, seed=4, draws=20):
        assert np.all(np.abs(qd) <= vmax + 1e-12)
        s = ik.last_scale
        if s < 1:
            scaled += 1
            realized = body_twist_between(fk_camera(q), fk_camera(q + qd * DT), DT)
            cos = realized @ xi / (np.linalg.norm(realized) * np.linalg.norm(xi))
            assert cos > 1 - 1e-3  # the direction is kept over the period (to O(dt^2))
            assert np.linalg.norm(realized) == pytest.approx(s * np.linalg.norm(xi), rel=3e-2)
            assert np.max(np.abs(qd) / vmax) > 0.9  # scaled to (about) the limit, not below
            assert 0 <= ik.last_limiting_joint < 6
    assert scaled >= 5


def test_the_held_twist_is_what_the_period_realizes(model: mujoco.MjModel) -> None:
    """``last_twist_held`` is the camera's twist over the period with ``qd`` held (the
    forward kinematics, an independent model), to the Newton step's O(dt^2); the start
    twist ``J qd`` (``last_twist_realized``) is off by the step's own O(dt)."""
    ik = _ik_limited(model, accel=1e6)
    checked = 0
    for q, xi, qd in _fast_twist_solves(model, ik, seed=9, draws=30):
        if ik.last_scale >= 1:
            continue
        checked += 1
        over = body_twist_between(fk_camera(q), fk_camera(q + qd * DT), DT)
        err_held = np.linalg.norm(ik.last_twist_held - over)
        err_start = np.linalg.norm(ik.last_twist_realized - over)
        assert err_held <= 3e-2 * np.linalg.norm(over)  # the O(dt^2) left at the joint limits
        assert err_held < 0.5 * err_start
        assert np.allclose(
            ik.last_twist_held, ik.last_scale * xi, rtol=0, atol=1e-6 * np.abs(xi).max()
        )
    assert checked >= 5


def test_joint_acceleration_limit_holds(model: mujoco.MjModel) -> None:
    """A twist step from rest is taken in steps of at most a_max Ts per joint."""
    ik = _ik_limited(model, accel=5.0)
    q = np.asarray(DEFAULT_Q, dtype=float)
    xi = np.array([0.2, -0.1, 0.15, 0.3, -0.2, 0.3])
    prev = np.zeros(6)
    scales = []
    for _ in range(15):
        qd = ik.solve(q, xi, DT)
        assert np.all(np.abs(qd - prev) <= 5.0 * DT + 1e-9)
        scales.append(ik.last_scale)
        prev = qd
        q = q + qd * DT
    assert scales[0] < 1 and scales[-1] == 1.0  # it ramps up, then tracks


def test_no_step_in_joint_speed_at_the_singularity_threshold(model: mujoco.MjModel) -> None:
    """Joint velocities are continuous in q where the singularity terms switch on."""
    ik = _ik(model)
    th = ik.config.manipulability_threshold
    q0 = np.array(DEFAULT_Q, dtype=float)
    xi = np.array([0.05, 0.0, 0.0, 0.0, 0.1, 0.0])

    def at(w2: float) -> tuple[np.ndarray, float]:
        q = q0.copy()
        q[4] = w2  # wrist_2 -> 0 is a wrist singularity
        ik.reset()
        return ik.solve(q, xi, DT), ik.last_manipulability

    # bisect wrist_2 to the activation threshold
    lo, hi = -0.6, -0.005
    assert at(lo)[1] > th > at(hi)[1]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if at(mid)[1] > th else (lo, mid)
    # straddling the threshold by 2e-7 rad changes the joint speeds by O(2e-7), not a step
    (qa, ma), (qb, mb) = at(lo - 1e-7), at(hi + 1e-7)
    assert ma > th > mb
    assert np.max(np.abs(qa - qb)) < 1e-4
    # and the response stays Lipschitz along the whole walk into the singularity
    ws = np.linspace(-0.6, -0.02, 300)
    qds = np.array([at(w)[0] for w in ws])
    slope = np.abs(np.diff(qds, axis=0)).max(axis=1) / np.diff(ws)
    assert slope.max() < 50.0  # (rad/s) per rad of wrist motion


def test_joint_speed_limits_hold_for_excessive_twists(model: mujoco.MjModel) -> None:
    ik = _ik(model)
    vmax = UR3.speed_limit_array()
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = np.asarray(DEFAULT_Q) + rng.uniform(-0.5, 0.5, 6)
        qd = ik.solve(q, rng.uniform(-8, 8, 6), DT)
        assert np.all(np.abs(qd) <= vmax + 1e-12)


def test_ik_leaves_the_simulation_state_alone(model: mujoco.MjModel) -> None:
    ik = _ik(model)
    d = mujoco.MjData(model)
    d.qpos[:] = DEFAULT_Q
    mujoco.mj_forward(model, d)
    before = d.qpos.copy()
    ik.solve(d.qpos + 0.3, np.full(6, 0.2), DT)
    np.testing.assert_array_equal(d.qpos, before)


def _drive_toward_wrist_singularity(
    model: mujoco.MjModel, weight: float, damping: float
) -> np.ndarray:
    """Hold, for 1.2 s, a camera twist that by itself straightens the wrist (wrist_2 -> 0)."""
    ik = _ik(model, manipulability_weight=weight, damping_max=damping)
    q = np.array(DEFAULT_Q, dtype=float)
    q[4] = -0.6
    e5 = np.zeros(6)
    e5[4] = 0.5  # rad/s: reaches wrist_2 = 0 after 30 steps
    xi = _jacobian(model, q) @ e5
    ms = []
    for _ in range(30):
        qd = ik.solve(q, xi, DT)
        q = q + qd * DT
        ms.append(manipulability(_jacobian(model, q)))
    return np.array(ms)


def test_manipulability_term_keeps_the_arm_away_from_a_wrist_singularity(
    model: mujoco.MjModel,
) -> None:
    cfg = IkConfig()
    plain = _drive_toward_wrist_singularity(model, weight=0.0, damping=0.0)
    aware = _drive_toward_wrist_singularity(model, cfg.manipulability_weight, cfg.damping_max)
    # Plain least squares tracks the twist right into the singularity.
    assert plain[-1] < 1e-3 * cfg.manipulability_threshold
    # With the term, manipulability is never lower and ends well away from zero.
    assert np.all(aware >= plain - 1e-12)
    assert aware[-1] > 0.15 * cfg.manipulability_threshold


@pytest.mark.parametrize("robot", ["ur3", "panda"])
@pytest.mark.parametrize("solver", ["osqp", "quadprog"])
def test_every_installed_qp_backend_gives_the_active_set_solution(robot: str, solver: str) -> None:
    """The IK through another qpsolvers backend (mink's path) solves the same QP as DAQP
    called directly: the same joint velocities, slow twists and ones the limits scale.
    (OSQP with its own 1e-3 tolerance left the camera 1.2 px short after 3 s on the Panda.)"""
    import qpsolvers

    # osqp is a dependency, quadprog a test one: both must be there
    assert solver in qpsolvers.available_solvers
    arm = robot_spec(robot)
    scene = build_scene(robot=arm)
    ref = CameraTwistIK.for_robot(scene, arm, IkConfig())
    other = CameraTwistIK.for_robot(scene, arm, IkConfig(solver=solver))
    rng = np.random.default_rng(11)
    scaled = 0
    for _ in range(25):
        q = np.asarray(arm.home_q) + rng.uniform(-0.4, 0.4, arm.n_joints)
        xi = rng.uniform(-1, 1, 6) * rng.choice([0.1, 3.0])
        ref.reset()
        other.reset()
        qd_ref = ref.solve(q, xi, DT)
        scaled += ref.scaled
        np.testing.assert_allclose(other.solve(q, xi, DT), qd_ref, atol=1e-6)
    assert scaled > 0  # the limits bound some of the draws


def test_an_unknown_qp_backend_is_refused() -> None:
    from ibvs_sim.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"ik\.solver='nope' is not an installed"):
        IkConfig(solver="nope")
    with pytest.raises(ConfigError, match="damping"):
        IkConfig(damping=-1.0)
