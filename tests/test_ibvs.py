"""The classic law v = -lambda L^+ e: gain, saturation, acceleration bound, matrix choice.

Oracles: numpy's least squares for ``L^+ e``; finite differences of the adaptive gain;
the free-flying camera for convergence.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ibvs_sim.control import ClassicIBVS, ControllerConfig
from ibvs_sim.control.ibvs import adaptive_gain
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.model import interaction_matrix
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, paper_scenario, simulate

K = PAPER_INTRINSICS
CFG = ControllerConfig()


def test_adaptive_gain_shape() -> None:
    l0, linf, slope = 4.0, 0.4, 0.3
    assert adaptive_gain(0.0, l0, linf, slope) == pytest.approx(l0)
    assert adaptive_gain(1e6, l0, linf, slope) == pytest.approx(linf)
    h = 1e-6
    d = (adaptive_gain(h, l0, linf, slope) - adaptive_gain(0.0, l0, linf, slope)) / h
    assert d == pytest.approx(-slope, rel=1e-4)
    xs = np.linspace(0, 100, 50)
    assert np.all(np.diff([adaptive_gain(x, l0, linf, slope) for x in xs]) < 0)


def test_law_matches_least_squares_when_unsaturated() -> None:
    cfg = dataclasses.replace(CFG, ibvs_gain=0.5, ibvs_limit_accel=False)
    ctrl = ClassicIBVS(cfg, K)
    p = DESIRED_FEATURES + np.array([[0.3, -0.2], [0.1, 0.4], [-0.2, 0.1], [0.2, 0.3]])
    Z = np.array([0.31, 0.33, 0.32, 0.30])
    out = ctrl.step(p, Z, DESIRED_FEATURES)
    L = interaction_matrix(p, Z, K)
    ref = -0.5 * np.linalg.lstsq(L, (p - DESIRED_FEATURES).reshape(-1), rcond=None)[0]
    assert np.allclose(out.twist, ref, rtol=1e-9, atol=1e-12)
    assert out.status == "ok" and np.isnan(out.alpha)


def test_saturation_keeps_the_direction_and_acceleration_bound_holds() -> None:
    cfg = dataclasses.replace(CFG, ibvs_gain=5.0, ibvs_limit_accel=False)
    cam = paper_scenario("test1")
    p, Z = cam.features(), cam.depths()
    out = ClassicIBVS(cfg, K).step(p, Z, DESIRED_FEATURES)
    L = interaction_matrix(p, Z, K)
    raw = -5.0 * np.linalg.pinv(L) @ (p - DESIRED_FEATURES).reshape(-1)
    assert np.abs(raw / CFG.twist_max).max() > 1.0  # the raw law exceeds the bounds
    assert np.abs(out.twist / CFG.twist_max).max() == pytest.approx(1.0)
    cos = out.twist @ raw / np.linalg.norm(out.twist) / np.linalg.norm(raw)
    assert cos == pytest.approx(1.0, abs=1e-12)
    limited = ClassicIBVS(dataclasses.replace(cfg, ibvs_limit_accel=True), K)
    first = limited.step(p, Z, DESIRED_FEATURES)
    assert np.all(np.abs(first.twist) <= CFG.du_max + 1e-12)
    assert np.abs(first.twist / CFG.du_max).max() == pytest.approx(1.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"ibvs_matrix": "desired"},
        {"ibvs_matrix": "mean"},
        {"ibvs_adaptive": True, "ibvs_gain_zero": 2.0, "ibvs_gain_inf": 0.5},
    ],
)
def test_variants_converge_on_the_free_flyer(kwargs: dict) -> None:
    cfg = dataclasses.replace(CFG, **kwargs)
    run = simulate(ClassicIBVS(cfg, K), paper_scenario("test2"), DESIRED_FEATURES, 10.0)
    e = np.linalg.norm(run.features - DESIRED_FEATURES, axis=-1).mean(axis=-1)
    assert e[-1] < 0.5
    assert np.all(
        np.abs(np.diff(np.vstack([np.zeros(6), run.twists]), axis=0)) <= CFG.du_max + 1e-9
    )


def test_desired_depths_are_validated() -> None:
    with pytest.raises(ConfigError, match="desired_depths"):
        ClassicIBVS(CFG, K, desired_depths=[0.3, 0.3, -1.0, 0.3])
