"""Clearance dampers: the links' distances to the table and the floor, their rates, the rows
the controllers make of them, and a run whose path would otherwise meet the table."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.control.arm import (
    CLEARANCE_MARGIN_M,
    DAMPER_TIME_S,
    ArmState,
    joint_rows,
    n_joint_rows,
)
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.reachability import ArmReach
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.sim.clearance import CLEARANCE_ROWS, Clearance
from ibvs_sim.sim.robots import ROBOTS, robot_spec
from ibvs_sim.sim.scene import build_scene
from ibvs_sim.sim.target import TagSpec

CFG = ControllerConfig()


def _scene(name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = build_scene(TagSpec(), np.eye(4), robot=robot_spec(name))
    return model, mujoco.MjData(model)


def _at(model: mujoco.MjModel, data: mujoco.MjData, qadr: np.ndarray, q: np.ndarray) -> None:
    data.qpos[qadr] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_distance_rates_match_finite_differences(name: str) -> None:
    """Each row times a joint velocity is the rate of its link's distance to the nearest
    fixed geom (MuJoCo's mj_geomDistance, differenced along the joint velocity)."""
    arm = robot_spec(name)
    model, data = _scene(name)
    c = Clearance(model, arm, reach_m=0.4)
    qadr = arm.qpos_indices(model)
    lim = arm.position_limits()
    rng = np.random.default_rng(7)
    checked = agree = 0
    for _ in range(60):
        q = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi))
        _at(model, data, qadr, q)
        rows = c.rows(data)
        if rows is None:
            continue
        C, dist = rows
        assert C.shape == (CLEARANCE_ROWS, arm.n_joints)
        finite = dist[np.isfinite(dist)]
        assert np.all(np.diff(finite) >= 0)  # nearest first
        qd = rng.normal(size=arm.n_joints)
        h = 1e-6
        _at(model, data, qadr, q + h * qd)
        rows2 = c.rows(data)
        assert rows2 is not None
        for i in np.flatnonzero(np.isfinite(dist) & np.isfinite(rows2[1])):
            fd = (rows2[1][i] - dist[i]) / h
            checked += 1
            agree += abs(fd - C[i] @ qd) <= 1e-4 * (1 + abs(fd))
    # the rows are ordered by distance: two links of nearly equal distance may swap places
    # between q and q + h qd, which is the only way a row may disagree
    assert checked >= 20 and agree >= 0.95 * checked


def test_a_link_far_from_the_table_gets_no_row_and_a_near_one_its_true_distance() -> None:
    """The UR3 at its seed posture: every link well above the table (no rows); lowered
    toward it, the nearest distance is the one MuJoCo's collision gives (within 1 mm)."""
    arm = robot_spec("ur3")
    model, data = _scene("ur3")
    c = Clearance(model, arm, reach_m=0.1)
    qadr = arm.qpos_indices(model)
    reach = ArmReach("ur3")
    rng = np.random.default_rng(3)
    near_seen = far_seen = 0
    lim = arm.position_limits()
    for _ in range(200):
        q = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi))
        _at(model, data, qadr, q)
        rows = c.rows(data)
        # the reach check's own model, at the same q: the lowest point of every moving geom
        reach._set(q)
        rd = reach.data
        dmin = np.inf
        for g in np.flatnonzero(reach.moving_geom):
            for w in np.flatnonzero(reach.world_geom):
                dmin = min(dmin, mujoco.mj_geomDistance(reach.model, rd, int(g), int(w), 1.0, None))
        if dmin > 0.1 + 1e-9:
            far_seen += 1
            assert rows is None or not np.isfinite(rows[1]).any()
        elif dmin < 0.09:
            near_seen += 1
            assert rows is not None
            assert rows[1][0] == pytest.approx(dmin, abs=1e-3)
    assert near_seen >= 5 and far_seen >= 5


def _arm_with_clearance(d: float) -> ArmState:
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 6)) * 0.3 + np.eye(6) * 0.3
    C = rng.normal(size=(2, 6))
    return ArmState(
        J,
        np.zeros(6),
        np.full(6, np.pi),
        np.full(6, 15.0),
        clearance_rates=C,
        clearances=np.array([d, np.inf]),
    )


