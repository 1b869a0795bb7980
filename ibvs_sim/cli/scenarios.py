"""``ibvs-sim scenarios``: the built-in scenarios, suite tasks and sweep specs, their
descriptions and files; ``--show NAME`` prints one file to copy and edit."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

HELP = """\
List every file that runs by name: the scenarios ('ibvs-sim run NAME'), the generality
suite's tasks (run by name too, or all at once by 'ibvs-sim suite'; a task whose name a
scenario already has is 'suite/NAME') and the sweep specs ('ibvs-sim sweep NAME'), with
their descriptions and files. '--show NAME' prints a file's text: redirect it into a file
of your own to start from it ('ibvs-sim scenarios --show test1 > mine.toml')."""

#: Groups of the listing: key, heading, the command that takes the name.
GROUPS = (
    ("scenario", "scenarios", "ibvs-sim run NAME"),
    ("suite", "suite tasks", "ibvs-sim run NAME, or all of them: ibvs-sim suite"),
    ("sweep", "sweep specs", "ibvs-sim sweep NAME"),
)


def entries() -> list[dict[str, str]]:
    """Every named file: ``{"name", "group", "description", "file"}``, in listing order."""
    from ibvs_sim.core.errors import ConfigError
    from ibvs_sim.experiment.scenario import scenario_listing
    from ibvs_sim.sweep.spec import builtin_sweeps
    from ibvs_sim.utils.toml_files import parse_toml, read_text

    named = [*scenario_listing(), *((n, p, "sweep") for n, p in builtin_sweeps().items())]
    out = []
    for name, path, group in named:
        try:
            raw = parse_toml(read_text(path, "built-in", ConfigError), str(path), ConfigError)
            desc = raw.get("description", "")
        except ConfigError:
            desc = ""
        out.append({"name": name, "group": group, "description": str(desc), "file": str(path)})
    return out


def _show(name: str, listing: list[dict[str, str]]) -> int:
    from ibvs_sim.core.errors import ScenarioError
    from ibvs_sim.experiment.scenario import resolve_scenario_path

    files = {e["name"]: e["file"] for e in listing if e["group"] != "sweep"}
    sweeps = {e["name"]: e["file"] for e in listing if e["group"] == "sweep"}
    if name in files and name in sweeps:  # not so today; refuse rather than pick one
        raise ScenarioError(
            f"{name!r} is both a scenario and a sweep spec; the files are {files[name]} "
            f"and {sweeps[name]}"
        )
    if name in sweeps:
        path = Path(sweeps[name])
    else:
        path = resolve_scenario_path(name)  # also suite/NAME; an unknown name says so
        if str(path) not in files.values():
            raise ScenarioError(
                f"--show takes a built-in name ('ibvs-sim scenarios' lists them), not the "
                f"path {name!r}"
            )
    sys.stdout.write(path.read_text(encoding="utf-8"))
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    listing = entries()
    if args.show is not None:
        return _show(args.show, listing)
    if args.json:
        print(json.dumps(listing))
        return 0
    width = max(len(e["name"]) for e in listing)
    for key, heading, usage in GROUPS:
        group = [e for e in listing if e["group"] == key]
        if not group:
            continue
        folder = Path(group[0]["file"]).parent
        files = [Path(e["file"]).name for e in group]
        fw = max(len(f) for f in files)
        print(f"{heading} ({usage}), files in {folder}:")
        for e, file in zip(group, files, strict=True):
            print(f"  {e['name']:<{width}}  {file:<{fw}}  {e['description']}")
    print("'ibvs-sim scenarios --show NAME > mine.toml' copies one to edit.")
    return 0


def register(sub: Any) -> None:
    """Add ``scenarios`` to the ``ibvs-sim`` subcommands."""
    p = sub.add_parser("scenarios", help="list the built-in scenarios, suite tasks and sweep specs")
    p.description = HELP
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "--json", action="store_true", help="one JSON list of {name, group, description, file}"
    )
    p.add_argument("--show", default=None, metavar="NAME", help="print the file of a built-in name")
    p.set_defaults(func=_cmd_scenarios)
