"""Velocity servo: step tracking under gravity, holding without sag, limits."""

from __future__ import annotations

import ibvs_sim  # noqa: F401  (selects the EGL backend before mujoco is imported)

# isort: split
import mujoco
import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sim import scene
from ibvs_sim.sim.robots import robot_spec
from ibvs_sim.sim.servo import VelocityServo

UR3 = robot_spec("ur3")
#: Upper arm raised 23 deg above horizontal, forearm nearly level: large gravity torques.
REACHING_Q = np.array([0.0, -0.4, 0.2, -1.5, -1.57, 0.0])


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return scene.build_scene()


@pytest.fixture
def servo(model: mujoco.MjModel) -> VelocityServo:
    data = mujoco.MjData(model)
    scene.reset_scene(model, data)
    return VelocityServo(model, data)


@pytest.mark.parametrize("joint", range(6))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_step_in_commanded_velocity_is_tracked_within_2_percent_after_0_1_s(
    model: mujoco.MjModel, servo: VelocityServo, joint: int, sign: float
) -> None:
    # Half the joint's speed limit: the shoulder moves 0.16 rad in 0.1 s, clear of the table.
    cmd = np.zeros(6)
    cmd[joint] = sign * 0.5 * servo.speed_limits[joint]
    assert np.linalg.norm(servo.data.qfrc_gravcomp) > 1.0  # gravity is acting and compensated
    q0 = servo.q
    for _ in range(5):
        servo.step(cmd, 0.02)
    qd = servo.qdot
    assert abs(qd[joint] - cmd[joint]) <= 0.02 * abs(cmd[joint])
    others = np.delete(qd, joint)
    assert np.abs(others).max() <= 0.02 * abs(cmd[joint])
    # The joint moved as far as the command asks, less the short rise (< 35 ms).
    moved = servo.q[joint] - q0[joint]
    assert 0.065 * abs(cmd[joint]) < sign * moved <= 0.1 * abs(cmd[joint])
    assert servo.data.ncon == 0


@pytest.mark.parametrize("q", [scene.DEFAULT_Q, REACHING_Q])
def test_zero_command_holds_the_arm_without_sag(model: mujoco.MjModel, q: np.ndarray) -> None:
    data = mujoco.MjData(model)
    scene.reset_scene(model, data, q)
    servo = VelocityServo(model, data)
    servo.hold(2.0)
    assert np.abs(servo.q - q).max() < 1e-4
    # The actuators carry the static gravity torque (oracle: inverse dynamics at rest) ...
    gravity = np.zeros(model.nv)
    scene.set_joint_positions(model, data, servo.q)
    mujoco.mj_rne(model, data, 0, gravity)
    dof = UR3.dof_indices(model)
    assert np.abs(gravity[dof]).max() > 5.0
    np.testing.assert_allclose(data.qfrc_actuator[dof], gravity[dof], atol=1e-3)
    # ... within the joint effort limits.
    assert np.all(np.abs(data.qfrc_actuator[dof]) <= UR3.effort_limits(model) + 1e-9)


def test_without_gravity_compensation_the_arm_sags(model: mujoco.MjModel) -> None:
    # Control for the hold test: the same hold with the compensation removed does sag.
    spec = scene.build_scene_spec()
    for body in spec.bodies:
        body.gravcomp = 0.0
    bare = spec.compile()
    data = mujoco.MjData(bare)
    scene.reset_scene(bare, data, REACHING_Q)
    servo = VelocityServo(bare, data)
    servo.hold(2.0)
    assert np.abs(servo.q - REACHING_Q).max() > 1e-2


def test_commands_are_clipped_to_the_speed_limits(servo: VelocityServo) -> None:
    lim = servo.speed_limits
    applied = servo.step(np.array([10.0, 0.0, 0.0, 0.0, 0.0, -20.0]), 0.1)
    assert servo.saturated
    np.testing.assert_allclose(applied, [lim[0], 0, 0, 0, 0, -lim[5]])
    np.testing.assert_allclose(servo.qdot[[0, 5]], [lim[0], -lim[5]], rtol=0.02)
    applied = servo.step(0.1 * lim, 0.04)
    assert not servo.saturated
    np.testing.assert_allclose(applied, 0.1 * lim)


def test_step_leaves_kinematics_consistent_with_the_state(
    model: mujoco.MjModel, servo: VelocityServo
) -> None:
    servo.step(np.full(6, 0.3), 0.04)
    check = mujoco.MjData(model)
    scene.set_joint_positions(model, check, servo.q)
    sid = model.site(UR3.camera_site).id
    np.testing.assert_allclose(servo.data.site_xpos[sid], check.site_xpos[sid], atol=1e-12)
    assert servo.data.time == pytest.approx(0.04)
    # Teleporting the arm clears the stale command: it then stays put.
    scene.set_joint_positions(model, servo.data, scene.DEFAULT_Q)
    servo.step(servo.data.ctrl[UR3.actuator_indices(model)], 0.1)
    assert np.abs(servo.q - scene.DEFAULT_Q).max() < 1e-6


def test_bad_commands_and_durations_are_rejected(servo: VelocityServo) -> None:
    with pytest.raises(ConfigError, match="6 finite"):
        servo.step(np.zeros(5), 0.04)
    with pytest.raises(ConfigError, match="6 finite"):
        servo.step(np.array([np.nan, 0, 0, 0, 0, 0]), 0.04)
    with pytest.raises(ConfigError, match="multiple of the timestep"):
        servo.step(np.zeros(6), 0.003)
    with pytest.raises(ConfigError, match="multiple of the timestep"):
        servo.step(np.zeros(6), 0.0)
    assert servo.n_steps(0.04) == 20


@pytest.mark.parametrize("joint", range(6))
def test_a_force_limited_joint_rises_without_chattering(model: mujoco.MjModel, joint: int) -> None:
    """A set-point step far beyond what the effort limit can follow in one physics step:
    the velocity rises monotonically at the limit and settles, instead of jumping between
    the force limits every step (a clipped force is integrated explicitly, and a servo
    with kv dt / I > 2 then diverges into a limit cycle)."""
    data = mujoco.MjData(model)
    scene.reset_scene(model, data)
    act = UR3.actuator_indices(model)[joint]
    dof = UR3.dof_indices(model)[joint]
    target = 0.5 * UR3.speed_limit_array()[joint]
    data.ctrl[act] = target
    qd = []
    for _ in range(100):  # 0.2 s
        mujoco.mj_step(model, data)
        qd.append(data.qvel[dof])
    qd = np.array(qd)
    assert np.abs(data.actuator_force[act]) < model.actuator_forcerange[act, 1]  # settled
    assert abs(qd[-1] - target) <= 0.02 * target
    reached = int(np.argmax(qd >= 0.98 * target))
    assert reached > 1  # the limit was hit: it took more than one step
    assert np.all(np.diff(qd[:reached]) > 0)  # no chatter on the way up
    # any overshoot dies out within 20 ms (a clipped stiff servo keeps jumping instead)
    assert np.all(np.abs(qd[reached + 10 :] - target) <= 0.02 * target)
