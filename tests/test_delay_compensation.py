"""Delay compensation: the MPCs know the sensor's latency and predict through it.

Oracles: the free-flying camera (exact SE(3) integration of the twists, exact pinhole
projection) gives the true current features that the compensated late frame must equal;
convergence is measured on the true features. Without compensation the same loops are
shown to cycle near the goal (the bug this fixes), so the tests can fail.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ibvs_sim.control import make_controller
from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.delay_compensator import DelayCompensator
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T, so3_exp
from ibvs_sim.experiment.freeflyer import (
    DESIRED_FEATURES,
    FreeFlyingCamera,
    paper_scenario,
    simulate,
)

K = PAPER_INTRINSICS
MPCS = ("fampc", "mpc-l", "mpc-h", "nmpc")


def _random_camera(rng: np.random.Generator) -> FreeFlyingCamera:
    """Four points 0.2-0.6 m in front of a camera with a random orientation offset."""
    pts_cam = np.column_stack(
        [rng.uniform(-0.08, 0.08, 4), rng.uniform(-0.06, 0.06, 4), rng.uniform(0.2, 0.6, 4)]
    )
    T = make_T(so3_exp(rng.normal(0.0, 0.3, 3)), rng.normal(0.0, 0.2, 3))
    pts_world = pts_cam @ T[:3, :3].T + T[:3, 3]
    return FreeFlyingCamera(pts_world, T, K)


@pytest.mark.parametrize("latency", [1, 2, 3])
def test_late_frame_carried_forward_equals_the_current_features(latency: int) -> None:
    rng = np.random.default_rng(latency)
    Ts = 0.04
    for _ in range(5):
        cam = _random_camera(rng)
        comp = DelayCompensator(K, Ts, latency)
        frames = [(cam.features(), cam.depths())]
        u_prev = np.zeros(6)
        for k in range(12):
            seen = frames[max(0, k - latency)]
            p_now, Z_now = comp.step(*seen, u_prev)
            # the truth: the features of the camera now
            assert np.allclose(p_now, cam.features(), atol=1e-9), k
            assert np.allclose(Z_now, cam.depths(), atol=1e-12), k
            u_prev = rng.uniform(-0.3, 0.3, 6)
            cam.step(u_prev, Ts)
            frames.append((cam.features(), cam.depths()))


def test_no_latency_or_a_missing_frame_pass_through() -> None:
    cam = paper_scenario("test1")
    p, Z = cam.features(), cam.depths()
    out_p, out_Z = DelayCompensator(K, 0.04, 0).step(p, Z, np.ones(6))
    assert np.array_equal(out_p, p) and np.array_equal(out_Z, Z)
    comp = DelayCompensator(K, 0.04, 2)
    comp.step(p, Z, np.zeros(6))
    lost_p, lost_Z = comp.step(np.full((4, 2), np.nan), np.full(4, np.nan), np.full(6, 0.1))
    assert np.isnan(lost_p).all() and np.isnan(lost_Z).all()
    # reset forgets the twists: the first step compensates nothing
    comp.reset()
    again_p, _ = comp.step(p, Z, np.full(6, 0.1))
    assert np.array_equal(again_p, p)


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_bad_latency_is_refused(bad) -> None:
    with pytest.raises(ConfigError, match="latency_steps"):
        DelayCompensator(K, 0.04, bad)


def test_controllers_that_compensate_and_the_switch() -> None:
    for name in MPCS:
        c = make_controller(name, ControllerConfig(), K)
        c.set_latency(2)
        assert c.delay_compensator is not None and c.delay_compensator.latency_steps == 2
        c.set_latency(0)
        assert c.delay_compensator is None
    off = make_controller("mpc-l", ControllerConfig(delay_compensation=False), K)
    off.set_latency(2)
    assert off.delay_compensator is None
    # the classic law stays the textbook law
    assert not make_controller("ibvs", ControllerConfig(), K).compensates_latency


def _run(
    name: str, test: str, Nc: int, latency: int, *, compensate: bool = True, seconds: float = 8.0
) -> np.ndarray:
    """Mean pixel error (K+1,) of a free-flying camera run."""
    # Np = 20 with Nc = 5 for the QP controllers (NMPC: 10, its NLP grows with the horizon)
    Np = 20 if Nc == 5 and name != "nmpc" else 10
    cfg = ControllerConfig(Np=Np, Nc=Nc, delay_compensation=compensate)
    ctrl = make_controller(name, cfg, K)
    run = simulate(ctrl, paper_scenario(test), DESIRED_FEATURES, seconds, latency_steps=latency)
    return np.abs(run.features - DESIRED_FEATURES).mean(axis=(1, 2))


#: (Nc, latency) pairs run for every linear MPC; NMPC (an NLP per step) runs a subset.
MATRIX = [(Nc, latency) for Nc in (1, 2, 3, 5) for latency in (0, 1, 2, 3)]
NMPC_SUBSET = [(1, 3), (2, 1), (3, 2), (5, 3)]


@pytest.mark.parametrize("test", ["test1", "test2"])
@pytest.mark.parametrize("name", MPCS)
def test_every_mpc_converges_for_every_latency_and_control_horizon(name: str, test: str) -> None:
    worst = []
    for Nc, latency in NMPC_SUBSET if name == "nmpc" else MATRIX:
        e = _run(name, test, Nc, latency, seconds=6.0 if name == "nmpc" else 8.0)
        worst.append((float(e[-25:].max()), Nc, latency))
    # converged and still there over the last second (exact plant, no noise; FAMPC and
    # NMPC approach the last tenths of a pixel slowly under their high final alpha)
    assert max(worst)[0] < 0.5, sorted(worst)[-3:]


@pytest.mark.parametrize("name", ["mpc-l", "fampc", "nmpc"])
def test_without_compensation_a_long_control_horizon_cycles(name: str) -> None:
    # the bug: the plan assumes the late features are current; Nc = 2 with 2 periods of
    # latency never settles (MPC-H's heavy input weight hides it)
    e = _run(name, "test1", 2, 2, compensate=False, seconds=6.0)
    assert np.median(e[-50:]) > 1.0
    assert _run(name, "test1", 2, 2, seconds=6.0)[-25:].max() < 0.5


def test_mpc_h_converges_even_without_compensation() -> None:
    e = _run("mpc-h", "test1", 3, 1, compensate=False)
    assert e[-25:].max() < 0.5


def test_config_switch_is_validated() -> None:
    with pytest.raises(ConfigError, match="delay_compensation"):
        ControllerConfig(delay_compensation="yes")  # type: ignore[arg-type]
    assert (
        dataclasses.replace(ControllerConfig(), delay_compensation=False).delay_compensation
        is False
    )
