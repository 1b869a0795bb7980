"""``ibvs-sim bench loop``: the loop's per-stage timing (no timing assertions: the numbers
are measured, only their bookkeeping is checked)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ibvs_sim.bench.loop import run_loop_bench
from ibvs_sim.cli.main import main
from ibvs_sim.experiment.runner import ServoLoop
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.utils.loop_timer import STAGES, LoopTimer


def test_a_timed_run_is_the_same_run() -> None:
    """Attaching the timer changes no number of the trajectory, and it times each period
    once with every stage."""
    sc = load_scenario("test1")
    with ServoLoop(sc, "fampc", oracle=True) as loop:
        plain = loop.run(0.6)
        timer = LoopTimer()
        loop.timer = timer
        timed = loop.run(0.6)
    for f in dataclasses.fields(plain):
        a, b = getattr(plain, f.name), getattr(timed, f.name)
        if isinstance(a, np.ndarray) and f.name != "solve_time_s":
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name
    table = timer.table()
    assert table.shape == (15, len(STAGES))
    assert np.all(table > 0.0)  # every stage ran in every period


def test_bench_counts_the_runs_after_the_warm_up() -> None:
    res = run_loop_bench(load_scenario("test1"), "mpc-l", duration_s=0.4, repeat=3)
    s = res.summary()
    assert (s["runs"], s["periods"], s["controller"]) == (2, 20, "mpc-l")
    assert set(s["stages"]) == set(STAGES)
    assert res.floor.shape == (10,) and np.all(res.floor > 0.0)
    for st in (*s["stages"].values(), s["total"], s["floor"]):
        assert st["median_ms"] <= st["p90_ms"] <= st["p99_ms"]


def test_cli_bench_loop_json(capsys) -> None:
    assert main(["bench", "loop", "test2", "--duration", "0.2", "--repeat", "1", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["scenario"], s["periods"], s["runs"]) == ("test2", 5, 1)


def test_cli_bench_refuses_two_scenarios(capsys) -> None:
    assert main(["bench", "test1", "test2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bench loop SCENARIO" in err[0]


def test_both_benches_run_on_the_named_arm(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """``--robot`` times the loop and the controllers on that arm: the recorded problems
    carry the Panda's seven-joint states, and both reports name the arm."""
    import ibvs_sim.bench.controllers as bench

    recorded = []
    record = bench.record_states

    def keep(*args: object, **kwargs: object) -> bench.RecordedStates:
        recorded.append(record(*args, **kwargs))
        return recorded[-1]

    monkeypatch.setattr(bench, "record_states", keep)
    argv = ["bench", "test2", "--robot", "panda", "--duration", "0.2", "--n", "10", "--json"]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["robot"] == "panda" and s["fampc"]["ok"] == 10
    (states,) = recorded
    assert states.robot == "panda" and states.arms is not None
    assert {a.n_joints for a in states.arms} == {7}
    argv = ["bench", "loop", "test2", "--robot", "ur5e", "--duration", "0.2", "--repeat", "1"]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robot"] == "ur5e"
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith("test2 on the ur5e, fampc")
