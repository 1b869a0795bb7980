"""The package's folders are its layers: each may import only what its allow-lists name.

Every ``import`` in every module is read with :mod:`ast` (top-level and inside functions,
so a lazy import counts too; relative imports are resolved first) and checked against two
allow-lists per layer: the package's layers it may import (:data:`ALLOWED`) and the
third-party packages (:data:`EXTERNAL`; the standard library is always allowed). The
package root (``ibvs_sim/__init__.py``) is a layer of its own that imports nothing. A
second test looks for import circles between modules (top-level imports outside
``TYPE_CHECKING`` blocks); a third imports the controllers and the detector in a fresh
interpreter and checks what that loads. The layer table of ``docs/architecture.md`` is
this table (``tests/test_docs.py`` compares them).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ibvs_sim"

#: The package root's name in the tables.
ROOT = "(root)"
#: Layer -> the package's layers it may import (besides itself).
ALLOWED: dict[str, set[str]] = {
    ROOT: set(),
    "core": set(),
    "utils": {"core"},
    "control": {"core"},
    "vision": {"core"},
    "sim": {"core", "utils"},
    "plant": {"core", "utils", "control", "sim"},
    "sensor": {"core", "utils", "vision", "sim"},
    "experiment": {"core", "utils", "control", "vision", "sim", "plant", "sensor"},
}
_BELOW_FRONT_ENDS = ALLOWED["experiment"] | {"experiment"}
ALLOWED |= {
    "plots": _BELOW_FRONT_ENDS,
    "record": _BELOW_FRONT_ENDS,
    "video": _BELOW_FRONT_ENDS | {"record"},
    "bench": _BELOW_FRONT_ENDS,
    "sweep": _BELOW_FRONT_ENDS,
    "gym": _BELOW_FRONT_ENDS,
    "studies": _BELOW_FRONT_ENDS | {"plots", "record", "video"},
    "cli": _BELOW_FRONT_ENDS | {"plots", "record", "video", "bench", "sweep", "gym", "studies"},
}
#: Layer -> the third-party packages it may import.
EXTERNAL: dict[str, set[str]] = {
    ROOT: set(),
    "core": {"numpy", "scipy", "cv2"},
    "utils": {"numpy", "scipy", "tqdm", "matplotlib"},
    "control": {"numpy", "scipy", "osqp", "daqp", "casadi", "skfuzzy"},
    "vision": {"numpy", "scipy", "cv2", "pupil_apriltags"},
    "sim": {"numpy", "scipy", "mujoco", "mink", "qpsolvers", "daqp"},
    "plant": {"numpy", "mujoco"},
    "sensor": {"numpy", "mujoco"},
    "experiment": {"numpy", "scipy", "mujoco"},
    "plots": {"numpy", "matplotlib", "cv2", "mujoco"},
    "record": {"numpy", "scipy", "cv2", "mujoco", "rerun"},
    "video": {"numpy", "cv2", "mujoco", "rerun", "imageio", "imageio_ffmpeg"},
    "bench": {"numpy", "matplotlib"},
    "sweep": {"numpy", "matplotlib", "dask", "distributed", "pyarrow"},
    "gym": {"numpy", "gymnasium"},
    "studies": {"numpy", "matplotlib"},
    "cli": {"numpy"},
}
_STDLIB = set(sys.stdlib_module_names) | {"__future__"}


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _layer(path: Path) -> str:
    parts = path.relative_to(PKG).parts
    return parts[0] if len(parts) > 1 else ROOT


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _absolute(node: ast.ImportFrom, path: Path) -> str:
    """The module a ``from ... import`` names, relative imports resolved against ``path``."""
    if node.level == 0:
        return node.module or ""
    package = _module_name(path).split(".")
    if path.name != "__init__.py":
        package.pop()
    base = package[: len(package) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _imports(tree: ast.AST, path: Path) -> list[str]:
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, path)
            out.append(module)
            out += [f"{module}.{a.name}" for a in node.names]
    return out


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in ast.walk(node):
                if hasattr(sub, "lineno"):
                    lines.add(sub.lineno)
    return lines


def _violations(path: Path, source: str) -> list[str]:
    layer = _layer(path)
    bad = []
    for name in _imports(ast.parse(source), path):
        head = name.split(".")
        if head[0] == "ibvs_sim":
            if len(head) > 1 and (PKG / head[1]).is_dir():
                if head[1] != layer and head[1] not in ALLOWED[layer]:
                    bad.append(name)
            elif len(head) > 1 and (PKG / f"{head[1]}.py").exists():
                bad.append(name)  # a module at the root would be a layer of its own
        elif head[0] not in _STDLIB and head[0] not in EXTERNAL[layer]:
            bad.append(name)
    return sorted(set(bad))


def test_every_layer_is_in_the_table():
    folders = {p.name for p in PKG.iterdir() if (p / "__init__.py").exists()}
    assert folders | {ROOT} == set(ALLOWED) == set(EXTERNAL), "a new folder needs its rows"
    # the root holds only the package's __init__ (every module sits in a layer's folder)
    assert [p.name for p in PKG.glob("*.py")] == ["__init__.py"]


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_imports_follow_the_layers(path: Path):
    bad = _violations(path, path.read_text())
    assert not bad, f"{path.relative_to(PKG)} ({_layer(path)}) imports {bad}"


def test_the_checker_sees_relative_lazy_and_root_imports():
    """The rules bite on what they are meant to catch (so a passing run means something)."""
    control = PKG / "control" / "mpc.py"
    assert _violations(control, "from ..sim import scene") == ["ibvs_sim.sim", "ibvs_sim.sim.scene"]
    assert _violations(control, "def f():\n    import mujoco\n") == ["mujoco"]
    assert _violations(control, "from . import fuzzy\nimport numpy, json") == []
    assert _violations(PKG / "__init__.py", "from ibvs_sim.gym import registration") == [
        "ibvs_sim.gym",
        "ibvs_sim.gym.registration",
    ]
    assert _violations(PKG / "__init__.py", "import gymnasium") == ["gymnasium"]
    sensor = PKG / "sensor" / "pipeline.py"
    assert _violations(sensor, "from ibvs_sim.control.arm import ArmState") == [
        "ibvs_sim.control.arm",
        "ibvs_sim.control.arm.ArmState",
    ]


def test_no_import_circles_between_modules():
    import networkx as nx

    names = {_module_name(p): p for p in _modules()}
    graph = nx.DiGraph()
    for name, path in names.items():
        tree = ast.parse(path.read_text())
        skip = _type_checking_lines(tree)
        for node in tree.body:  # module-level imports only: a lazy import cannot loop
            if getattr(node, "lineno", -1) in skip:
                continue
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                module = _absolute(node, path)
                targets = [module] + [f"{module}.{a.name}" for a in node.names]
            for t in targets:
                if t in names and t != name:
                    graph.add_edge(name, t)
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, f"import circles: {cycles[:5]}"


def test_control_and_vision_run_without_the_simulator_or_gymnasium():
    """Importing the controllers and the detector loads neither MuJoCo, ``ibvs_sim.sim``
    and the layers above it, nor gymnasium (the environment registers through its entry
    point, not at import)."""
    code = (
        "import sys; import ibvs_sim.control as c, ibvs_sim.vision, ibvs_sim.core.pose; "
        "c.FuzzyAdaptiveMPC, c.LinearMPC, c.NonlinearMPC, c.ClassicIBVS, c.make_controller; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'mink', 'gymnasium') "
        "or m.startswith(('ibvs_sim.sim', 'ibvs_sim.experiment', 'ibvs_sim.gym', "
        "'ibvs_sim.plant', 'ibvs_sim.sensor'))]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
