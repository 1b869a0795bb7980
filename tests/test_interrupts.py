"""Ctrl-C and SIGTERM end a run even when they arrive inside a native solver.

OSQP (status "interrupted") and IPOPT through CasADi (a failed solve) both catch Ctrl-C;
without care the loop would fall back and run on.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import osqp
import pytest

from ibvs_sim.control import make_controller
from ibvs_sim.control.interrupts import OSQP_SIGINT, signals_after_solve
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, paper_scenario


def test_osqp_status_value_of_an_interrupted_solve():
    assert osqp.SolverStatus.OSQP_SIGINT.value == OSQP_SIGINT


def test_signal_inside_the_block_is_delivered_after_it():
    seen = []
    old = signal.signal(signal.SIGTERM, lambda s, f: seen.append(s))
    # Python's own Ctrl-C handler, also under a parent that ignores SIGINT (a background job)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with signals_after_solve():
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGINT)
            assert seen == []  # held while the "solver" runs
        assert seen == [signal.SIGTERM]  # the first one, to the handler that was there
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with pytest.raises(KeyboardInterrupt), signals_after_solve():
            os.kill(os.getpid(), signal.SIGINT)
    finally:
        signal.signal(signal.SIGTERM, old)
        signal.signal(signal.SIGINT, old_int)


class _InterruptedAfter:
    """An OSQP solver object whose solves report the SIGINT status from the ``n``-th on."""

    def __init__(self, real, n):
        self._real, self._n = real, n

    def __getattr__(self, name):
        return getattr(self._real, name)

    def solve(self, *args, **kwargs):
        self._n -= 1
        return self._real.solve(*args, **kwargs)

    @property
    def info(self):
        info = self._real.info
        if self._n > 0:
            return info
        return SimpleNamespace(status_val=OSQP_SIGINT, status="interrupted", iter=info.iter)


def test_mpc_raises_when_osqp_caught_ctrl_c(monkeypatch):
    import ibvs_sim.control.condensed_qp as cqp

    real_ext = cqp._osqp_ext
    solvers = []

    def wrapped(solver):
        ext = _InterruptedAfter(real_ext(solver), 2)
        solvers.append(ext)
        return ext

    monkeypatch.setattr(cqp, "_osqp_ext", wrapped)
    cam = paper_scenario("test1")
    ctrl = make_controller("fampc")
    assert solvers, "the MPC's QPs solve through OSQP's solver object"
    assert ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES).status == "ok"
    with pytest.raises(KeyboardInterrupt):
        ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES)


def test_mpc_raises_when_osqp_caught_ctrl_c_through_its_interface(monkeypatch):
    import ibvs_sim.control.condensed_qp as cqp

    monkeypatch.setattr(cqp, "_osqp_ext", lambda solver: None)  # an OSQP without one
    cam = paper_scenario("test1")
    ctrl = make_controller("fampc")
    assert ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES).status == "ok"
    real = osqp.OSQP.solve

    def interrupted(self, *args, **kwargs):
        res = real(self, *args, **kwargs)
        info = SimpleNamespace(status_val=OSQP_SIGINT, status="interrupted", iter=res.info.iter)
        return SimpleNamespace(info=info, x=np.asarray(res.x))

    monkeypatch.setattr(osqp.OSQP, "solve", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ctrl.step(cam.features(), cam.depths(), DESIRED_FEATURES)


def test_ctrl_c_during_nmpc_solves_ends_the_loop():
    """A real SIGINT while IPOPT iterates: CasADi alone turns it into a failed solve."""
    code = textwrap.dedent(
        """
        import os, signal, threading, time
        from ibvs_sim.control import make_controller
        from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, paper_scenario
        cam = paper_scenario("test1")
        c = make_controller("nmpc")
        c.step(cam.features(), cam.depths(), DESIRED_FEATURES)
        threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        t0 = time.monotonic()
        try:
            while time.monotonic() - t0 < 5.0:
                c.step(cam.features(), cam.depths(), DESIRED_FEATURES)
        except KeyboardInterrupt:
            print("interrupted", round(time.monotonic() - t0, 2))
        else:
            print("ran on")
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    words = out.stdout.split()
    assert words[:1] == ["interrupted"], out.stdout + out.stderr
    assert float(words[1]) < 2.0  # at most one solve after the signal
