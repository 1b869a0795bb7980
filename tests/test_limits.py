"""The public twist-bounding helpers of outside controllers (ibvs_sim.control.limits)."""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.control import ControllerConfig
from ibvs_sim.control.limits import limit_twist, scale_into

CFG = ControllerConfig()  # 0.3 m/s, 0.3 rad/s; 0.6 m/s^2 and rad/s^2 at Ts = 0.04 s


def test_scale_into_keeps_the_direction_and_meets_the_tightest_bound() -> None:
    v = np.array([0.6, -0.15, 0.0, 0.0, 0.9, 0.0])
    out = scale_into(v, CFG.twist_max)
    assert np.allclose(out, v / 3.0)  # w_y = 0.9 against 0.3 is the tightest: 3 times
    inside = np.array([0.1, 0.0, -0.2, 0.0, 0.0, 0.05])
    assert np.array_equal(scale_into(inside, CFG.twist_max), inside)


def test_limit_twist_bounds_the_change_per_period_then_the_speed() -> None:
    du = CFG.du_max  # 0.024 per component
    u = limit_twist(np.array([1.0, 0, 0, 0, 0, 0]), np.zeros(6), CFG)
    assert u == pytest.approx([du[0], 0, 0, 0, 0, 0])
    prev = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.3])
    stop = limit_twist(np.zeros(6), prev, CFG)  # a lost tag: decelerate, not jump to 0
    assert stop == pytest.approx(prev - du[0] * np.sign(prev))
    for k in range(200):  # any sequence stays within both bounds
        wanted = np.random.default_rng(k).normal(0, 1, 6)
        nxt = limit_twist(wanted, prev, CFG)
        assert np.all(np.abs(nxt) <= CFG.twist_max + 1e-12)
        assert np.all(np.abs(nxt - prev) <= du + 1e-12)
        prev = nxt
