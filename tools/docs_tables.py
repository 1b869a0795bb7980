"""Write the generated tables of the documentation, or check that they are current.

Two tables are derived from the code, so the pages cannot go stale:

* ``scenario-keys`` (``docs/scenarios.md``): every key of every section of a scenario
  file, with its type, default, unit and meaning, from the config dataclasses' fields and
  the ``Attributes:`` sections of their docstrings;
* ``cli`` (``docs/cli.md``): every subcommand of ``ibvs-sim`` with its usage and every
  option, from the argument parser itself.

Each table sits between ``<!-- generated: NAME ... -->`` and ``<!-- end generated: NAME -->``
in its page. Run from the repository root:

    python tools/docs_tables.py           # rewrite the tables
    python tools/docs_tables.py --check   # exit 1 if a table is stale (a test runs this)
"""

from __future__ import annotations

import argparse
import dataclasses
import html
import os
import re
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: Width argparse formats the usage lines with (it reads COLUMNS).
USAGE_COLUMNS = "88"

#: Units of keys whose docstring does not end in one (dimensionless values say so).
UNIT_OVERRIDES: dict[str, str] = {
    "duration_s": "s",
    "seed": "-",
    "features.initial_px": "px",
    "features.desired_px": "px",
    "target.motion.kind": "-",
    "sensor.source": "-",
    "sensor.detector": "-",
    "sensor.drop_probability": "-",
    "sensor.latency_steps": "control periods",
    "robot.model": "-",
    "robot.q_seed": "rad",
    "controller.Np": "steps",
    "controller.Nc": "steps",
    "controller.alpha_low": "-",
    "controller.alpha_high": "-",
    "controller.alpha_min": "-",
    "controller.alpha_max": "-",
    "controller.osqp_eps_abs": "-",
    "controller.osqp_eps_rel": "-",
    "controller.osqp_max_iter": "iterations",
    "controller.osqp_polishing": "-",
    "controller.qp_solver": "-",
    "controller.delay_compensation": "-",
    "camera.profile": "-",
    "camera.distortion": "-",
    "camera.frame_rate_hz": "Hz",
    "camera.subframes": "renders per frame",
    "camera.full_well_e": "electrons",
    "camera.read_noise_e": "electrons",
    "camera.illumination": "-",
    "camera.depth.model": "-",
    "calibration.intrinsics_scale": "-",
    "calibration.distortion": "-",
    "stall.moving_fraction": "-",
    "ik.nullspace_speed_fraction": "-",
    "ik.joint_limit_weighting": "-",
    "stall.no_progress_min_drop": "-",
    "controller.fuzzy_s_centers": "normalized",
    "controller.fuzzy_m_centers": "normalized",
    "controller.fuzzy_table_size": "points",
    "controller.fuzzy_universe_points": "points",
    "controller.ibvs_matrix": "-",
    "controller.feedforward": "-",
    "controller.feedforward_model": "-",
    "controller.feedforward_max_missing": "frames",
    "controller.feedforward_accel_px_s2": "px/s (velocity model), px/s^2 (acceleration model)",
    "sensor.depth_noise_k_per_m": "1/m",
    "controller.feedforward_significance": "-",
    "controller.propagate_depth": "-",
    "controller.ibvs_adaptive": "-",
    "controller.ibvs_limit_accel": "-",
    "ik.manipulability_weight": "-",
    "ik.manipulability_threshold": "-",
    "ik.manipulability_floor": "-",
    "ik.damping": "-",
    "ik.damping_max": "-",
    "ik.position_limit_gain": "-",
    "ik.solver": "-",
    "stall.limited_fraction": "-",
}

_UNIT = re.compile(
    r"\((?P<unit>m|px|s|deg|rad|m/s|rad/s|m/s\^2|rad/s\^2|1/px\^2|px/s|px/s\^2|1/s|"
    r"1/\(s px\)|cost per px|cost per px\^2|px/s for the velocity model, px/s\^2 for the "
    r"acceleration model|dimensionless|same units as ``lam``)(?:[,;][^)]*)?\)"
)


def docstring_attributes(cls: type) -> dict[str, str]:
    """The ``Attributes:`` entries of a class docstring (Google style), joined to one line."""
    doc = cls.__doc__ or ""
    lines = doc.expandtabs().splitlines()
    out: dict[str, str] = {}
    inside, indent, entry_indent, name = False, 0, 0, None
    for line in lines:
        stripped = line.strip()
        if stripped == "Attributes:":
            inside, indent = True, len(line) - len(line.lstrip())
            continue
        if not inside:
            continue
        if not stripped:
            continue
        lead = len(line) - len(line.lstrip())
        if lead <= indent:
            break
        m = re.match(r"(\w+): (.*)", stripped)
        if m and (name is None or lead <= entry_indent):
            name, entry_indent = m.group(1), lead
            out[name] = m.group(2)
        elif name is not None:
            out[name] += " " + stripped
    return out


