"""The documentation says what the code does: its generated tables are current, its key
table lists exactly the keys the scenario loader accepts with the defaults it uses, its
layer table is the one ``test_layers`` enforces, and every command it shows exists."""

from __future__ import annotations

import argparse
import importlib.util
import re
import shlex
import tomllib
from pathlib import Path
from types import ModuleType

import pytest

from ibvs_sim.core.errors import ScenarioError
from ibvs_sim.experiment.scenario import scenario_from_table

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
#: Every page a reader sees: the README and the site's pages.
PAGES = [REPO / "README.md", *sorted(DOCS.rglob("*.md"))]


def _load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_tables_are_current() -> None:
    tables = _load(REPO / "tools" / "docs_tables.py")
    assert tables.stale_blocks() == [], "run: python tools/docs_tables.py"


# ----------------------------------------------------------------------------- scenario keys

_TEST1_FEATURES = {
    "initial_px": [[210, 370], [194, 292], [141, 313], [152, 387]],
    "desired_px": [[380, 300], [380, 180], [260, 180], [260, 300]],
}


def _documented_keys() -> dict[str, dict[str, str]]:
    """Section -> key -> default cell, read from the page's key tables."""
    text = (DOCS / "scenarios.md").read_text()
    block = text.split("<!-- generated: scenario-keys", 1)[1].split("<!-- end generated", 1)[0]
    out: dict[str, dict[str, str]] = {}
    section = None
    for line in block.splitlines():
        if line.startswith("### "):
            m = re.match(r"### `\[([\w.]+)\]`", line)
            section = m.group(1) if m else ""
            out[section] = {}
        elif line.startswith("| `") and section is not None:
            cells = [c.strip() for c in line.strip("|").split("|")]
            out[section][cells[0].strip("`")] = cells[2]
    return out


def _table(**sections: dict) -> dict:
    raw: dict = {"features": dict(_TEST1_FEATURES)}
    for dotted, values in sections.items():
        node = raw
        for part in dotted.split("__"):
            node = node.setdefault(part, {})
        node.update(values)
    return raw


def _allowed(section: str) -> set[str]:
    """The keys the loader accepts in a section, from its refusal of an unknown one."""
    raw = _table(**({section.replace(".", "__"): {"zz_unknown": 1}} if section else {}))
    if not section:
        raw["zz_unknown"] = 1
    with pytest.raises(ScenarioError) as exc:
        scenario_from_table(raw)
    m = re.search(r"allowed: (.*)$", str(exc.value))
    assert m, str(exc.value)
    return set(m.group(1).split(", "))


def test_key_table_lists_exactly_the_keys_the_loader_accepts() -> None:
    doc = _documented_keys()
    sections = {s for s in doc if s}
    top = {k for k in doc[""] if "." not in k}
    features = {k.split(".", 1)[1] for k in doc[""] if k.startswith("features.")}
    assert _allowed("") == top | {"features"} | {s for s in sections if "." not in s}
    assert _allowed("features") == features
    for section in sections:
        subtables = {s.split(".", 1)[1] for s in sections if s.startswith(f"{section}.")}
        assert _allowed(section) == set(doc[section]) | subtables, section


def _value(cell: str):
    return tomllib.loads(f"v = {cell.strip('`')}")["v"]


def test_documented_defaults_are_the_loaders_and_are_accepted() -> None:
    doc = _documented_keys()
    plain = scenario_from_table(_table())  # every key at its default
    for key in ("duration_s", "seed", "description"):
        assert getattr(plain, key) == _value(doc[""][key]), key
    for section, keys in doc.items():
        if not section:
            continue
        obj = plain
        for part in section.split("."):
            obj = getattr(obj, part)
        for key, cell in keys.items():
            if cell == "unset":  # the key absent: None
                assert getattr(obj, key) is None, f"{section}.{key}"
                continue
            value = _value(cell)
            actual = getattr(obj, key)
            expected = tuple(value) if isinstance(value, list) else value
            assert actual == expected, f"{section}.{key}: page {cell}, loader {actual!r}"
            # and the documented value written into a file loads to the same scenario
            again = scenario_from_table(_table(**{section.replace(".", "__"): {key: value}}))
            got = again
            for part in section.split("."):
                got = getattr(got, part)
            assert got == obj, f"{section}.{key} = {cell} changes the scenario"


# ----------------------------------------------------------------------------- layers


def test_layer_table_is_the_one_test_layers_enforces() -> None:
    layers = _load(REPO / "tests" / "test_layers.py")
    text = (DOCS / "architecture.md").read_text()
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `(\w+)/` \|", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in line.strip("|").split("|")]
    assert set(rows) == set(layers.ALLOWED) - {layers.ROOT}
    assert rows["cli"][2] == "everything"
    for layer, (_, modules, may, external) in rows.items():
        names = set(re.findall(r"`(\w+)`", may))
        if layer != "cli":
            assert names == layers.ALLOWED[layer], layer
        assert set(re.findall(r"`(\w+)`", external)) == layers.EXTERNAL[layer], layer
        for module in re.findall(r"`(\w+)`", modules):
            assert (REPO / "ibvs_sim" / layer / f"{module}.py").is_file(), f"{layer}/{module}"


