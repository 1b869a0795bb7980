"""``ibvs-sim scenarios``: the built-in scenarios and their descriptions."""

from __future__ import annotations

import argparse
from typing import Any


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ibvs_sim.experiment.scenario import builtin_scenarios, load_scenario

    for name, path in builtin_scenarios().items():
        print(f"{name:<12} {load_scenario(path).description}")
    return 0


def register(sub: Any) -> None:
    """Add ``scenarios`` to the ``ibvs-sim`` subcommands."""
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)
