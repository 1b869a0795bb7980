"""Closed loop on the free-flying camera: convergence, bounds on the real motion, ordering.

Oracles: exact projection of the tag corners from a camera integrated on SE(3); the
bounds are checked on the simulated features and the applied twists, not on the
controller's own predictions.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.frames import se3_exp
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.freeflyer import (
    DESIRED_FEATURES,
    TEST_INITIAL_FEATURES,
    FreeFlyerRun,
    FreeFlyingCamera,
    desired_depth,
    desired_pose,
    paper_scenario,
    simulate,
)
from ibvs_sim.experiment.metrics import violation_px

CFG = ControllerConfig()
TOL = 1e-9
#: The controllers of this core (the linear MPC family and the classic law).
NAMES = ("mpc-l", "mpc-h", "fampc", "ibvs")


def mean_error(run: FreeFlyerRun) -> np.ndarray:
    return np.linalg.norm(run.features - DESIRED_FEATURES, axis=-1).mean(axis=-1)


def settle_time(run: FreeFlyerRun, px: float) -> float:
    """First time after which the mean error stays below ``px``."""
    above = np.flatnonzero(mean_error(run) >= px)
    return float(run.t[above[-1] + 1]) if above.size else 0.0


def test_free_flyer_integrates_exactly_and_projects() -> None:
    rng = np.random.default_rng(0)
    cam = paper_scenario("test1")
    xi = rng.uniform(-0.3, 0.3, 6)
    a, b = cam.copy(), cam.copy()
    a.step(xi, 0.4)
    for _ in range(10):
        b.step(xi, 0.04)
    assert np.allclose(a.T_world_cam, b.T_world_cam, atol=1e-12)
    assert np.allclose(a.T_world_cam, cam.T_world_cam @ se3_exp(0.4 * xi), atol=1e-12)
    P = a.points_cam()
    assert np.allclose(a.features(), PAPER_INTRINSICS.project(P))
    assert np.allclose(a.depths(), P[:, 2])


@pytest.mark.parametrize("test", ["test1", "test2"])
def test_paper_scenarios_reproduce_table_3(test: str) -> None:
    cam = paper_scenario(test, side_m=0.10)
    assert np.abs(cam.features() - TEST_INITIAL_FEATURES[test]).max() < 1.5
    goal = FreeFlyingCamera(corners_in_tag(0.10), desired_pose(0.10))
    assert np.allclose(goal.features(), DESIRED_FEATURES, atol=1e-9)
    assert np.allclose(goal.depths(), desired_depth(0.10))


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, str], FreeFlyerRun]:
    out = {}
    for name in NAMES:
        ctrl = make_controller(name, CFG, PAPER_INTRINSICS)
        for test in ("test1", "test2"):
            out[(name, test)] = simulate(ctrl, paper_scenario(test), DESIRED_FEATURES, 10.0)
    return out


@pytest.mark.parametrize("test", ["test1", "test2"])
@pytest.mark.parametrize("name", NAMES)
def test_controller_converges_within_all_bounds(runs, name: str, test: str) -> None:
    run = runs[(name, test)]
    e = mean_error(run)
    assert e[0] > 50.0
    assert e[-1] < 0.5 and np.all(e[-25:] < 0.5)  # converged and stays there
    tw = run.twists
    assert np.all(np.abs(tw) <= CFG.twist_max + TOL)
    dtw = np.diff(np.vstack([np.zeros(6), tw]), axis=0)  # from rest
    assert np.all(np.abs(dtw) <= CFG.du_max + TOL)
    lo, hi = CFG.output_bounds(4)
    assert violation_px(run.features, (lo[0], hi[0]), (lo[1], hi[1])) == 0.0
    assert all(o.status == "ok" for o in run.outputs)


def test_tight_output_bound_holds_on_the_simulated_features(runs) -> None:
    # Without a tight bound MPC-L's approach dips below v = 177 px in Test 1 ...
    free = runs[("mpc-l", "test1")]
    assert free.features[..., 1].min() < 177.0
    # ... with v >= 179 px (the desired features sit at 180) every MPC keeps the real
    # features above it, up to the linearization error of the prediction.
    cfg = dataclasses.replace(CFG, v_min_px=179.0)
    for name in ("mpc-l", "mpc-h", "fampc"):
        run = simulate(make_controller(name, cfg), paper_scenario("test1"), DESIRED_FEATURES, 10.0)
        assert run.features[..., 1].min() > 179.0 - 0.1, name
        assert mean_error(run)[-1] < 0.5


def test_ordering_of_the_mpc_variants(runs) -> None:
    """One set of settings: MPC-L fast, MPC-H slow, FAMPC in between and as fast as MPC-L
    to the 5 % response threshold; with noisy features FAMPC's commands are much
    smoother than MPC-L's, at no cost in steady error."""
    t_l = settle_time(runs[("mpc-l", "test1")], 0.5)
    t_h = settle_time(runs[("mpc-h", "test1")], 0.5)
    t_f = settle_time(runs[("fampc", "test1")], 0.5)
    assert t_l < t_f < t_h
    assert t_h > 1.8 * t_l
    for test in ("test1", "test2"):
        e0 = mean_error(runs[("mpc-l", test)])[0]
        rt = {n: settle_time(runs[(n, test)], 0.05 * e0) for n in ("mpc-l", "fampc")}
        assert rt["fampc"] <= rt["mpc-l"] + 0.1
        jerk, steady = {}, {}
        for name in ("mpc-l", "mpc-h", "fampc"):
            run = simulate(
                make_controller(name, CFG),
                paper_scenario(test),
                DESIRED_FEATURES,
                12.0,
                noise_px=0.3,
                rng=np.random.default_rng(1),
            )
            du = np.diff(run.twists, axis=0)
            jerk[name] = float(np.abs(np.diff(du, axis=0)).sum())
            steady[name] = float(mean_error(run)[run.t >= 6.0].mean())
        assert jerk["mpc-h"] < 0.5 * jerk["mpc-l"]
        assert jerk["fampc"] < 0.5 * jerk["mpc-l"]
        # the steady error is about 6 % lower on average over seeds (not per run)
        assert steady["fampc"] < 1.1 * steady["mpc-l"]


def test_fampc_with_depth_propagation_converges() -> None:
    cfg = dataclasses.replace(CFG, propagate_depth=True)
    run = simulate(make_controller("fampc", cfg), paper_scenario("test1"), DESIRED_FEATURES, 10.0)
    assert mean_error(run)[-1] < 0.5
    assert np.all(np.abs(run.twists) <= CFG.twist_max + TOL)
    lo, hi = CFG.output_bounds(4)
    assert violation_px(run.features, (lo[0], hi[0]), (lo[1], hi[1])) == 0.0


def test_tag_corner_order_and_validation() -> None:
    from ibvs_sim.core.errors import ConfigError

    c = corners_in_tag(0.2)
    # p1..p4: bottom-right, top-right, top-left, bottom-left (+x right, +y up on the tag)
    assert np.allclose(c, [[0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0], [-0.1, -0.1, 0]])
    for bad in (0.0, -1.0, float("nan"), "a"):
        with pytest.raises(ConfigError, match="side_m"):
            corners_in_tag(bad)  # type: ignore[arg-type]
