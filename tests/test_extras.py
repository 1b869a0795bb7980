"""Optional dependencies: the core works without them, and each feature that needs one
says in one line which extra installs it (ibvs_sim.core.extras)."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.extras import EXTRAS, MissingModule, optional_module, require_extra

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]

#: Every optional top-level module the package imports somewhere.
OPTIONAL = ("casadi", "rerun", "imageio", "imageio_ffmpeg", "dask", "distributed", "pyarrow")
OPTIONAL += ("gymnasium", "pupil_apriltags")


def _dist_name(requirement: str) -> str:
    """``"dask[distributed]>=2026.11"`` -> ``"dask"``."""
    return re.split(r"[\[<>=!~; ]", requirement, maxsplit=1)[0].lower()


def _extra_dists(extra: str) -> set[str]:
    """Distributions an extra installs, following ``ibvs_sim[...]`` references."""
    out: set[str] = set()
    for req in PYPROJECT["optional-dependencies"][extra]:
        m = re.fullmatch(r"ibvs_sim\[([a-z,]+)\]", req)
        if m:
            for sub in m.group(1).split(","):
                out |= _extra_dists(sub)
        else:
            out.add(_dist_name(req))
    return out


def test_every_optional_module_has_its_extra_in_pyproject() -> None:
    core = {_dist_name(r) for r in PYPROJECT["dependencies"]}
    assert set(EXTRAS) == set(OPTIONAL)
    for module, (extra, dist, _) in EXTRAS.items():
        assert _dist_name(dist) in _extra_dists(extra), (module, extra)
        assert _dist_name(dist) not in core, f"{dist} is optional but in the core"
        assert _dist_name(dist) in _extra_dists("all")
        assert _dist_name(dist) in _extra_dists("test")  # the tests use every feature


@pytest.mark.parametrize("module", OPTIONAL)
def test_a_missing_module_names_its_extra(module: str, monkeypatch) -> None:
    extra, dist, _ = EXTRAS[module]
    monkeypatch.setitem(sys.modules, module, None)  # an import of it now fails
    with pytest.raises(ConfigError) as exc:
        require_extra(module)
    msg = str(exc.value)
    assert "\n" not in msg and dist in msg and f"pip install 'ibvs_sim[{extra}]'" in msg
    lazy = optional_module(module)
    assert isinstance(lazy, MissingModule) and not lazy
    with pytest.raises(ConfigError, match=re.escape(f"ibvs_sim[{extra}]")):
        lazy.anything  # noqa: B018  (the first use raises)


def test_an_installed_module_is_the_module_itself() -> None:
    import numpy

    assert require_extra("numpy", "all") is numpy
    assert optional_module("numpy", "all") is numpy


#: Imported before the code under test: every optional package (or the listed ones)
#: is unimportable, as after a core-only install.
_BLOCK = """
import importlib.abc, sys
BLOCKED = set({blocked!r})
class _Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, _Blocker())
for m in [m for m in sys.modules if m.split(".")[0] in BLOCKED]:
    del sys.modules[m]
"""


def _run_blocked(blocked: tuple[str, ...], code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _BLOCK.format(blocked=sorted(blocked)) + code],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _cli(argv: list[str]) -> str:
    return f"from ibvs_sim.cli import main\nraise SystemExit(main({argv!r}))\n"


def test_core_install_imports_helps_and_runs_the_rendered_main_job(tmp_path: Path) -> None:
    res = _run_blocked(OPTIONAL, "import ibvs_sim, ibvs_sim.control\n" + _cli(["--help"]), tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "sweep" in res.stdout and "replay" in res.stdout
    job = ["run", "--duration", "0.4", "--json"]  # the main job, rendered features, shortened
    res = _run_blocked(OPTIONAL, _cli(job), tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert '"controller": "fampc"' in res.stdout


#: A command per optional module that needs it, and the extra its error must name.
FEATURES = [
    ("casadi", ["run", "--oracle", "--duration", "0.08", "--controller", "nmpc"]),
    ("casadi", ["bench", "--n", "3", "--duration", "0.2"]),
    ("rerun", ["run", "--oracle", "--duration", "0.08", "--record", "{tmp}/run.rrd"]),
    ("rerun", ["replay", "{tmp}/run.rrd", "--summary"]),
    ("imageio", ["run", "--oracle", "--duration", "0.08", "--video", "{tmp}/run.mp4"]),
    ("imageio_ffmpeg", ["run", "--oracle", "--duration", "0.08", "--video", "{tmp}/run.mp4"]),
    ("pyarrow", ["sweep", "example", "--out", "{tmp}/sweep"]),
    ("distributed", ["sweep", "example", "--out", "{tmp}/sweep"]),
    ("dask", ["sweep", "example", "--out", "{tmp}/sweep"]),
]


@pytest.mark.parametrize(("module", "argv"), FEATURES, ids=lambda v: str(v))
def test_a_feature_without_its_extra_is_one_line_and_exit_2(module, argv, tmp_path: Path) -> None:
    extra = EXTRAS[module][0]
    argv = [a.format(tmp=tmp_path) for a in argv]
    res = _run_blocked((module,), _cli(argv), tmp_path)
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ibvs-sim: error:"), res.stderr[-2000:]
    assert f"pip install 'ibvs_sim[{extra}]'" in lines[0]


def test_the_environment_without_gymnasium_names_the_gym_extra(tmp_path: Path) -> None:
    code = (
        "import ibvs_sim\n"  # registration skips gymnasium quietly
        "from ibvs_sim.core.errors import ConfigError\n"
        "try:\n    import ibvs_sim.gym.env\n"
        "except ConfigError as exc:\n    print(exc)\n"
    )
    res = _run_blocked(("gymnasium",), code, tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "pip install 'ibvs_sim[gym]'" in res.stdout
