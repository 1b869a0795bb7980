"""The generality suite: its tasks are real squares inside the bounds; the table's pass rule.

Oracles: hand-computed rows for the pass rule; PnP on the task pixels (a real square seen
from some pose reprojects exactly); the trajectory's own measured twist for the ratios.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.core.pose import pose_from_features
from ibvs_sim.core.tag_geometry import corners_in_tag
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.studies.suite import (
    ACCEL_TOLERANCE,
    SPEED_TOLERANCE,
    SUITE_LEGEND,
    builtin_suite_dir,
    error_row,
    format_suite_table,
    row_from_metrics,
    suite_files,
    task_row,
)

ROOT = Path(__file__).resolve().parents[1]
BOUNDS = (0.3, 0.3, 0.6, 0.6)


def _row(**kw):
    base = dict(
        task="t",
        controller="fampc",
        final_error_px=0.5,
        settle_s=2.0,
        violation_px=0.0,
        speeds=(0.3, 0.3),
        accels=(0.6, 0.6),
        bounds=BOUNDS,
        stall=None,
    )
    return row_from_metrics(**{**base, **kw})


@pytest.mark.parametrize(
    ("change", "passed"),
    [
        ({}, True),  # exactly at the bounds
        ({"final_error_px": 1.0}, False),  # converged means < 1 px
        ({"final_error_px": float("nan")}, False),
        ({"violation_px": 0.1}, False),
        ({"speeds": (0.306, 0.3)}, True),  # 1.02 x 0.3
        ({"speeds": (0.3, 0.307)}, False),  # 1.023
        ({"accels": (0.69, 0.6)}, True),  # 1.15 x 0.6
        ({"accels": (0.6, 0.70)}, False),  # 1.167
        ({"stall": True}, True),  # stalling alone is reported, the rule does not use it
    ],
)
def test_pass_rule_on_hand_computed_rows(change, passed) -> None:
    r = _row(**change)
    assert r["passed"] is passed
    assert SPEED_TOLERANCE == 1.02 and ACCEL_TOLERANCE == 1.15


def test_a_task_that_cannot_run_is_a_failed_row_with_its_reason() -> None:
    r = error_row("far", "fampc", "the camera pose at [1, 0, 0] m is out of the UR3's reach")
    assert not r["passed"] and not r["converged"] and "reach" in r["error"]
    lines = format_suite_table([r, _row()]).splitlines()
    assert "not run: the camera pose" in lines[2] and lines[-1] == "1 of 2 runs pass"


def test_ratios_are_per_kind_of_bound() -> None:
    r = _row(speeds=(0.15, 0.6), accels=(1.2, 0.3), bounds=(0.3, 0.2, 0.6, 0.6))
    assert r["speed_ratio_linear"] == pytest.approx(0.5)
    assert r["speed_ratio_angular"] == pytest.approx(3.0)
    assert r["accel_ratio_linear"] == pytest.approx(2.0)
    assert r["accel_ratio_angular"] == pytest.approx(0.5)


def test_table_prints_one_line_per_run_and_the_pass_count() -> None:
    rows = [_row(task="a"), _row(task="b", violation_px=3.0), _row(task="c", stall=False)]
    text = format_suite_table(rows).splitlines()
    assert text[-1] == "2 of 3 runs pass"
    assert len(text) == 2 + 3 + 2
    assert text[2].split()[-2] == "-" and text[4].split()[-2] == "no"
    assert text[3].split()[-1] == "no"


def test_every_column_is_explained_in_the_legend_under_the_table() -> None:
    text = format_suite_table([_row(task="a")]).splitlines()
    assert text[-2] == SUITE_LEGEND
    head = text[0]
    for col in ("conv", "settle s", "viol px", "v/max", "w/max", "a/max", "al/max", "stall"):
        assert f" {col} " in f" {head} ", col
        assert f"{col}:" in SUITE_LEGEND or f"{col}," in SUITE_LEGEND, col
    assert f"{SPEED_TOLERANCE:g}" in SUITE_LEGEND and f"{ACCEL_TOLERANCE:g}" in SUITE_LEGEND


def test_suite_has_the_tasks_and_every_task_is_a_square_inside_the_bounds() -> None:
    files = suite_files()
    names = {f.stem for f in files}
    assert len(names) >= 19 and {"test1", "test2", "visibility"} <= names
    for name in ("test1", "test2", "visibility"):
        a, b = load_scenario(name), load_scenario(builtin_suite_dir() / f"{name}.toml")
        assert np.array_equal(a.initial_px, b.initial_px), name
        assert np.array_equal(a.desired_px, b.desired_px), name
    paper = [load_scenario(n) for n in ("test1", "test2", "visibility")]
    for f in files:
        sc = load_scenario(f)
        c, K = sc.controller, sc.intrinsics
        # tasks on a built-in scenario's features (the paper's, to 1 px)
        on_paper = any(np.array_equal(sc.initial_px, p.initial_px) for p in paper)
        obj = corners_in_tag(sc.target.side_m)
        for px in (sc.initial_px, sc.desired_px):
            assert np.all((px[:, 0] >= c.u_min_px) & (px[:, 0] <= c.u_max_px)), f.stem
            assert np.all((px[:, 1] >= c.v_min_px) & (px[:, 1] <= c.v_max_px)), f.stem
            T_cam_tag = pose_from_features(px, obj, K)
            reproj = K.project((T_cam_tag[:3, :3] @ obj.T).T + T_cam_tag[:3, 3])
            # generated tasks are written to 0.01 px, the paper's to 1 px
            tol = 1.5 if on_paper else 0.02
            assert np.abs(reproj - px).max() < tol, f.stem


def test_generated_task_files_are_up_to_date() -> None:
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "make_suite_task.py"),
            "--check",
            "--out",
            str(builtin_suite_dir()),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr


def test_a_suite_row_matches_the_trajectory() -> None:
    path = builtin_suite_dir() / "rot_p090.toml"
    sc = load_scenario(path)
    tr = run_scenario(sc, "fampc", oracle=True, duration_s=6.0)
    row = task_row(tr, sc, "rot_p090")
    tw = tr.twist_measured
    acc = np.diff(tw, axis=0) / np.diff(tr.t)[:, None]
    c = sc.controller
    assert row["speed_ratio_linear"] == pytest.approx(np.abs(tw[:, :3]).max() / c.v_max)
    assert row["speed_ratio_angular"] == pytest.approx(np.abs(tw[:, 3:]).max() / c.w_max)
    assert row["accel_ratio_linear"] == pytest.approx(np.abs(acc[:, :3]).max() / c.a_lin_max)
    assert row["accel_ratio_angular"] == pytest.approx(np.abs(acc[:, 3:]).max() / c.a_ang_max)
    e = np.linalg.norm(tr.features_true - tr.desired, axis=2).mean(axis=1)
    assert row["converged"] == (e[tr.t >= tr.t[-1] - 0.5].mean() < 1.0)


def test_cli_suite_on_a_subset(tmp_path) -> None:
    args = [
        "suite",
        "--tasks",
        "test2",
        "rot_m090",
        "--controllers",
        "fampc",
        "mpc-h",
        "--oracle",
        "--json",
        "--workers",
        "2",
    ]
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *args], capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["runs"] == 4 and len(out["rows"]) == 4
    assert [(x["task"], x["controller"]) for x in out["rows"]] == [
        ("test2", "fampc"),
        ("test2", "mpc-h"),
        ("rot_m090", "fampc"),
        ("rot_m090", "mpc-h"),
    ]
    assert out["passed"] == sum(x["passed"] for x in out["rows"])
    # test2 is the paper's small start: every MPC passes it
    assert all(x["passed"] for x in out["rows"] if x["task"] == "test2")
    text = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "suite", "--tasks", "nope"],
        capture_output=True,
        text=True,
    )
    assert text.returncode == 2 and "unknown suite task" in text.stderr
    assert len(text.stderr.strip().splitlines()) == 1


def test_a_suite_off_a_terminal_reports_its_progress_in_lines(capsys) -> None:
    from ibvs_sim.cli import main

    argv = ["suite", "--oracle", "--tasks", "rot_p045", "scale_160", "--controllers", "ibvs"]
    assert main([*argv, "--duration", "0.08", "--json"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [ln.split(", ")[0] for ln in err if ln.startswith("suite: ")] == [
        "suite: 1/2 runs (50 %)",
        "suite: 2/2 runs (100 %)",
    ]


def test_a_moving_task_whose_window_the_duration_cuts_is_refused_before_any_run(
    monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """A moving task is judged on its tracking window: a --duration that ends before the
    target starts to move is refused in one line naming the task, before the suite runs
    (it used to fail after the runs, losing every row)."""
    import ibvs_sim.studies.suite as suite_mod
    from ibvs_sim.cli import main

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("the suite ran before the window was checked")

    monkeypatch.setattr(suite_mod, "run_jobs", forbidden)
    argv = ["suite", "--tasks", "rot_p045", "move_turn_only", "--oracle", "--duration", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: move_turn_only: "), err
    assert err[0].endswith("--duration over 3.04 s")  # the suite has no --start
