"""``ibvs-sim bench``: the statistics agree with the per-solve records; every solve is valid.

Oracles: the per-solve times and commands saved by the same run (statistics recomputed
with numpy), the speed and velocity-change bounds of the configuration, and a probe
controller that records what it was given.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.bench.controllers import RecordedStates, solve_sequence, time_stats
from ibvs_sim.control import ControllerConfig, ControlOutput, make_controller
from ibvs_sim.control.base import Controller
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.experiment.freeflyer import DESIRED_FEATURES, paper_scenario, simulate


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict, Path]:
    d = tmp_path_factory.mktemp("bench")
    npz, plots = d / "bench.npz", d / "plots"
    args = ["bench", "--n", "40", "--duration", "1.0", "--json", "--save", str(npz)]
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args, "--plots", str(plots)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(r.stdout), dict(np.load(npz)), plots


def test_json_statistics_agree_with_the_recorded_solve_times(bench_run) -> None:
    summary, rec, _ = bench_run
    assert summary["n"] == 40 and summary["states"] == 25  # 1 s at 25 Hz: cycled
    assert np.array_equal(rec["index"], np.arange(40) % 25)
    for name in ("fampc", "nmpc"):
        ms = rec[f"{name}_times_ms"]
        assert ms.shape == (40,) and np.all(ms > 0)
        s = summary[name]
        assert s["mean_ms"] == pytest.approx(ms.mean(), rel=1e-12)
        assert s["median_ms"] == pytest.approx(np.median(ms), rel=1e-12)
        assert s["max_ms"] == pytest.approx(ms.max(), rel=1e-12)
        assert s["median_ms"] <= s["p99_ms"] <= s["max_ms"]
        assert np.sum(ms >= s["p99_ms"]) <= 1  # 99th percentile of 40 values
    f, m = summary["fampc"]["mean_ms"], summary["nmpc"]["mean_ms"]
    assert summary["ratio_mean"] == pytest.approx(m / f, rel=1e-12)


def test_every_timed_solve_is_ok_and_bounded(bench_run) -> None:
    summary, rec, _ = bench_run
    cfg = ControllerConfig()
    up = rec["u_prev"]
    for name in ("fampc", "nmpc"):
        assert np.all(rec[f"{name}_statuses"] == "ok") and summary[name]["ok"] == 40
        u = rec[f"{name}_twists"]
        assert np.all(np.abs(u) <= cfg.twist_max + 1e-12)
        assert np.all(np.abs(u - up) <= cfg.du_max + 1e-12)
    d = (np.abs(rec["fampc_twists"] - rec["nmpc_twists"]) / cfg.du_max).max(axis=1)
    assert summary["agreement"]["median_du_diff"] == pytest.approx(np.median(d), rel=1e-9)
    assert summary["agreement"]["max_du_diff"] <= 2.0 + 1e-9
    assert np.all(rec["cost_excess"] > -1e-6)  # NMPC's command is the best in its cost


def test_plots_are_written(bench_run) -> None:
    _, _, plots = bench_run
    for name in ("solve_times.png", "solve_time_hist.png"):
        p = plots / name
        assert p.is_file() and p.stat().st_size > 5000


class _Probe(Controller):
    """Returns u_prev unchanged and records the previous command it was given."""

    name = "probe"

    def __init__(self) -> None:
        super().__init__(ControllerConfig(), PAPER_INTRINSICS)
        self.seen: list[np.ndarray] = []
        self.resets = 0

    def reset(self, u_prev=None) -> None:
        self._u_prev = self._initial_command(u_prev)
        self.resets += 1

    def step(self, features, depths, desired) -> ControlOutput:
        self.seen.append(self._u_prev.copy())
        return ControlOutput(twist=self._u_prev.copy(), status="ok")


def test_each_solve_gets_the_recorded_previous_command_and_cycles() -> None:
    run = simulate(
        make_controller("fampc"), paper_scenario("test2"), DESIRED_FEATURES, duration_s=0.4
    )
    u_prev = np.vstack([np.zeros((1, 6)), run.twists[:-1]])
    states = RecordedStates(
        features=run.features[:-1],
        depths=run.depths[:-1],
        u_prev=u_prev,
        desired=DESIRED_FEATURES,
        scenario="test2",
        oracle=True,
    )
    a, b = _Probe(), _Probe()
    res = solve_sequence(states, 25, {"fampc": a, "nmpc": b})
    expect = u_prev[np.arange(25) % 10]
    assert np.array_equal(np.array(a.seen), expect) and np.array_equal(np.array(b.seen), expect)
    assert a.resets == b.resets == 3  # at solves 0, 10 and 20
    assert np.array_equal(res.twists["fampc"], expect)


def test_time_stats() -> None:
    s = time_stats(np.arange(1.0, 101.0))
    assert s == {
        "mean_ms": 50.5,
        "median_ms": 50.5,
        "p99_ms": pytest.approx(99.01),
        "max_ms": 100.0,
    }
