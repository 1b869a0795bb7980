"""The visibility stress scenario: the classic law leaves the bounds, FAMPC does not.

Oracles: the exact projection of the tag corners in the simulation (violations and
errors are measured on it, not on the controllers' predictions) and the rendered
detection statuses.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ibvs_sim.experiment.metrics import violation_px
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import builtin_scenarios, load_scenario


def test_every_builtin_scenario_shares_the_test1_settings() -> None:
    names = set(builtin_scenarios())
    assert {"test1", "test2", "moving", "visibility"} <= names
    ref = load_scenario("test1")
    for name in sorted(names):
        sc = load_scenario(name)
        assert sc.controller == ref.controller, name
        assert sc.sensor == ref.sensor and sc.ik == ref.ik, name
        assert sc.robot == ref.robot, name
        assert np.array_equal(sc.desired_px, ref.desired_px), name


def test_visibility_start_is_inside_the_image_and_the_bounds() -> None:
    sc = load_scenario("visibility")
    c = sc.controller
    assert sc.intrinsics.in_image(sc.initial_px).all()
    assert violation_px(sc.initial_px, (c.u_min_px, c.u_max_px), (c.v_min_px, c.v_max_px)) == 0
    # close to the right bound, and rotated far from the goal about the optical axis
    assert c.u_max_px - sc.initial_px[:, 0].max() < 20
    d0 = sc.desired_px[1] - sc.desired_px[2]  # top edge of the goal square, p3 -> p2
    d = sc.initial_px[1] - sc.initial_px[2]
    angle = np.degrees(np.arctan2(d0[0] * d[1] - d0[1] * d[0], d0 @ d))
    assert abs(angle) > 140


@pytest.fixture(scope="module")
def runs() -> dict:
    sc = load_scenario("visibility")
    return {name: run_scenario(sc, name) for name in ("ibvs", "fampc")}


def test_classic_law_leaves_the_bounds_and_fampc_keeps_every_feature_inside(runs) -> None:
    ibvs, fampc = runs["ibvs"], runs["fampc"]
    assert not ibvs.meta["oracle"] and not fampc.meta["oracle"]  # rendered features
    mi, mf = ibvs.metrics(), fampc.metrics()
    assert mi.visibility_violation_px > 5.0 or np.any(ibvs.detection_status != "ok")
    assert not mi.converged
    assert mf.visibility_violation_px == 0.0
    assert np.all(fampc.detection_status == "ok") and np.all(fampc.control_status == "ok")
    assert mf.converged and mf.final_error_px < 1.0


def test_cli_compare_shows_it_in_numbers() -> None:
    args = ["compare", "visibility", "--oracle", "--json"]
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args], capture_output=True, text=True, check=True
    )
    out = json.loads(r.stdout)
    # the classic law fails the task: it leaves the bounds or retreats without converging
    ibvs = out["ibvs"]
    assert ibvs["visibility_violation_px"] > 5.0 or ibvs["final_error_px"] > 5.0
    assert not ibvs["converged"]
    for name in ("fampc", "mpc-l", "mpc-h"):
        assert out[name]["visibility_violation_px"] == 0.0, name
        assert out[name]["converged"], name
