"""Scenario files: the built-ins load; bad files fail with one clear message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.experiment.scenario import builtin_scenarios, load_scenario, loads_scenario

GOOD = """
name = "t"
duration_s = 2.0
[features]
initial_px = [[210, 370], [194, 292], [141, 313], [152, 387]]
desired_px = [[380, 300], [380, 180], [260, 180], [260, 300]]
[controller]
Np = 10
Nc = 1
"""


def test_builtin_scenarios_share_one_controller_setting() -> None:
    names = builtin_scenarios()
    assert {"test1", "test2"} <= set(names)
    t1, t2 = load_scenario("test1"), load_scenario("test2")
    assert t1.controller == t2.controller
    assert t1.ik == t2.ik and t1.sensor == t2.sensor
    assert t1.desired_px.tolist() == [[380, 300], [380, 180], [260, 180], [260, 300]]
    assert t1.initial_px.tolist() == [[210, 370], [194, 292], [141, 313], [152, 387]]
    assert t2.initial_px.tolist() == [[316, 338], [303, 220], [185, 236], [198, 352]]


def test_a_scenario_is_found_by_name_or_by_path(tmp_path: Path) -> None:
    p = tmp_path / "mine.toml"
    p.write_text(GOOD)
    assert load_scenario(p).name == "t"
    assert load_scenario(str(p)).duration_s == 2.0


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (("duration_s = 2.0", "duration_s = 2.0\ncolour = 3"), ["colour", "allowed"]),
        (("Np = 10", "Np = 10\nNq = 3"), ["controller.Nq", "allowed"]),
        (("Np = 10", 'Np = "ten"'), ["controller.Np", "integer"]),
        (("Nc = 1", "Nc = 12"), ["Nc", "Np"]),
        (("duration_s = 2.0", "duration_s = -1.0"), ["duration_s", "> 0"]),
        (("duration_s = 2.0", "duration_s = nan"), ["duration_s", "finite"]),
        (("[380, 300], [380, 180]", "[700, 300], [380, 180]"), ["desired_px[0]", "inside"]),
        (("[controller]", "[target]\nside_m = -0.1\n[controller]"), ["side_m", "> 0"]),
        (
            ("[controller]", "[sensor]\nsource = 'camera'\n[controller]"),
            ["sensor.source", "oracle"],
        ),
        (("[controller]", "[controller]\nu_min_px = 700.0"), ["u_min_px"]),
        (("Np = 10", "Np = 10\nTs = 0.0"), ["Ts", "> 0"]),
        (("[features]", "[features\n"), ["invalid TOML"]),
    ],
)
def test_bad_scenarios_name_the_file_key_value_and_rule(
    tmp_path: Path, edit: tuple[str, str], words: list[str]
) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(GOOD.replace(*edit, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(p) in msg
    for w in words:
        assert w in msg, msg


def test_missing_file_and_unknown_name() -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("/nonexistent/x.toml")
    with pytest.raises(ScenarioError, match="test1"):
        load_scenario("no_such_scenario")


def test_parsing_text_directly() -> None:
    s = loads_scenario(GOOD)
    assert s.controller.Np == 10 and s.name == "t"


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "no_such_scenario"],
        ["run", "--controller", "pid"],
        ["run", "--duration", "-3"],
        ["run", "--seed", "x"],
        ["frobnicate"],
    ],
)
def test_cli_errors_are_one_line_with_exit_status_2(argv: list[str], tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", *argv], capture_output=True, text=True, cwd=tmp_path
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ibvs-sim: error:"), r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (GOOD.replace("Nc = 1", "Nc = 11"), ["bad.toml", "Nc", "Np"]),
        (GOOD.replace("[features]", "[features"), ["bad.toml", "invalid TOML"]),
        (
            GOOD.replace("duration_s = 2.0", "duration_s = 'long'"),
            ["bad.toml", "duration_s", "number"],
        ),
        (b"\xff\xfe\x00bad", ["bad.toml", "cannot read"]),
    ],
)
def test_cli_reports_a_bad_scenario_file_in_one_line(
    tmp_path: Path, content: str | bytes, words: list[str]
) -> None:
    p = tmp_path / "bad.toml"
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    r = subprocess.run(
        [sys.executable, "-m", "ibvs_sim.cli", "run", str(p), "--oracle"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]
