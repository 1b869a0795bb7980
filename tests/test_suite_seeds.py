"""``suite --seeds N``: one row per seed, statistics per task and controller, paired tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats as sps

from ibvs_sim.cli import main
from ibvs_sim.studies.suite import SEEDED_SUITE_METRICS


def test_suite_seeds_json(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["suite", "--oracle", "--tasks", "test1", "near_top", "--controllers", "fampc",
            "mpc-l", "--seeds", "3", "--duration", "0.4", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["seeds"] == 3 and out["runs"] == 12 and out["reference"] == "fampc"
    # each task's own seed (0 in the shipped files) and the next two, for every controller
    seeds = {(r["task"], r["controller"]): [] for r in out["rows"]}
    for r in out["rows"]:
        seeds[(r["task"], r["controller"])].append(r["seed"])
    assert all(sorted(v) == [0, 1, 2] for v in seeds.values()) and len(seeds) == 4
    assert len(out["stats"]) == 4
    for s in out["stats"]:
        for m in SEEDED_SUITE_METRICS:
            assert f"{m}_mean" in s and f"{m}_ci95" in s
        fe = [r["final_error_px"] for r in out["rows"]
              if (r["task"], r["controller"]) == (s["task"], s["controller"])]  # fmt: skip
        assert s["final_error_px_mean"] == pytest.approx(np.mean(fe))
    assert set(out["paired"]) == {"test1", "near_top"}
    pr = out["paired"]["test1"]["mpc-l"]

    def fe(c: str) -> list[float]:
        rows = [r for r in out["rows"] if r["task"] == "test1" and r["controller"] == c]
        return [r["final_error_px"] for r in sorted(rows, key=lambda r: r["seed"])]

    assert pr["final_error_px"]["mean_diff"] == pytest.approx(np.mean(np.subtract(fe("mpc-l"),
                                                                      fe("fampc"))))  # fmt: skip
    assert pr["final_error_px"]["p_ttest"] == pytest.approx(
        sps.ttest_rel(fe("mpc-l"), fe("fampc")).pvalue
    )


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--seeds", "2", "--plots", "figs"], "not with --seeds"),
        (["--seeds", "2", "--reference", "mpc-h"], "not among the controllers"),
        (["--seeds", "-1"], "--seeds"),
    ],
)
def test_suite_seeds_bad_input_is_one_line(
    extra: list[str], needle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    import ibvs_sim.studies.suite

    def forbidden(*a: object, **k: object) -> None:
        raise AssertionError("work started")

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(ibvs_sim.studies.suite, "run_suite", forbidden)
    try:
        code = main(["suite", "--oracle", "--controllers", "fampc", "mpc-l", *extra])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: ") and needle in err[0], err


def test_ctrl_c_drops_the_queued_suite_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """An interrupt while waiting for a run cancels the queued ones instead of running them."""
    import ibvs_sim.studies.suite as suite
    import ibvs_sim.utils.process_pool as pool

    calls: list[tuple[bool, bool]] = []

    class Interrupted:
        def result(self) -> None:
            raise KeyboardInterrupt

    class Pool:
        def __init__(self, max_workers: int) -> None:
            self.n = 0

        def submit(self, fn: object, *args: object) -> Interrupted:
            self.n += 1
            return Interrupted()

        def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
            calls.append((wait, cancel_futures))

    monkeypatch.setattr(pool, "ProcessPoolExecutor", Pool)
    files = suite.suite_files()[:2]
    with pytest.raises(KeyboardInterrupt):
        suite.run_suite(files, ["fampc", "mpc-l"], oracle=True, workers=2)
    assert calls == [(False, True)]


def test_suite_seeds_without_fampc_pair_with_the_first_controller(capsys: Any) -> None:
    argv = ["suite", "--oracle", "--tasks", "test2", "--controllers", "mpc-h", "ibvs"]
    assert main([*argv, "--seeds", "2", "--duration", "0.4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["paired"]["test2"]) == {"ibvs"}
    assert {pr["reference"] for pr in out["paired"]["test2"].values()} == {"mpc-h"}
