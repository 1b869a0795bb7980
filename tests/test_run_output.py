"""What ``ibvs-sim run`` prints: a table with units, the settling time, rounded numbers, a
legend; and a warning when the run is shorter than a metric's window."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.cli import main
from ibvs_sim.experiment.metrics import MetricSettings, cut_windows
from ibvs_sim.experiment.summary import JOINTS_KEY, RUN_KEYS, WINDOWS_CUT_KEY
from ibvs_sim.studies.episode import RUN_LEGEND


@pytest.mark.parametrize(
    ("sim_time", "rt", "cut"),
    [
        (12.0, 2.0, {}),
        (10.0, 5.0, {}),  # both windows end exactly with the run
        (9.96, 2.0, {"itae": 10.0}),
        (4.0, 0.72, {"itae": 10.0, "mse": 5.72}),
        (11.0, 6.5, {"mse": 11.5}),
        (8.0, math.nan, {"itae": 10.0}),  # no RT: MSE is undefined, not cut
    ],
)
def test_cut_windows_by_the_definitions(sim_time: float, rt: float, cut: dict) -> None:
    got = cut_windows(sim_time, rt)
    assert list(got) == list(cut)
    for k, end in cut.items():
        assert got[k] == pytest.approx(end)
    s = MetricSettings(itae_window_s=3.0, mse_window_s=1.0)
    assert cut_windows(4.0, 2.0, s) == {}


def _settle_from_npz(path: Path) -> float:
    """First time after which the mean exact corner error stays below 1 px."""
    d = np.load(path)
    e = np.linalg.norm(d["features_true"] - d["desired"][None], axis=-1).mean(-1)
    above = np.flatnonzero(~(e < 1.0))
    return float(d["t"][0 if above.size == 0 else above[-1] + 1] - d["t"][0])


def test_the_table_has_units_rounded_values_the_settling_time_and_a_legend(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    npz = tmp_path / "run.npz"
    argv = ["run", "test2", "--oracle", "--duration", "10", "--save", str(npz)]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert err == ""  # 10 s covers every window
    assert not re.search(r"\d\.\d{4,}", out), out  # no long floats
    assert "None" not in out and "nan" not in out
    rows = {re.split(r"\s{2,}", ln.strip())[0]: ln for ln in lines}
    label = "settling time (< 1 px)"
    value, unit, paper = rows[label][len(label) :].split()
    assert unit == "s" and paper == "-"
    assert float(value) == pytest.approx(_settle_from_npz(npz), abs=0.005)
    for label, unit in (
        ("response time RT", "s"),
        ("ITAE (first 10 s)", "px s^2"),
        ("MSE (5 s after RT)", "px^2"),
        ("final error", "px"),
        ("largest linear speed", "m/s"),
        ("largest angular accel.", "rad/s^2"),
    ):
        assert f"  {unit} " in rows[label] + " ", (label, rows[label])
    assert "2.230" in rows["response time RT"]  # the paper's test2 FAMPC value beside it
    assert "<= 0.30" in rows["largest linear speed"]  # the bound beside the speed
    assert lines[-2] == RUN_LEGEND and lines[-1] == f"trajectory: {npz}"


def test_a_short_run_warns_which_window_it_cuts(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "test2", "--oracle", "--duration", "3", "--json"]) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)
    assert tuple(summary) == (*RUN_KEYS, WINDOWS_CUT_KEY, JOINTS_KEY)
    assert summary[WINDOWS_CUT_KEY] == ["itae", "mse"]
    warnings = err.strip().splitlines()
    assert len(warnings) == 2 and all(w.startswith("ibvs-sim: warning: ") for w in warnings)
    assert "ITAE's window is the first 10 s" in warnings[0] and "--duration 10" in warnings[0]
    rt = summary["rt_s"]
    assert f"RT = {rt:.2f} s" in warnings[1]
    assert f"--duration {math.ceil(rt + 5)}" in warnings[1]


def test_a_full_run_warns_of_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "test2", "--oracle", "--duration", "10", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)[WINDOWS_CUT_KEY] == [] and err == ""


def test_compare_warns_once_per_metric_naming_the_controllers(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["compare", "test2", "--oracle", "--duration", "2", "--controllers", "ibvs", "mpc-l"]
    assert main(argv) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert "ITAE" in err[0] and "(ibvs, mpc-l)" in err[0]