def _toml(value: Any) -> str:
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _type_name(value: Any, key: str) -> str:
    if key == "controller.feedforward":
        return '"auto" or bool'
    if key in NONE_TYPES:
        return NONE_TYPES[key]
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, str):
        return "string"
    if isinstance(value, tuple):
        inner = "int" if all(isinstance(v, int) for v in value) else "float"
        return f"{len(value)} {inner}s"
    if isinstance(value, int):
        return "int"
    return "float"


#: The types of the keys whose default is to be absent.
NONE_TYPES = {"camera.frame_rate_hz": "float", "calibration.distortion": "5 floats"}

#: Units that a key's name ends in.
_SUFFIX_UNITS = (("_m_s", "m/s"), ("_deg", "deg"), ("_px", "px"), ("_m", "m"), ("_s", "s"))


def _unit(key: str, text: str) -> str:
    """A key's unit: an override, else its name's suffix, else its docstring's."""
    if key in UNIT_OVERRIDES:
        return UNIT_OVERRIDES[key]
    for suffix, unit in _SUFFIX_UNITS:
        if key.endswith(suffix):
            return unit
    m = _UNIT.search(text)
    if m is None:
        raise SystemExit(f"docs_tables: no unit for {key!r}; add it to UNIT_OVERRIDES")
    unit = m.group("unit")
    return {"same units as ``lam``": "as tracking_gain", "dimensionless": "-"}.get(unit, unit)


def _md(text: str) -> str:
    """Docstring text as a table cell: reST literals to code, no table-breaking pipes.

    A code span with a pipe becomes an HTML ``<code>`` element (a table would split the
    span there, and an escaped pipe inside a span shows its backslash).
    """
    text = re.sub(r":(?:func|class|mod|data|attr|meth):`~?([^`]+)`", r"`\1`", text)
    parts = text.replace("``", "`").split("`")
    for i, part in enumerate(parts):
        if i % 2 == 0:  # outside code spans
            parts[i] = html.escape(part, quote=False).replace("*", "\\*").replace("|", "\\|")
        elif "|" in part:
            parts[i] = "<code>" + html.escape(part, quote=False).replace("|", "&#124;") + "</code>"
        else:
            parts[i] = f"`{part}`"
    return "".join(parts)


#: The keys outside the config dataclasses: (key, type, default, unit, meaning).
TOP_ROWS: tuple[tuple[str, str, str, str, str], ...] = (
    ("name", "string", "the file name", "-", "Name in tables, JSON, recordings and file names."),
    ("description", "string", '""', "-", "One line shown by `ibvs-sim scenarios`."),
    ("duration_s", "float", "12.0", "s", "Simulated time of an episode, at most 3600 s."),
    ("seed", "int", "0", "-", "Sensor-noise seed (`--seed` overrides it)."),
    (
        "features.initial_px",
        "4 x [u, v]",
        "required",
        "px",
        "Corners p1..p4 (the upright tag's bottom-right, top-right, top-left, bottom-left) "
        "seen at t = 0; the arm's start is derived from them.",
    ),
    (
        "features.desired_px",
        "4 x [u, v]",
        "required",
        "px",
        "The goal: the same corners where the camera should see them, inside the output bounds.",
    ),
)


def scenario_sections() -> list[tuple[str, type, str]]:
    """(section, dataclass, what it is) of every ``[table]`` of a scenario file."""
    from ibvs_sim.control.config import ControllerConfig
    from ibvs_sim.experiment.scenario import RobotConfig, SensorConfig, TargetConfig
    from ibvs_sim.experiment.stall import StallConfig
    from ibvs_sim.experiment.target_motion import TargetMotionConfig
    from ibvs_sim.sensor.camera_config import CalibrationConfig, CameraConfig, DepthConfig
    from ibvs_sim.sim.ik import IkConfig

    return [
        ("target", TargetConfig, "where the tag is"),
        ("target.motion", TargetMotionConfig, "how the tag moves (static by default)"),
        ("sensor", SensorConfig, "how the features are measured"),
        ("robot", RobotConfig, "the arm's start"),
        ("controller", ControllerConfig, "every controller's parameters"),
        ("ik", IkConfig, "the inverse kinematics"),
        ("stall", StallConfig, "when a run counts as stalled"),
        ("camera", CameraConfig, "the true camera (ideal unless set)"),
        ("camera.depth", DepthConfig, "the depth image"),
        ("calibration", CalibrationConfig, "what the detector, the controller and the IK believe"),
    ]


def scenario_key_rows() -> list[tuple[str, str, str, str, str]]:
    """Every key of a scenario file: (dotted key, type, default, unit, meaning)."""
    rows = list(TOP_ROWS)
    for section, cls, _ in scenario_sections():
        docs = docstring_attributes(cls)
        default = cls()
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(getattr(default, f.name)):
                continue  # a sub-table, listed as its own section
            key = f"{section}.{f.name}"
            if f.name not in docs:
                raise SystemExit(f"docs_tables: {cls.__name__}.{f.name} has no docstring entry")
            value = getattr(default, f.name)
            meaning = docs[f.name].replace("the module docstring", f"`{cls.__module__}`")
            rows.append(
                (key, _type_name(value, key), _toml(value), _unit(key, docs[f.name]), meaning)
            )
    return rows


