"""The command line starts light: ``--version`` and ``--help`` load no simulator, solver,
vision, fuzzy-logic, sweep or recording library (each is imported by the command that
needs it)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: Libraries a help or version line must not import (each costs 0.1-1 s to load).
HEAVY = ("mujoco", "scipy", "skfuzzy", "casadi", "dask", "rerun", "cv2")

_CODE = """
import contextlib, io, json, sys
from ibvs_sim.cli.main import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        main({argv!r})
    except SystemExit:
        pass
heavy = sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r}))
print(json.dumps({{"stdout": out.getvalue(), "heavy": heavy}}))
"""


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["--version"], "ibvs-sim "),
        (["--help"], "usage: ibvs-sim"),
        (["run", "--help"], "usage: ibvs-sim run"),
        (["bench", "--help"], "usage: ibvs-sim bench"),
    ],
)
def test_version_and_help_import_no_heavy_library(argv: list[str], expect: str) -> None:
    code = _CODE.format(argv=argv, heavy=HEAVY)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert expect in got["stdout"]
    assert got["heavy"] == []


def test_a_command_still_imports_what_it_runs_on() -> None:
    """The check is not vacuous: a command that runs the simulator does load MuJoCo."""
    code = _CODE.format(argv=["scenarios", "--show", "test1"], heavy=HEAVY)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert "test1" in got["stdout"]
    assert "mujoco" in got["heavy"]


_FACTORY_CODE = """
import json, sys
from ibvs_sim.control.registry import builtin_factory
builtin_factory({name!r})
print(json.dumps(sorted(m for m in ("casadi", "scipy.optimize", "osqp") if m in sys.modules)))
"""


@pytest.mark.parametrize(
    ("name", "loaded"),
    [("fampc", ["osqp"]), ("ibvs", []), ("nmpc", ["casadi"])],
)
def test_a_controller_loads_only_its_own_solver(name: str, loaded: list[str]) -> None:
    """The linear MPCs bring OSQP but not CasADi (nor SciPy's optimizers, needed only for
    the rare least-violation LP); the NMPC brings CasADi."""
    code = _FACTORY_CODE.format(name=name)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(loaded) <= set(got)
    assert "scipy.optimize" not in got or name == "nmpc"
    if name != "nmpc":
        assert "casadi" not in got


def test_every_builtin_controller_has_a_constructor() -> None:
    from ibvs_sim.control.registry import BUILTIN_CONTROLLERS, builtin_factory

    for name in BUILTIN_CONTROLLERS:
        assert callable(builtin_factory(name))
