"""Workspace analysis: batched chain kinematics against MuJoCo and ur3_dh, reach by continuation.

Oracles: MuJoCo's kinematics and site Jacobian of the shipped model
(:func:`ibvs_sim.sim.ik.site_body_jacobian`), the independent DH forward kinematics
:func:`ibvs_sim.sim.ur3_dh.fk_camera`, the existing
least-squares reach :func:`ibvs_sim.experiment.setup_pose.solve_joint_angles`, and geometry of the
viewing poses.
"""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from ibvs_sim.core.errors import ConfigError, ScenarioError
from ibvs_sim.core.frames import inv_T, se3_log
from ibvs_sim.experiment import workspace as ws
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.setup_pose import solve_joint_angles, target_pose
from ibvs_sim.sim.ik import manipulability, site_body_jacobian
from ibvs_sim.sim.kinematics import arm_kinematics, manipulability_batch
from ibvs_sim.sim.robots import robot_spec
from ibvs_sim.sim.ur3_dh import fk_camera

UR3 = robot_spec("ur3")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(UR3.mjcf_path())


def test_batched_fk_and_jacobian_match_the_dh_reference_and_mujoco(model) -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, size=(12, 6))
    chain = arm_kinematics(UR3)
    fr = chain.poses(q)
    J = chain.camera_jacobian(fr)
    data = mujoco.MjData(model)
    sid = model.site(UR3.camera_site).id
    for k in range(len(q)):
        np.testing.assert_allclose(fr[k, -1], fk_camera(q[k]), atol=1e-12)
        data.qpos[UR3.qpos_indices(model)] = q[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        J_mj = site_body_jacobian(model, data, sid)
        np.testing.assert_allclose(J[k], J_mj, atol=1e-9)
        assert manipulability_batch(J[k : k + 1])[0] == pytest.approx(manipulability(J_mj))
        for i, body in enumerate(chain.bodies):  # every link where MuJoCo puts it
            np.testing.assert_allclose(fr[k, i, :3, 3], data.xpos[model.body(body).id], atol=1e-12)


def test_viewing_pose_looks_at_the_tag_centre_with_the_given_depth_and_tilt() -> None:
    for depth, roll, tilt, direction in [(0.2, 0, 0, 0), (0.35, 120, 30, 90), (0.5, -170, 40, 225)]:
        T = ws.viewing_pose(depth, roll, tilt, direction)
        centre_cam = inv_T(T) @ np.array([0, 0, 0, 1.0])
        np.testing.assert_allclose(centre_cam[:3], [0, 0, depth], atol=1e-12)
        axis = T[:3, 2]
        assert np.degrees(np.arccos(-axis[2])) == pytest.approx(tilt, abs=1e-9)
        if tilt > 0:  # displaced toward the direction in the tag plane
            phi = np.radians(direction)
            assert T[:3, 3] @ np.array([np.cos(phi), np.sin(phi), 0]) > 0
    # roll 0 and no tilt: the camera sees the tag upright (camera x = tag x, y = -tag y)
    np.testing.assert_allclose(ws.viewing_pose(0.3, 0, 0, 0)[:3, :3], np.diag([1, -1, -1]))


def test_batched_newton_agrees_with_the_least_squares_reach(model) -> None:
    q_range = UR3.range_array()
    chain = arm_kinematics(UR3)
    rng = np.random.default_rng(5)
    q_true = rng.uniform(-2.5, 2.5, size=(8, 6))
    targets = chain.camera_poses(q_true)
    q, err = ws.solve_batch(targets, q_true + rng.normal(0, 0.1, q_true.shape), q_range, chain)
    assert np.all(err < 1e-9)
    for k in range(len(q)):
        assert np.linalg.norm(se3_log(inv_T(fk_camera(q[k])) @ targets[k])) < 1e-8
    far = targets[:1].copy()
    far[0, :3, 3] = [0.9, 0.0, 0.2]  # 0.9 m from the base: beyond a2 + a3 + the wrist
    _, err_far = ws.solve_batch(far, q_true[:1], q_range, chain)
    assert err_far[0] > 1e-3
    with pytest.raises(ScenarioError):
        solve_joint_angles(far[0], q_true[0])


def test_every_reachable_grid_pose_is_reached_and_neighbours_stay_on_the_branch() -> None:
    sc = load_scenario("test1")
    grid = ws.WorkspaceGrid(
        depths_m=(0.15, 0.25, 0.6), rolls_deg=(-90.0, 0.0, 90.0, 180.0), tilts_deg=(0.0, 30.0)
    )
    T_world_tag = target_pose(sc.target)
    res = ws.analyse_workspace(T_world_tag, np.array(sc.robot.q_seed), grid=grid, exact=False)
    assert res.branches, "the reference pose of the default set-up is reachable"
    targets = np.einsum("ij,...jk->...ik", T_world_tag, ws.grid_poses(grid))
    for bm in res.branches:
        idx = np.argwhere(bm.reachable)
        assert len(idx) > 0
        for i in idx:
            q = bm.q[tuple(i)]
            err = se3_log(inv_T(fk_camera(q)) @ targets[tuple(i)])
            assert np.linalg.norm(err) < 1e-6
            assert np.all(np.abs(q) <= 2 * np.pi)
        # along roll, reachable neighbours differ by at most the continuity step
        both = bm.reachable[..., 1:] & bm.reachable[..., :-1]
        dq = np.abs(np.diff(bm.q, axis=3)).max(axis=-1)
        assert np.all(dq[both] <= 0.75 + 1e-9)
        m = bm.manipulability[bm.reachable]
        assert np.all(m > 0) and np.all(np.isnan(bm.manipulability[~bm.reachable]))
    # the first branch is the one the scenario's seed reaches
    q0 = solve_joint_angles(targets[0, 0, 1, 1], np.array(sc.robot.q_seed))
    np.testing.assert_allclose(res.branches[0].q_root, q0, atol=1e-6)


def test_envelope_summaries_count_grid_points() -> None:
    grid = ws.WorkspaceGrid(depths_m=(0.2, 0.3, 0.5), rolls_deg=(0.0, 90.0), tilts_deg=(0.0, 20.0))
    shape = grid.shape
    res = ws.WorkspaceResult(grid, np.eye(4), 0.2, 0.005)
    reach = np.ones(shape, dtype=bool)
    man = np.full(shape, 0.02)
    man[:, 1, 1, 0] = 0.006  # tilt 20, depth 0.3, roll 0: reachable but below 2x
    reach[:, :, 2, :] = False  # depth 0.5 unreachable
    bm = ws.BranchMap(np.zeros(6), reach, np.where(reach, man, np.nan), np.ones(shape), np.zeros(6))
    env = ws.envelope_mask(grid, 0.3, 20.0)
    s = ws.branch_summary(res, bm, env)
    n_env = 4 * 2 * 2 * 2
    assert s["reachable"] == 1.0 and s["good"] == pytest.approx((n_env - 4) / n_env)
    assert s["min_manipulability"] == pytest.approx(0.006)
    box = ws.measured_envelope(res, bm)
    assert box["max_tilt_deg"] == 20.0 and box["max_depth_m"] == 0.2  # 0.3 fails at tilt 20
    with pytest.raises(ConfigError):
        ws.WorkspaceGrid(rolls_deg=(10.0, 20.0))


def test_cli_workspace_json_and_bad_scenario() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "workspace", "test2", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["scenario"] == "test2" and out["branches"][0]["from_q_seed"]
    b = out["branches"][0]
    assert 0 < b["grid_reachable"] <= 1 and 0 <= b["envelope_good"] <= b["envelope_reachable"]
    bad = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "workspace", "no_such_scenario"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and bad.stderr.startswith("ibvs-sim: error:")
    assert len(bad.stderr.strip().splitlines()) == 1


def test_the_pandas_map_finishes_with_one_solution_per_branch_and_every_pose_reached() -> None:
    """The redundant arm: a handful of branches (sign patterns), not one per seed, and every
    pose of its map reproduced by Franka's modified-DH kinematics (an independent model)."""
    from ibvs_sim.sim.dh_tables import panda_fk_camera

    arm = robot_spec("panda")
    sc = load_scenario("test1", robot="panda")
    grid = ws.WorkspaceGrid(
        depths_m=(0.15, 0.25, 0.4), rolls_deg=(-90.0, 0.0, 90.0), tilts_deg=(0.0, 20.0)
    )
    T_world_tag = target_pose(sc.target)
    res = ws.analyse_workspace(T_world_tag, np.array(sc.robot.q_seed), grid=grid, robot=arm)
    labels = [bm.label.split(" ", 1)[1] for bm in res.branches]
    assert 1 < len(labels) <= 2 ** len(arm.branch_joints)
    assert len(set(labels)) == len(labels)
    targets = np.einsum("ij,...jk->...ik", T_world_tag, ws.grid_poses(grid))
    rng = arm.range_array()
    for bm in res.branches:
        idx = np.argwhere(bm.reachable)
        assert len(idx) > 0
        for i in idx:
            q = bm.q[tuple(i)]
            err = se3_log(inv_T(panda_fk_camera(q)) @ targets[tuple(i)])
            assert np.linalg.norm(err) < 1e-6
            assert np.all((q >= rng[:, 0] - 1e-9) & (q <= rng[:, 1] + 1e-9))
    # the scenario's branch reaches the reference pose from its own seed
    q0 = solve_joint_angles(targets[0, 0, 1, 1], np.array(sc.robot.q_seed), q_bounds=rng, robot=arm)
    np.testing.assert_allclose(res.branches[0].q_root, q0, atol=1e-6)


def test_a_redundant_arm_gets_one_root_per_sign_class_each_on_the_pose() -> None:
    # the Panda's solutions of one pose form continua: one root per class of the signs of
    # joint 2 and joint 6 (its branch joints), the seed's first
    from ibvs_sim.sim.dh_tables import panda_fk_camera

    sc = load_scenario("test1", robot="panda")
    T = target_pose(sc.target) @ ws.viewing_pose(0.25, 0.0, 0.0, 0.0)
    arm = robot_spec("panda")
    seed = np.asarray(sc.robot.q_seed)
    roots = ws.find_branches(T, seed, arm.range_array(), robot="panda")
    labels = [ws.branch_label(q, "panda").split(" ", 1)[1] for q in roots]
    assert 2 <= len(roots) <= 4 and len(set(labels)) == len(labels)
    first = solve_joint_angles(T, seed, robot="panda")
    np.testing.assert_array_equal(roots[0], first)
    rng = arm.range_array()
    for q in roots:
        assert np.linalg.norm(se3_log(inv_T(panda_fk_camera(q)) @ T)) < 1e-6
        assert np.all(q >= rng[:, 0]) and np.all(q <= rng[:, 1])
