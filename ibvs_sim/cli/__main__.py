"""``python -m ibvs_sim.cli``: the ``ibvs-sim`` command."""

from __future__ import annotations

import sys

from ibvs_sim.cli.main import main

sys.exit(main())