def test_clearance_row_is_the_damper_on_the_distance_rate() -> None:
    """With the previous command zero, the last rows are ``c K u >= -(d - d_min)/T_d``:
    a twist that approaches faster is outside, one just slower inside; a zero row at an
    infinite distance binds nothing."""
    d = 0.05
    arm = _arm_with_clearance(d)
    A, lo, hi = joint_rows(arm, np.zeros(6), CFG.du_max, CFG.Ts, 1, unit=False)
    assert A.shape[0] == n_joint_rows(6, 1, 2)
    rate = arm.clearance_rates @ np.linalg.solve(arm.jacobian, np.eye(6))  # (2, 6) per twist
    least = -(d - CLEARANCE_MARGIN_M) / DAMPER_TIME_S
    u_dir = -rate[0] / np.linalg.norm(rate[0])  # the twist that closes the gap fastest
    for f, inside in ((0.99, True), (1.01, False)):
        u = u_dir * f * least / (rate[0] @ u_dir)
        z = u / CFG.du_max
        assert (A[-2] @ z >= lo[-2] - 1e-12) == inside
    assert np.all(A[-1] == 0) or lo[-1] <= -1e20
    assert hi[-2:].min() >= 1e20


def test_clearance_rows_admit_the_deceleration_of_a_command_they_forbid() -> None:
    """Already approaching too fast: the rows still admit slowing the command down."""
    arm = _arm_with_clearance(0.012)
    rate = arm.clearance_rates[0] @ np.linalg.solve(arm.jacobian, np.eye(6))
    u_prev = -0.2 * rate / np.linalg.norm(rate)  # closing at 0.2 |rate| m/s
    peak = float((np.abs(u_prev) / CFG.du_max).max())
    u_dec = (1 - min(1.0, 1.0 / peak)) * u_prev
    A, lo, _ = joint_rows(arm, u_prev, CFG.du_max, CFG.Ts, 1, unit=False)
    z = (u_dec - u_prev) / CFG.du_max
    assert A[-2] @ z >= lo[-2] - 1e-12


def test_arm_state_checks_the_clearances() -> None:
    J = np.eye(6)
    base = (J, np.zeros(6), np.ones(6), np.ones(6))
    with pytest.raises(ConfigError, match="come together"):
        ArmState(*base, clearance_rates=np.zeros((1, 6)))
    with pytest.raises(ConfigError, match="clearance_rates must be"):
        ArmState(*base, clearance_rates=np.zeros((2, 5)), clearances=np.ones(2))
    with pytest.raises(ConfigError, match="finite"):
        ArmState(*base, clearance_rates=np.full((1, 6), np.nan), clearances=np.ones(1))


def test_rows_that_cannot_bind_leave_the_mpc_command_unchanged() -> None:
    """A link far enough that its damper cannot bind this step: the MPC's command is
    bit-identical to the command without clearance rows (the same QP layout)."""
    rng = np.random.default_rng(5)
    J = rng.normal(size=(6, 6)) * 0.3 + np.eye(6) * 0.3
    plain = ArmState(J, np.zeros(6), np.full(6, np.pi), np.full(6, 15.0))
    far = ArmState(
        J,
        np.zeros(6),
        np.full(6, np.pi),
        np.full(6, 15.0),
        clearance_rates=rng.normal(size=(3, 6)) * 0.1,
        clearances=np.array([5.0, 6.0, np.inf]),
    )
    side = 60.0
    p = np.array([[side, side], [side, -side], [-side, -side], [-side, side]]) + 200.0
    Z = np.full(4, 0.5)
    cmds = []
    for arm in (plain, far):
        ctrl = make_controller("mpc-l", CFG, PAPER_INTRINSICS)
        cmds.append(ctrl.step(p, Z, p + 40.0, arm=arm).twist)
    assert np.array_equal(cmds[0], cmds[1])


