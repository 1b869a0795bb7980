"""Longer horizons on the simulated UR3: every MPC converges inside the measured bounds.

The paper's test1 and test2 with the default sensor (one period of latency, pixel and
depth noise), oracle features, and the prediction and control horizons a user tries
first. Convergence is measured on the exact projection of the true corners; the speed
and acceleration on the camera motion the simulator produced (finite differences of the
measured twist), against the configured bounds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario

HORIZONS = ((10, 2), (10, 3), (20, 3), (20, 5))
SPEED_TOL = 1.02
ACCEL_TOL = 1.15


@pytest.mark.parametrize("controller", ["fampc", "mpc-l", "mpc-h", "nmpc"])
@pytest.mark.parametrize("name", ["test1", "test2"])
def test_long_horizons_converge_within_the_measured_bounds(name: str, controller: str) -> None:
    base = load_scenario(name)
    for Np, Nc in HORIZONS:
        c = dataclasses.replace(base.controller, Np=Np, Nc=Nc)
        sc = base.replace(controller=c)
        tr = run_scenario(sc, controller, oracle=True, duration_s=10.0)
        err = np.abs(tr.features_true - sc.desired_px).mean(axis=(1, 2))
        where = (name, controller, Np, Nc)
        assert err[-25:].max() < 1.0, (*where, err[-25:].max())  # the last second
        assert not tr.stalled, where
        tw = tr.twist_measured  # (K, 6) over each period
        speed = np.abs(tw).max(axis=0)
        assert speed[:3].max() <= SPEED_TOL * c.v_max, (*where, speed)
        assert speed[3:].max() <= SPEED_TOL * c.w_max, (*where, speed)
        acc = np.abs(np.diff(tw, axis=0)).max(axis=0) / c.Ts
        assert acc[:3].max() <= ACCEL_TOL * c.a_lin_max, (*where, acc)
        assert acc[3:].max() <= ACCEL_TOL * c.a_ang_max, (*where, acc)
