"""The package's folders are its layers: each may import only the layers below it.

Every ``import`` in every module is read with :mod:`ast` (top-level and inside functions,
so a lazy import counts too) and checked against the table; a second test looks for import
circles between modules (top-level imports outside ``TYPE_CHECKING`` blocks).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ibvs_sim"

#: Layer -> the package's layers it may import (besides itself).
ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "utils": {"core"},
    "control": {"core"},
    "vision": {"core"},
    "sim": {"core", "utils"},
    "experiment": {"core", "utils", "control", "vision", "sim"},
    "plots": {"core", "utils", "control", "vision", "sim", "experiment"},
    "record": {"core", "utils", "control", "vision", "sim", "experiment"},
    "video": {"core", "utils", "control", "vision", "sim", "experiment", "record"},
    "bench": {"core", "utils", "control", "vision", "sim", "experiment"},
    "sweep": {"core", "utils", "control", "vision", "sim", "experiment"},
    "gym": {"core", "utils", "control", "vision", "sim", "experiment"},
    "studies": {"core", "utils", "control", "vision", "sim", "experiment", "plots", "record"}
    | {"video"},
}
#: Third-party packages a layer must never import.
FORBIDDEN_EXTERNAL: dict[str, set[str]] = {
    "core": {"mujoco", "mink", "osqp", "casadi", "rerun", "dask", "distributed", "gymnasium"},
    "control": {"mujoco", "mink", "cv2", "rerun", "dask", "distributed", "gymnasium"},
    "vision": {"mujoco", "mink", "osqp", "casadi", "rerun", "dask", "distributed"},
    "sim": {"osqp", "casadi", "cv2", "rerun", "dask", "distributed", "gymnasium"},
}


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _layer(path: Path) -> str:
    parts = path.relative_to(PKG).parts
    return parts[0] if len(parts) > 1 else ""


def _imports(tree: ast.AST) -> list[str]:
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
            out += [f"{node.module}.{a.name}" for a in node.names]
    return out


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in ast.walk(node):
                if hasattr(sub, "lineno"):
                    lines.add(sub.lineno)
    return lines


def test_every_layer_is_in_the_table():
    folders = {p.name for p in PKG.iterdir() if (p / "__init__.py").exists()}
    assert folders - {"cli"} == set(ALLOWED), "a new folder needs its row in ALLOWED"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PKG)))
def test_imports_follow_the_layers(path: Path):
    layer = _layer(path)
    if layer in ("", "cli"):  # the package root and the command line may import anything
        return
    tree = ast.parse(path.read_text())
    bad = []
    for name in _imports(tree):
        head = name.split(".")
        if head[0] == "ibvs_sim" and len(head) > 1 and (PKG / head[1]).is_dir():
            if head[1] != layer and head[1] not in ALLOWED[layer]:
                bad.append(name)
        elif head[0] in FORBIDDEN_EXTERNAL.get(layer, set()):
            bad.append(name)
    assert not bad, f"{path.relative_to(PKG)} ({layer}) imports {sorted(set(bad))}"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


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
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for t in targets:
                if t in names and t != name:
                    graph.add_edge(name, t)
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, f"import circles: {cycles[:5]}"


def test_control_and_vision_run_without_the_simulator():
    """Importing the controllers and the detector loads neither MuJoCo nor ``ibvs_sim.sim``."""
    code = (
        "import sys; import ibvs_sim.control, ibvs_sim.vision, ibvs_sim.core.pose; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'mink') "
        "or m.startswith(('ibvs_sim.sim', 'ibvs_sim.experiment'))]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