def scenario_keys_markdown() -> str:
    """The ``scenario-keys`` table: one per section."""
    rows = scenario_key_rows()
    titles = {"": "top level and `[features]`"}
    titles.update({s: f"`[{s}]`: {what}" for s, _, what in scenario_sections()})
    out: list[str] = []
    for section, title in titles.items():
        mine = [r for r in rows if _section_of(r[0]) == section]
        out += [f"### {title}", ""]
        out += ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
        for key, typ, default, unit, meaning in mine:
            name = key.split(".")[-1] if section else key
            plain = ("required", "the file name", "unset")
            cell = f"`{default}`" if default not in plain else default
            out.append(f"| `{name}` | {typ} | {cell} | {unit} | {_md(meaning)} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _section_of(key: str) -> str:
    if key.startswith("features.") or "." not in key:
        return ""
    return key.rsplit(".", 1)[0]


# ----------------------------------------------------------------------------- the CLI


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _subcommand_help(parser: argparse.ArgumentParser) -> dict[str, str]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {a.dest: a.help or "" for a in action._choices_actions}


def _option_cell(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"`{action.metavar or action.dest}`"
    flag = action.option_strings[-1]
    if action.nargs == 0:
        return f"`{flag}`"
    if action.choices:
        meta = "{" + ",".join(action.choices) + "}"
    else:
        meta = action.metavar or action.dest.upper()
    if action.nargs in ("+", "*"):
        meta = f"{meta} ..."
    return f"`{flag} {meta}`"


def _description_markdown(text: str) -> list[str]:
    """A subcommand's description as Markdown lines: its text as one paragraph, and each
    indented ``  NAME  what it is`` line (e.g. ``sweep``'s built-in specs) as a list item."""
    out: list[str] = []
    words: list[str] = []
    items: list[str] = []
    for line in text.splitlines():
        m = re.match(r"\s{2,}(\S+)\s{2,}(.*)", line)
        if m:
            items.append(f"- `{m.group(1)}`: {_md(m.group(2))}")
        else:
            words += line.split()
    if words:
        out += [_md(" ".join(words)), ""]
    if items:
        out += [*items, ""]
    return out


def cli_markdown() -> str:
    """The ``cli`` reference: every subcommand, its usage and every option."""
    os.environ["COLUMNS"] = USAGE_COLUMNS
    from ibvs_sim.cli.main import build_parser

    parser = build_parser()
    helps = _subcommand_help(parser)
    subs = _subparsers(parser)
    out = ["| command | what it does |", "|---|---|"]
    out += [f"| [`ibvs-sim {n}`](#ibvs-sim-{n}) | {_md(helps.get(n, ''))} |" for n in subs]
    out.append("")
    for name, sub in subs.items():
        out += [f"### `ibvs-sim {name}`", ""]
        if helps.get(name):
            out += [_md(helps[name][0].upper() + helps[name][1:]) + ".", ""]
        if sub.description:
            out += _description_markdown(sub.description)
        out += ["```text", sub.format_usage().strip(), "```", ""]
        rows = [a for a in sub._actions if not isinstance(a, argparse._HelpAction)]
        if rows:
            out += ["| argument | what it is |", "|---|---|"]
            fmt = sub._get_formatter()  # expands %(default)s and %% as --help does
            out += [f"| {_option_cell(a)} | {_md(fmt._expand_help(a))} |" for a in rows]
            out.append("")
    return "\n".join(out).rstrip() + "\n"


# ----------------------------------------------------------------------------- the pages

#: Generated block -> (page, function that writes it).
BLOCKS = {
    "scenario-keys": ("scenarios.md", scenario_keys_markdown),
    "cli": ("cli.md", cli_markdown),
}
_BEGIN = "<!-- generated: {name} (python tools/docs_tables.py); do not edit by hand -->"
_END = "<!-- end generated: {name} -->"


def updated(text: str, name: str, body: str) -> str:
    """``text`` with the block ``name`` replaced by ``body``."""
    begin, end = _BEGIN.format(name=name), _END.format(name=name)
    if begin not in text or end not in text:
        raise SystemExit(f"docs_tables: the page has no block {name!r} ({begin} ... {end})")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n\n{body}\n{end}{tail}"


def stale_blocks() -> list[str]:
    """The generated blocks whose page does not hold what the code gives now."""
    stale = []
    for name, (page, make) in BLOCKS.items():
        text = (DOCS / page).read_text()
        if updated(text, name, make()) != text:
            stale.append(f"{page}: {name}")
    return stale


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a table is stale")
    args = ap.parse_args(argv)
    if args.check:
        stale = stale_blocks()
        for s in stale:
            print(f"stale: {s} (run: python tools/docs_tables.py)")
        return 1 if stale else 0
    for name, (page, make) in BLOCKS.items():
        path = DOCS / page
        path.write_text(updated(path.read_text(), name, make()))
        print(f"wrote {path.relative_to(ROOT)}: {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