def test_a_path_that_met_the_table_now_keeps_clear_and_converges() -> None:
    """UR5e tilt_m120_25: the camera swings below the tilted tag and, without the
    dampers, the wrist touched the table top mid-path (4-15x the acceleration bound).
    Now no moving link comes within half the margin of a fixed geom (MuJoCo's collision
    check of the reach check's model, independent of the dampers' own distances), and the
    task converges within the bounds."""
    sc = load_scenario("tilt_m120_25", robot="ur5e")
    tr = run_scenario(sc, "fampc", oracle=True)
    reach = ArmReach("ur5e")
    reach.model.geom_margin[:] = 0.5 * CLEARANCE_MARGIN_M
    assert all(reach.contact(q) is None for q in tr.q)
    err = np.linalg.norm(tr.features_true[-1] - tr.desired, axis=1).max()
    assert err < 1.0
    dt = np.diff(tr.t)[:, None]
    acc = np.abs(np.diff(tr.twist_measured, axis=0) / dt)
    assert acc[:, :3].max() <= 1.15 * sc.controller.a_lin_max
    assert acc[:, 3:].max() <= 1.15 * sc.controller.a_ang_max


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_lowest_points_are_the_distances_to_a_horizontal_plane(name: str) -> None:
    """The first test's lowest point of each arm geom (closed forms per shape) equals its
    height above the floor plane by MuJoCo's mj_geomDistance, at random postures."""
    arm = robot_spec(name)
    model, data = _scene(name)
    c = Clearance(model, arm)
    qadr = arm.qpos_indices(model)
    lim = arm.position_limits()
    floor = model.geom("floor").id
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi))
        _at(model, data, qadr, q)
        low = c._lowest(data, data.geom_xmat[c.arm_geoms])
        for i, g in enumerate(c.arm_geoms):
            d = mujoco.mj_geomDistance(model, data, int(g), floor, 10.0, None)
            assert low[i] - data.geom_xpos[floor][2] == pytest.approx(d, abs=1e-9)


@pytest.mark.parametrize("Nc", [2, 3])
def test_with_a_longer_control_horizon_the_dampers_act_on_the_first_block(Nc: int) -> None:
    """Nc > 1: the clearance rows come last, act on u(k) only, and are the rows of Nc = 1."""
    arm = _arm_with_clearance(0.05)
    u_prev = np.array([0.01, -0.02, 0.0, 0.03, 0.0, -0.01])
    A1, lo1, hi1 = joint_rows(arm, u_prev, CFG.du_max, CFG.Ts, 1, unit=False)
    A, lo, hi = joint_rows(arm, u_prev, CFG.du_max, CFG.Ts, Nc, unit=False)
    assert A.shape == (n_joint_rows(6, Nc, 2), 6 * Nc)
    assert np.array_equal(A[-2:, :6], A1[-2:])
    assert np.all(A[-2:, 6:] == 0)
    assert np.array_equal(lo[-2:], lo1[-2:]) and np.array_equal(hi[-2:], hi1[-2:])


@pytest.mark.parametrize(("name", "Nc"), [("mpc-l", 1), ("mpc-l", 2), ("fampc", 2), ("nmpc", 1)])
def test_controllers_keep_a_near_link_within_its_damper(name: str, Nc: int) -> None:
    """A link 5 cm from the table whose distance the free command would close fast: the
    arm-aware command keeps ``c K u >= -(d - d_min) / T_d`` (the NMPC builds its rows the
    first time a link is near); without the link's row it would not."""
    side = 0.065
    P = np.array([[1, 1, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]]) * side / 2
    feats = PAPER_INTRINSICS.project(P + np.array([0.03, 0.02, 0.4]))
    desired = np.array([[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]])
    Z = np.full(4, 0.4)
    cfg = ControllerConfig(Nc=Nc)
    J = np.eye(6) * 0.5
    base = (J, np.zeros(6), np.full(6, np.pi), np.full(6, 15.0))
    free = make_controller(name, cfg, PAPER_INTRINSICS)
    u_free = free.step(feats, Z, desired, arm=ArmState(*base)).twist
    K = np.linalg.inv(J)
    c = -(u_free @ K.T) / float(u_free @ K.T @ (u_free @ K.T)) * 0.5  # c K u_free = -0.5 m/s
    d = 0.05
    least = -(d - CLEARANCE_MARGIN_M) / DAMPER_TIME_S
    near = ArmState(*base, clearance_rates=c[None, :], clearances=np.array([d]))
    held = make_controller(name, cfg, PAPER_INTRINSICS)
    u = held.step(feats, Z, desired, arm=near).twist
    assert c @ K @ u_free < least  # the free command would approach too fast
    assert c @ K @ u >= least - 1e-4  # the damped one does not
