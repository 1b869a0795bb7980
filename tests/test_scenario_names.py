"""Every shipped scenario runs by name, suite tasks included; ``ibvs-sim scenarios`` lists
names, descriptions and files, and ``--show`` prints a file to copy."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from ibvs_sim.cli import main
from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.experiment.scenario import (
    builtin_scenarios,
    load_scenario,
    loads_scenario,
    resolve_scenario_path,
    suite_scenarios,
)
from ibvs_sim.studies.suite import suite_files
from ibvs_sim.sweep.spec import builtin_sweeps, loads_sweep_spec

ROOT = Path(__file__).resolve().parents[1]


def _listing(capsys: pytest.CaptureFixture[str]) -> list[dict[str, str]]:
    assert main(["scenarios", "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_listing_names_every_shipped_file_once(capsys: pytest.CaptureFixture[str]) -> None:
    listing = _listing(capsys)
    files = sorted(Path(e["file"]).resolve() for e in listing)
    shipped = sorted(
        p.resolve()
        for folder in ("scenarios", "scenarios/suite", "scenarios/sweeps")
        for p in (ROOT / folder).glob("*.toml")
    )
    assert files == shipped
    names = [e["name"] for e in listing]
    assert len(set(names)) == len(names)
    for e in listing:
        raw = tomllib.loads(Path(e["file"]).read_text())
        assert e["description"] == raw.get("description", "") and e["description"]
    groups = {e["name"]: e["group"] for e in listing}
    assert groups["test1"] == "scenario" and groups["rot_p045"] == "suite"
    assert groups["suite/test1"] == "suite" and groups["alpha_noise"] == "sweep"


def test_every_listed_name_resolves_to_its_file(capsys: pytest.CaptureFixture[str]) -> None:
    from ibvs_sim.sweep.spec import resolve_sweep_path

    for e in _listing(capsys):
        resolve = resolve_sweep_path if e["group"] == "sweep" else resolve_scenario_path
        assert Path(resolve(e["name"])) == Path(e["file"]), e["name"]


def test_a_name_two_folders_define_is_the_scenarios_and_the_suites_is_qualified() -> None:
    clashing = set(builtin_scenarios()) & set(suite_scenarios())
    assert clashing == {"test1", "test2", "visibility"}
    for name in clashing:
        assert resolve_scenario_path(name) == builtin_scenarios()[name]
        assert resolve_scenario_path(f"suite/{name}") == suite_scenarios()[name]
        assert builtin_scenarios()[name].read_text() != suite_scenarios()[name].read_text()


@pytest.mark.parametrize("task", [p.stem for p in suite_files()])
def test_every_suite_task_runs_by_name(task: str, capsys: pytest.CaptureFixture[str]) -> None:
    name = f"suite/{task}" if task in builtin_scenarios() else task
    assert main(["run", name, "--oracle", "--duration", "0.08", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == load_scenario(suite_scenarios()[task]).name
    assert out["sim_time_s"] == pytest.approx(0.08)


def test_a_sweep_spec_takes_a_suite_task_by_name() -> None:
    spec = loads_sweep_spec(
        'scenarios = ["rot_p045", "suite/test2"]\ncontrollers = ["ibvs"]\nposes = 1\n'
    )
    assert [s.path for s in spec.scenarios] == [
        str(suite_scenarios()["rot_p045"]),
        str(suite_scenarios()["test2"]),
    ]


@pytest.mark.parametrize("name", ["test1", "rot_p045", "suite/visibility", "alpha_noise"])
def test_show_prints_the_file_as_it_is(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios", "--show", name]) == 0
    text = capsys.readouterr().out
    path = builtin_sweeps().get(name) or resolve_scenario_path(name)
    assert text == Path(path).read_text()
    if name != "alpha_noise":  # a copy loads as the scenario it came from
        assert loads_scenario(text, where="mine.toml").name == load_scenario(name).name


def test_an_unknown_name_is_one_line_with_a_suggestion(
    capsys: pytest.CaptureFixture[str],
) -> None:
    for argv in (["scenarios", "--show", "rot_p04"], ["run", "rot_p04", "--oracle"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "unknown scenario 'rot_p04' (did you mean rot_p045" in err[0]
        assert "'ibvs-sim scenarios' lists them" in err[0]
    with pytest.raises(ScenarioError, match="unknown scenario"):
        resolve_scenario_path("no_such_thing")


def test_the_text_listing_shows_names_files_and_descriptions(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for line in out.splitlines():
        if line.startswith("  rot_p045 "):
            assert "rot_p045.toml" in line and "45 deg about the optical axis" in line
            break
    else:
        raise AssertionError(out)
    assert f"files in {ROOT / 'scenarios' / 'suite'}" in out
