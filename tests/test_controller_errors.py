"""What a user sees when an own controller goes wrong, and the template that gets it right.

Every failure of an outside controller (an exception in its constructor, ``reset`` or
``step``; a result that is not a command) ends the command with one line naming the
controller and what happened, exit status 2; ``--traceback`` shows the user's own frames.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ibvs_sim.cli import main
from ibvs_sim.control import STATUSES, ClassicIBVS, ControlOutput
from ibvs_sim.core.errors import ConfigError, ControllerError
from ibvs_sim.experiment.runner import ServoLoop, run_scenario
from ibvs_sim.experiment.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
TEMPLATE = EXAMPLES / "controller_template.py"

#: Controllers that fail in the ways a newcomer's first controller does.
FAULTY = """
import numpy as np
from ibvs_sim.control import ControlOutput


class Good:
    name = "good"

    def __init__(self, config, intrinsics):
        self.k = 0

    def reset(self):
        self.k = 0

    def step(self, features, depths, desired):
        self.k += 1
        return ControlOutput(twist=np.zeros(6))


class Divides(Good):
    def step(self, features, depths, desired):
        self.k += 1
        if self.k == 3:
            return self.k / 0  # the user's bug
        return super().step(features, depths, desired)


class BadReset(Good):
    def reset(self):
        raise KeyError("gains")


class Array(Good):
    def step(self, features, depths, desired):
        return np.zeros(6)


class ThreeNumbers(Good):
    def step(self, features, depths, desired):
        return ControlOutput(twist=np.zeros(3))


class NotFinite(Good):
    def step(self, features, depths, desired):
        return ControlOutput(twist=np.full(6, np.nan))


class Fine(Good):
    def step(self, features, depths, desired):
        return ControlOutput(twist=np.zeros(6), status="fine")


class Multiline(Good):
    def step(self, features, depths, desired):
        raise ValueError("first line\\nsecond line")
"""

RUN = ["run", "test1", "--oracle", "--duration", "0.4"]


@pytest.fixture
def faulty(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "faulty.py").write_text(FAULTY)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("faulty", None)
    monkeypatch.delenv("IBVS_SIM_TRACEBACK", raising=False)
    return tmp_path


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> list[str]:
    """Run the CLI, which must exit 2; the lines of stderr."""
    assert main(argv) == 2
    return capsys.readouterr().err.strip().splitlines()


def _one_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    err = _fails(argv, capsys)
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: "), err
    return err[0]


# ControlOutput -----------------------------------------------------------------------


def test_a_control_output_needs_only_the_twist() -> None:
    out = ControlOutput(twist=np.ones(6))
    assert out.status == "ok" and np.isnan(out.alpha) and out.predicted is None
    for status in STATUSES:
        assert ControlOutput(np.zeros(6), status).status == status


@pytest.mark.parametrize("status", ["fine", "OK", "", None, 1])
def test_an_unknown_status_is_refused_naming_it_and_the_allowed_ones(status: object) -> None:
    with pytest.raises(ConfigError, match=r"status .* is not one of ok, soft, fallback") as exc:
        ControlOutput(twist=np.zeros(6), status=status)  # type: ignore[arg-type]
    assert repr(status) in str(exc.value)


# failures of an outside controller in the command line --------------------------------


def test_an_exception_in_step_is_one_line_naming_the_controller(
    faulty: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _one_line([*RUN, "--controller", "faulty:Divides"], capsys)
    assert "controller 'good' (faulty:Divides): step() raised ZeroDivisionError" in line
    assert "division by zero" in line and "--traceback" in line


@pytest.mark.parametrize("where", ["before", "after", "env"])
def test_traceback_shows_the_users_own_frame_then_the_line(
    where: str, faulty: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [*RUN, "--controller", "faulty:Divides"]
    if where == "before":
        argv = ["--traceback", *argv]
    elif where == "after":
        argv = [*argv, "--traceback"]
    else:
        monkeypatch.setenv("IBVS_SIM_TRACEBACK", "1")
    err = _fails(argv, capsys)
    text = "\n".join(err)
    assert err[0] == "Traceback (most recent call last):"
    bug = next(i for i, s in enumerate(FAULTY.splitlines(), 1) if "the user's bug" in s)
    assert f'File "{faulty / "faulty.py"}", line {bug}, in step' in text
    assert err[-2] == "ZeroDivisionError: division by zero"
    assert err[-1].startswith("ibvs-sim: error: controller 'good' (faulty:Divides): step()")
    assert "--traceback" not in err[-1]  # no hint to ask for what was just shown


def test_a_module_that_fails_to_import_is_one_line_and_traceback_shows_where(
    faulty: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (faulty / "broken_import.py").write_text("import numpy\n\nGAIN = undefined_gain\n")
    sys.modules.pop("broken_import", None)
    with pytest.raises(SystemExit) as exc:
        main([*RUN, "--controller", "broken_import:Servo"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "importing 'broken_import' failed: NameError" in err[0]
    sys.modules.pop("broken_import", None)
    with pytest.raises(SystemExit):
        main(["--traceback", *RUN, "--controller", "broken_import:Servo"])
    err = capsys.readouterr().err.strip().splitlines()
    assert f'File "{faulty / "broken_import.py"}", line 3, in <module>' in "\n".join(err)
    assert err[-2].startswith("NameError: name 'undefined_gain'") and len(err) > 3


def test_an_exception_in_reset_is_one_line(
    faulty: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _one_line([*RUN, "--controller", "faulty:BadReset"], capsys)
    assert "(faulty:BadReset): reset() raised KeyError: 'gains'" in line


@pytest.mark.parametrize(
    ("cls", "says"),
    [
        ("Array", "step() returned ndarray of shape (6,), expected a ControlOutput"),
        ("ThreeNumbers", "step() returned a ControlOutput with a twist of 3 numbers, expected 6"),
        ("NotFinite", "step() returned a ControlOutput with a twist with non-finite values [nan"),
        ("Fine", "step() raised ConfigError: ControlOutput status 'fine' is not one of ok, soft"),
        ("Multiline", "step() raised ValueError: first line second line"),
    ],
)
def test_a_wrong_result_says_what_was_returned(
    cls: str, says: str, faulty: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _one_line([*RUN, "--controller", f"faulty:{cls}"], capsys)
    assert f"(faulty:{cls}): {says}" in line, line


def test_the_exception_is_chained_for_library_users(faulty: Path) -> None:
    import faulty as mod

    sc = load_scenario("test1")
    ctrl = mod.Divides(sc.controller, sc.intrinsics)
    with ServoLoop(sc, ctrl, oracle=True) as loop, pytest.raises(ControllerError) as exc:
        loop.run(0.4)
    assert isinstance(exc.value.__cause__, ZeroDivisionError)


def test_a_builtin_controllers_exception_is_not_disguised(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A failure inside the package is a bug: it keeps its own type and traceback."""

    def broken(self: object, *args: object, **kwargs: object) -> None:
        raise RuntimeError("package bug")

    monkeypatch.setattr(ClassicIBVS, "step", broken)
    with pytest.raises(RuntimeError, match="package bug"):
        run_scenario(load_scenario("test1"), "ibvs", oracle=True, duration_s=0.08)


