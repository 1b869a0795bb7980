"""The controllers' public solver-fault hook: on, the step takes the safe fallback; off, it
solves again. The fallback is checked against the deceleration rule computed here."""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.control import ControllerConfig, make_controller
from ibvs_sim.control.output import INJECTED_FAILURE
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.experiment.faults import Fault, inject_faults
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, paper_scenario
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario

CFG = ControllerConfig()


@pytest.mark.parametrize("name", ["mpc-l", "fampc", "nmpc"])
def test_hook_forces_the_fallback_while_on(name: str) -> None:
    ctrl = make_controller(name, CFG, PAPER_INTRINSICS)
    cam = paper_scenario("test1", side_m=0.065)
    ctrl.reset()
    on = {"v": False}
    ctrl.set_solver_fault(lambda: on["v"])
    for _ in range(5):  # moving: a nonzero previous command
        out = ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES)
        assert out.status in ("ok", "soft")
        cam.step(out.twist, CFG.Ts)
    on["v"] = True
    u = ctrl.u_prev
    assert np.abs(u).max() > 0.05
    du = CFG.du_max
    for _ in range(3):
        out = ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES)
        assert out.status == "fallback" and out.solver_status == INJECTED_FAILURE
        expected = u - np.clip(u, -du, du)  # toward zero by at most the change bound
        np.testing.assert_allclose(out.twist, expected, atol=1e-12)
        assert np.isfinite(out.predicted).all()  # the fallback's own prediction
        u = expected
        cam.step(out.twist, CFG.Ts)
    on["v"] = False
    out = ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES)
    assert out.status in ("ok", "soft") and out.solver_status != INJECTED_FAILURE
    ctrl.set_solver_fault(None)


def test_hook_is_refused_by_a_controller_that_solves_nothing() -> None:
    ibvs = make_controller("ibvs", CFG, PAPER_INTRINSICS)
    assert not ibvs.solves_online
    with pytest.raises(ConfigError, match="solves no QP or NLP"):
        ibvs.set_solver_fault(lambda: True)
    ibvs.set_solver_fault(None)  # removing nothing is fine


def test_qp_failure_fault_drives_nmpc_through_the_hook() -> None:
    f = Fault("qp_failure", 0.4, 0.6)
    with ServoLoop(load_scenario("test2"), "nmpc", oracle=True, seed=1) as loop:
        inject_faults(loop, [f])
        outs = []
        tr = loop.run(1.2, on_step=lambda lp, k: outs.append(lp.last_output))
    during = [o for o, t in zip(outs, tr.t, strict=True) if 0.4 <= t < 0.6 - 1e-9]
    after = [o for o, t in zip(outs, tr.t, strict=True) if t >= 0.6]
    assert len(during) == 5
    assert all(o.status == "fallback" and o.solver_status == INJECTED_FAILURE for o in during)
    assert all(o.status != "fallback" for o in after)
    assert [e["event"] for e in tr.meta["faults"]] == ["start", "end"]