# ----------------------------------------------------------------------------- commands


def _code_blocks(text: str) -> list[str]:
    return re.findall(r"```(?:bash|sh|shell|console)\n(.*?)```", text, flags=re.S)


def _shell_commands(block: str) -> list[list[str]]:
    """The simple commands of a shell block, each as its words (env assignments kept)."""
    out = []
    for line in block.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        cmd: list[str] = []
        for w in [*words, "&&"]:
            if w in ("&&", "||", ";", "|"):
                if cmd:
                    out.append(cmd)
                cmd = []
            else:
                cmd.append(w)
    return out


def _documented_commands() -> list[tuple[str, list[str]]]:
    found = []
    for page in PAGES:
        for block in _code_blocks(page.read_text()):
            found += [(page.name, cmd) for cmd in _shell_commands(block)]
    return found


def _split_env(cmd: list[str]) -> tuple[dict[str, str], list[str]]:
    env = {}
    while cmd and re.fullmatch(r"[A-Z_]+=\S*", cmd[0]):
        k, v = cmd[0].split("=", 1)
        env[k] = v
        cmd = cmd[1:]
    return env, cmd


def test_the_pages_show_commands() -> None:
    cmds = [c for _, c in _documented_commands() if "ibvs-sim" in _split_env(c)[1][:1]]
    assert len(cmds) >= 40  # the check below sees them
    shown = {c[1] for c in (_split_env(c)[1] for c in cmds) if len(c) > 1}
    assert {"run", "compare", "suite", "sweep", "replay", "render", "track", "bench"} <= shown


def test_every_ibvs_sim_command_in_a_code_block_parses(tmp_path, monkeypatch) -> None:
    from ibvs_sim.cli.main import build_parser

    monkeypatch.chdir(tmp_path)  # output paths are checked against the current folder
    parser = build_parser()
    bad = []
    for page, cmd in _documented_commands():
        env, cmd = _split_env(cmd)
        if not cmd or cmd[0] != "ibvs-sim":
            continue
        if "PYTHONPATH" in env:
            monkeypatch.syspath_prepend(str(REPO / env["PYTHONPATH"]))
        try:
            parser.parse_args(cmd[1:])
        except SystemExit as exc:
            if exc.code != 0:  # --help and --version exit 0
                bad.append(f"{page}: {shlex.join(cmd)}")
    assert not bad, "commands that do not parse:\n" + "\n".join(bad)


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {o for a in parser._actions for o in a.option_strings}


def test_every_inline_ibvs_sim_command_names_existing_options() -> None:
    from ibvs_sim.cli.main import build_parser

    parser = build_parser()
    (subs,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    top = _options(parser)
    bad = []
    for page in PAGES:
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        for span in re.findall(r"`(ibvs-sim(?: [^`]*)?)`", text.replace("\n", " ")):
            words = [w.strip("[]|,") for w in span.split()[1:]]
            words = [w for w in words if w]
            if not words or words[0].startswith("-"):
                if any(w.startswith("--") and w.split("=")[0] not in top for w in words):
                    bad.append(f"{page.name}: {span}")
                continue
            if words[0].isupper():  # a placeholder: `ibvs-sim COMMAND --help`
                continue
            sub = subs.choices.get(words[0])
            if sub is None:
                bad.append(f"{page.name}: {span} (no command {words[0]!r})")
                continue
            known = _options(sub) | top
            for w in words[1:]:
                if w.startswith("--") and w.split("=")[0] not in known:
                    bad.append(f"{page.name}: {span} (no option {w!r})")
    assert not bad, "stale commands:\n" + "\n".join(bad)


def test_every_tool_command_names_an_existing_tool_and_options() -> None:
    bad = []
    for page, cmd in _documented_commands():
        _, cmd = _split_env(cmd)
        if len(cmd) < 2 or cmd[0] not in ("python", "python3") or not cmd[1].startswith("tools/"):
            continue
        tool = REPO / cmd[1]
        if not tool.is_file():
            bad.append(f"{page}: {cmd[1]} does not exist")
            continue
        source = tool.read_text()
        for w in cmd[2:]:
            if w.startswith("--") and f'"{w.split("=")[0]}"' not in source:
                bad.append(f"{page}: {cmd[1]} has no option {w}")
    assert not bad, "\n".join(bad)


# ----------------------------------------------------------------------------- the README


def test_readme_is_short_and_its_links_and_pictures_exist() -> None:
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 350
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if "://" not in t]
    assert any(t.startswith("docs/") and t.endswith(".md") for t in local)
    missing = [t for t in local if not (REPO / t).exists()]
    assert not missing, f"README links to missing files: {missing}"
    quick = text.split("## Quick start", 1)[1].split("##", 1)[0]
    (block,) = _code_blocks(quick)
    assert _shell_commands(block) == [
        ["python3", "-m", "pip", "install", "."],
        ["ibvs-sim"],
        ["python3", "-m", "pip", "install", "-e", ".[test]"],
        ["python3", "-m", "pytest"],
    ]