def test_the_bench_names_a_controller_whose_step_raises(faulty: Path) -> None:
    import faulty as mod

    from ibvs_sim.bench.controllers import record_states, solve_sequence
    from ibvs_sim.control import make_controller

    class Settable(mod.Divides):
        def set_applied(self, twist):
            pass

    sc = load_scenario("test1")
    states = record_states(sc, duration_s=0.2)
    ctrls = {"fampc": make_controller("fampc"), "good": Settable(sc.controller, sc.intrinsics)}
    with pytest.raises(ControllerError, match=r"'good' \(.*Settable\): step\(\) raised Zero"):
        solve_sequence(states, 10, ctrls, sc.controller)


# the template --------------------------------------------------------------------------


def _code_lines(path: Path) -> int:
    """Lines of code: neither blank, nor comment, nor the module docstring."""
    tree = ast.parse(path.read_text())
    doc = tree.body[0]
    skip = set(range(doc.lineno, doc.end_lineno + 1)) if isinstance(doc, ast.Expr) else set()
    lines = path.read_text().splitlines()
    return sum(
        1
        for i, s in enumerate(lines, 1)
        if i not in skip and s.strip() and not s.strip().startswith("#")
    )


def test_the_template_is_short_and_uses_only_public_names() -> None:
    tree = ast.parse(TEMPLATE.read_text())
    private = [
        n.attr
        for n in ast.walk(tree)
        if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.endswith("__")
    ]
    private += [
        a.name
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom)
        for a in n.names
        if a.name.startswith("_")
    ]
    assert private == []
    assert _code_lines(TEMPLATE) <= 25


def test_the_template_runs_from_the_command_line_and_converges() -> None:
    """``PYTHONPATH=examples ibvs-sim run test1 --oracle --controller
    controller_template:Template``, in a new process, as a user runs it."""
    env = {**os.environ, "PYTHONPATH": str(EXAMPLES), "MUJOCO_GL": "egl"}
    cmd = [sys.executable, "-m", "ibvs_sim.cli", "run", "test1", "--oracle", "--json"]
    res = subprocess.run(
        [*cmd, "--controller", "controller_template:Template"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["controller"] == "template" and out["converged"]
    assert out["final_error_px"] < 1.0 and out["visibility_violation_px"] == 0.0
    c = load_scenario("test1").controller
    assert out["max_linear_speed"] <= c.v_max * 1.02
    assert out["max_angular_speed"] <= c.w_max * 1.02


def test_the_template_is_the_classic_law(monkeypatch: pytest.MonkeyPatch) -> None:
    """Written from the public API alone, it commands what the package's classic IBVS law
    (current interaction matrix, constant gain, bounded change) does."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    from controller_template import Template

    sc = load_scenario("test2")
    mine = run_scenario(sc, Template(sc.controller, sc.intrinsics), oracle=True, duration_s=3.0)
    ref = run_scenario(sc, "ibvs", oracle=True, duration_s=3.0)
    np.testing.assert_allclose(mine.twist_cmd, ref.twist_cmd, rtol=1e-9, atol=1e-12)


def test_the_controllers_page_holds_the_template_as_it_is() -> None:
    page = (REPO / "docs" / "controllers.md").read_text()
    assert TEMPLATE.read_text().strip() in page


def test_the_pbvs_example_needs_no_private_part_of_the_package(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))
    from pbvs import PBVS

    assert PBVS.__mro__ == (PBVS, object)
    tree = ast.parse((EXAMPLES / "pbvs.py").read_text())
    imported = [
        a.name
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("ibvs_sim")
        for a in n.names
    ]
    assert imported and not [a for a in imported if a.startswith("_")]
