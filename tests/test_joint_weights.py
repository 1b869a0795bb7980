"""The weighted least-norm joint motion of a redundant arm (``ik.joint_limit_weighting``).

Oracles: central finite differences of the joint-range criterion; the Lagrange (KKT)
system of ``min qd^T W qd s.t. J qd = xi`` solved directly; numpy's pseudo-inverse for
``W = I``; the Panda's own Jacobian and the plant's arm state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.control.arm import ArmState
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import body_twist_between
from ibvs_sim.core.joint_weights import JointLimitWeights, weighted_inverse
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.setup_pose import initial_state
from ibvs_sim.plant.arm_plant import ArmPlant
from ibvs_sim.sim.ik import CameraTwistIK, IkConfig
from ibvs_sim.sim.robots import ROBOTS
from ibvs_sim.sim.scene import build_scene
from ibvs_sim.sim.target import TagSpec

ROOT = Path(__file__).resolve().parents[1]
PANDA = ROBOTS["panda"]
WEIGHTED = IkConfig(joint_limit_weighting=True)


def _ranges() -> tuple[np.ndarray, np.ndarray]:
    r = PANDA.range_array()
    return r[:, 0], r[:, 1]


def _random_q(rng: np.random.Generator, inset: float = 0.02) -> np.ndarray:
    lo, hi = _ranges()
    return rng.uniform(lo + inset, hi - inset)


def test_the_gradient_is_the_criterions_derivative() -> None:
    rng = np.random.default_rng(11)
    w = JointLimitWeights(*_ranges())
    h = 1e-6
    for _ in range(20):
        q = _random_q(rng, inset=0.05)
        fd = np.array(
            [(w.criterion(q + h * e) - w.criterion(q - h * e)) / (2 * h) for e in np.eye(7)]
        )
        g = w.gradient(q)
        assert np.allclose(g, fd, rtol=1e-5, atol=1e-5)


def test_weights_are_one_at_mid_range_and_grow_toward_either_end() -> None:
    lo, hi = _ranges()
    w = JointLimitWeights(lo, hi)
    mid = 0.5 * (lo + hi)
    assert np.allclose(w(mid), 1.0, rtol=0, atol=1e-12)
    assert w.criterion(mid) == pytest.approx(7.0)  # each joint's term is 1 there
    for j in range(7):
        for end, sign in ((hi[j], -1.0), (lo[j], 1.0)):
            prev = 1.0
            for gap in (1.0, 0.5, 0.2, 0.05, 0.0):  # rad from that end
                q = mid.copy()
                q[j] = end + sign * gap
                wj = w(q)[j]
                assert wj > prev and np.isfinite(wj)
                prev = wj
                others = np.delete(w(q), j)
                assert np.allclose(others, 1.0, atol=1e-12)  # the others keep theirs


def test_unlimited_joints_weigh_one_and_bad_ranges_are_refused() -> None:
    w = JointLimitWeights([-1.0, -np.inf], [1.0, np.inf])
    assert w(np.array([0.9, 123.0]))[1] == 1.0
    with pytest.raises(ConfigError, match="lower < upper"):
        JointLimitWeights([0.0, 1.0], [1.0, 0.5])


def test_the_weighted_inverse_is_the_least_weighted_norm_motion() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        # singular values in [0.1, 1], as an arm's away from a singularity
        U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
        V = np.linalg.qr(rng.normal(size=(7, 7)))[0]
        J = U @ np.diag(rng.uniform(0.1, 1.0, size=6)) @ V[:6]
        wts = rng.uniform(1.0, 50.0, size=7)
        xi = rng.normal(size=6)
        K = weighted_inverse(J, wts)
        # to the damping d^2 = 1e-12 against eigenvalues of J W^-1 J^T down to 2e-4
        assert np.allclose(J @ K, np.eye(6), atol=1e-7)
        # KKT of min 1/2 qd^T W qd s.t. J qd = xi
        kkt = np.block([[np.diag(wts), J.T], [J, np.zeros((6, 6))]])
        sol = np.linalg.solve(kkt, np.concatenate([np.zeros(7), xi]))
        assert np.allclose(K @ xi, sol[:7], rtol=0, atol=1e-7 * np.linalg.norm(sol[:7]))
        assert np.allclose(weighted_inverse(J, np.ones(7)), np.linalg.pinv(J), atol=1e-9)


def _panda_start() -> tuple[object, np.ndarray]:
    sc = load_scenario("test1", robot="panda")
    _, q0 = initial_state(sc)
    return build_scene(robot="panda"), q0


def test_the_ik_realizes_the_weighted_motion_plus_the_centring() -> None:
    """The IK's joint velocities are the rows' map ``K_w xi`` plus the capped centring,
    with joint 7 near its range end (where the two maps differ most)."""
    model, q0 = _panda_start()
    q = q0.copy()
    q[6] = PANDA.range_array()[6, 1] - 0.15  # 8.6 deg from its upper end
    xi = np.array([0.01, -0.006, 0.004, 0.02, -0.01, 0.016])
    on = CameraTwistIK.for_robot(model, PANDA, WEIGHTED)
    plain = CameraTwistIK.for_robot(model, PANDA)
    J = on.jacobian_at(q)
    w = on.joint_weights(q)
    assert w is not None and w[6] > 10 and plain.joint_weights(q) is None
    qd = on.solve(q, xi, 0.04)
    qd_plain = plain.solve(q, xi, 0.04)
    assert on.last_scale == 1.0
    fk = PANDA.camera_kinematics  # the camera moves by the twist over the period
    realized = body_twist_between(fk(q, None), fk(q + qd * 0.04, None), 0.04)
    assert np.allclose(realized, xi, rtol=0, atol=2e-5)
    centring = on._posture.velocity - plain._posture.velocity  # the weighted share
    n = np.linalg.svd(J)[2][-1]
    K = weighted_inverse(J, w)
    expected = n * (n @ (K @ xi))
    assert np.allclose(centring, expected, atol=1e-12)
    # the IK's null-space motion is that share plus the plain centring, to the Newton
    # correction's O(dt) (the same in both IKs)
    assert np.allclose(n @ (qd - qd_plain), n @ expected, atol=2e-3)
    # the joint near its end moves less than in the minimum-norm motion, and the weighted
    # norm is smaller
    qd_w, qd_n = K @ xi, np.linalg.pinv(J) @ xi
    assert abs(qd_w[6]) < abs(qd_n[6])
    assert qd_w @ (w * qd_w) < qd_n @ (w * qd_n)


def test_the_plants_arm_state_carries_the_ik_weights_to_the_joint_rows() -> None:
    sc = load_scenario("test1", robot="panda")
    T_world_tag, q0 = initial_state(sc)
    plant = ArmPlant.build(PANDA, TagSpec(), T_world_tag, sc.intrinsics, 0.04, WEIGHTED)
    plant.reset(q0, T_world_tag)
    arm = plant.arm_state()
    q = arm.joint_positions
    w = plant.ik.joint_weights(q)
    assert arm.joint_weights is not None and np.array_equal(arm.joint_weights, w)
    assert np.allclose(arm.inverse(), weighted_inverse(arm.jacobian, w, 1e-6), atol=1e-12)
    plain = ArmState(arm.jacobian, arm.joint_velocity, arm.speed_limits, arm.accel_limits)
    assert np.allclose(plain.inverse(), np.linalg.pinv(arm.jacobian), rtol=1e-6, atol=1e-9)


def test_a_six_joint_arm_ignores_the_weighting() -> None:
    model = build_scene()
    ik = CameraTwistIK.for_robot(model, ROBOTS["ur3"], WEIGHTED)
    assert ik.joint_weights(np.zeros(6)) is None


def test_the_scenario_key_turns_it_on_and_a_panda_run_converges_with_it(tmp_path: Path) -> None:
    """``[ik] joint_limit_weighting = true`` reaches the IK and the joint rows: on
    rot_p135 (whose runs stall with a joint held at its limit without it) FAMPC on the
    Panda converges within the camera's bounds; a non-boolean value is one clear line."""
    from ibvs_sim.core.errors import ScenarioError
    from ibvs_sim.experiment.scenario import loads_scenario
    from ibvs_sim.studies.suite import passes, run_task

    src = (ROOT / "scenarios" / "suite" / "rot_p135.toml").read_text()
    path = tmp_path / "rot_p135_wln.toml"
    path.write_text(src + "\n[ik]\njoint_limit_weighting = true\n")
    sc = load_scenario(str(path), robot="panda")
    assert sc.ik.joint_limit_weighting is True
    row = run_task(str(path), "fampc", True, robot="panda")
    assert passes(row), row
    with pytest.raises(ScenarioError, match=r"ik\.joint_limit_weighting.*true or false"):
        loads_scenario(src + "\n[ik]\njoint_limit_weighting = 1\n")


