"""Subcommands of ``ibvs-sim`` that live in their own modules (see ``cli.EXTRA_COMMANDS``)."""
