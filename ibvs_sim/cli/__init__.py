"""The ``ibvs-sim`` command line: :mod:`~ibvs_sim.cli.main` builds the parser and dispatches;
every subcommand is one module here.
"""

from __future__ import annotations

from ibvs_sim.cli.main import main

__all__ = ["main"]