def test_with_a_hand_eye_error_the_rows_and_the_ik_map_a_twist_to_the_same_joints() -> None:
    """The rows see the believed camera frame (``J_b = A J``, ``A`` the adjoint of the
    mount error) and the IK the true one (``xi = A^-1 xi_b``): the weighted map gives
    the same joint velocities either way, ``K_w(A J) xi_b = K_w(J) A^-1 xi_b``."""
    from ibvs_sim.core.frames import adjoint, make_T, so3_exp

    rng = np.random.default_rng(3)
    model, q0 = _panda_start()
    ik = CameraTwistIK.for_robot(model, PANDA, WEIGHTED)
    for _ in range(5):
        q = np.clip(q0 + rng.normal(scale=0.3, size=7), *_ranges())
        J = ik.jacobian_at(q)
        w = ik.joint_weights(q)
        A = adjoint(
            make_T(so3_exp(rng.normal(scale=0.02, size=3)), rng.normal(scale=0.003, size=3))
        )
        xi_b = rng.normal(scale=0.1, size=6)
        vmax, amax = PANDA.speed_limit_array(), PANDA.accel_limit_array()
        believed = ArmState(A @ J, np.zeros(7), vmax, amax, joint_weights=w)
        true = weighted_inverse(J, w) @ np.linalg.solve(A, xi_b)
        assert np.allclose(believed.inverse() @ xi_b, true, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("bad", [np.ones(6), np.r_[np.ones(6), 0.0], np.r_[np.ones(6), np.nan]])
def test_an_arm_state_refuses_bad_joint_weights(bad: np.ndarray) -> None:
    J = np.random.default_rng(0).normal(size=(6, 7))
    v = PANDA.speed_limit_array()
    with pytest.raises(ConfigError, match="joint_weights must be 7 positive finite numbers"):
        ArmState(J, np.zeros(7), v, PANDA.accel_limit_array(), joint_weights=bad)


def test_the_weighting_works_without_the_centring() -> None:
    """``nullspace_gain = 0`` turns the centring off, not the weighting: the term's
    null-space velocity is then the weighted share alone."""
    model, q0 = _panda_start()
    q = q0.copy()
    q[6] = PANDA.range_array()[6, 1] - 0.15
    xi = np.array([0.01, -0.006, 0.004, 0.02, -0.01, 0.016])
    ik = CameraTwistIK.for_robot(
        model, PANDA, IkConfig(joint_limit_weighting=True, nullspace_gain=0)
    )
    assert ik.joint_weights(q) is not None
    ik.solve(q, xi, 0.04)
    J = ik.jacobian_at(q)
    n = np.linalg.svd(J)[2][-1]
    expected = n * (n @ (weighted_inverse(J, ik.joint_weights(q)) @ xi))
    assert np.linalg.norm(expected) > 1e-4
    assert np.allclose(ik._posture.velocity, expected, atol=1e-12)
    off = CameraTwistIK.for_robot(model, PANDA, IkConfig(nullspace_gain=0))
    assert off.joint_weights(q) is None and not off._posture.active
