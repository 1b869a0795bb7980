"""The ``ibvs-sim`` command line.

Every failure a user can cause (a bad flag, an unknown name, an invalid scenario, no GL
backend, an exception in an outside controller) ends with one line on stderr,
``ibvs-sim: error: ...``, and exit status 2. ``--traceback`` (before or after the
subcommand) or the environment variable ``IBVS_SIM_TRACEBACK=1`` prints the Python
traceback above that line: for an outside controller's exception, the controller's own.
Ctrl-C ends a command with status 130, SIGTERM (``timeout``, batch schedulers) with 143;
both close open recordings with their status "interrupted".
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Callable, Sequence

from ibvs_sim import __version__
from ibvs_sim.cli.args import PARSE_FAILURES
from ibvs_sim.core.errors import IbvsSimError
from ibvs_sim.utils.signals import EXIT_SIGTERM, Terminated, sigterm_as_interrupt

EXIT_USAGE = 2
#: Environment variable that turns ``--traceback`` on ("1", "true", "yes").
TRACEBACK_ENV = "IBVS_SIM_TRACEBACK"
_TRACEBACK_HELP = (
    "on an error, also print the Python traceback (an outside controller's own); "
    f"or set {TRACEBACK_ENV}=1"
)

#: The subcommand modules, in the order ``--help`` lists them: each has
#: ``register(subparsers)``, which adds its parser and sets ``func`` (taking the parsed
#: namespace, returning the exit status).
COMMANDS: tuple[str, ...] = (
    "ibvs_sim.cli.run",
    "ibvs_sim.cli.compare",
    "ibvs_sim.cli.scenarios",
    "ibvs_sim.cli.sweep",
    "ibvs_sim.cli.replay",
    "ibvs_sim.cli.bench",
    "ibvs_sim.cli.track",
    "ibvs_sim.cli.workspace",
    "ibvs_sim.cli.suite",
    "ibvs_sim.cli.render",
)


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line (no usage dump) and exit status 2."""

    #: Whether ``--traceback`` is on for this command line (set by :func:`main`).
    traceback_wanted = False

    def error(self, message: str) -> None:  # type: ignore[override]
        if self.traceback_wanted and PARSE_FAILURES:  # an outside module failed to import
            _print_traceback(PARSE_FAILURES[-1])
        sys.stderr.write(f"ibvs-sim: error: {message} (see 'ibvs-sim --help')\n")
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (one subcommand per job)."""
    parser = _Parser(
        prog="ibvs-sim",
        description="Image-based visual servoing of a simulated robot arm with fuzzy adaptive MPC.",
    )
    parser.add_argument("--version", action="version", version=f"ibvs-sim {__version__}")
    parser.add_argument("--traceback", action="store_true", help=_TRACEBACK_HELP)
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    for p in sub.choices.values():  # also after the subcommand; unset, it keeps the global
        p.add_argument(
            "--traceback", action="store_true", default=argparse.SUPPRESS, help=_TRACEBACK_HELP
        )

    return parser


def _wants_traceback(args: argparse.Namespace | None) -> bool:
    """Whether ``--traceback`` was given or :data:`TRACEBACK_ENV` is set to a true value."""
    env = os.environ.get(TRACEBACK_ENV, "").strip().lower()
    return bool(getattr(args, "traceback", False)) or env in ("1", "true", "yes", "on")


def _print_traceback(exc: BaseException) -> None:
    """The traceback behind an error: its cause's (e.g. a controller's own) when it has one."""
    cause = exc.__cause__ if exc.__cause__ is not None else exc
    traceback.print_exception(cause, file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    try:
        parser = build_parser()  # imports no simulator, solver or vision library
    except IbvsSimError as exc:
        if _wants_traceback(None):
            _print_traceback(exc)
        sys.stderr.write(f"ibvs-sim: error: {exc}\n")
        return EXIT_USAGE
    PARSE_FAILURES.clear()
    words = sys.argv[1:] if argv is None else list(argv)
    _Parser.traceback_wanted = "--traceback" in words or _wants_traceback(None)
    args = None
    try:
        args = parser.parse_args(argv)  # --version and --help end here
        if args.command is None:  # the default job, with the global flags given
            args = parser.parse_args([*words, "run"])
        # MuJoCo first, through the package's GL guard: a broken backend is one line too
        # (a value's check may have imported it already, through the same guard).
        importlib.import_module("ibvs_sim.sim").backend.check_backend()
    except IbvsSimError as exc:
        if _wants_traceback(args):
            _print_traceback(exc)
        sys.stderr.write(f"ibvs-sim: error: {exc}\n")
        return EXIT_USAGE
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        with sigterm_as_interrupt():
            return func(args)
    except IbvsSimError as exc:
        message = str(exc)
        if _wants_traceback(args):
            _print_traceback(exc)
            from ibvs_sim.control.guard import TRACEBACK_HINT

            message = message.replace(f" ({TRACEBACK_HINT})", "")  # it was just shown
        sys.stderr.write(f"ibvs-sim: error: {message}\n")
        return EXIT_USAGE
    except Terminated:
        sys.stderr.write("ibvs-sim: terminated (SIGTERM)\n")
        return EXIT_SIGTERM
    except KeyboardInterrupt:
        sys.stderr.write("ibvs-sim: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader of our stdout went away (e.g. `| head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
