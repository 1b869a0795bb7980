"""Argument types shared by the ``ibvs-sim`` subcommands (each error names the valid values)."""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: Help text of every option that takes a controller spec.
CONTROLLER_SPEC_HELP = (
    "fampc, mpc-l, mpc-h, ibvs, nmpc, package.module:ClassName or an entry-point name "
    "of the group ibvs_sim.controllers"
)


#: The errors of outside controllers met while the command line was read (their module
#: failed to import), for ``--traceback`` (argparse keeps only the message).
PARSE_FAILURES: list[BaseException] = []


def controller_spec(value: str) -> str:
    """A controller spec (:func:`ibvs_sim.control.resolve_controller`) in canonical form.

    The module is imported and the class checked when the command line is read, so a bad
    spec fails before any work; the spec string itself is what the jobs get.
    """
    from ibvs_sim.control import resolve_controller
    from ibvs_sim.core.errors import ConfigError, ControllerError

    try:
        return resolve_controller(value).spec
    except ConfigError as exc:
        if isinstance(exc, ControllerError):
            PARSE_FAILURES.append(exc)
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_controller_set(parser: argparse.ArgumentParser, default: Sequence[str]) -> None:
    """``--controllers SPEC ...`` (the set, replacing ``default``) and ``--controller SPEC``
    (repeatable: one more controller); :func:`controller_set` reads them back."""
    parser.add_argument(
        "--controllers",
        nargs="+",
        type=controller_spec,
        default=None,
        metavar="SPEC",
        help=f"the controllers to run (default: {' '.join(default)}); each is "
        + CONTROLLER_SPEC_HELP,
    )
    parser.add_argument(
        "--controller",
        action="append",
        type=controller_spec,
        default=[],
        metavar="SPEC",
        help="add one controller to that set (repeatable)",
    )
    parser.set_defaults(default_controllers=list(default))


def controller_set(args: argparse.Namespace) -> list[str]:
    """The specs of :func:`add_controller_set`: the set, then the added ones."""
    base = args.controllers if args.controllers is not None else args.default_controllers
    return [*base, *args.controller]


def _number(value: str, kind: type) -> float:
    try:
        return kind(value)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"{value!r} is not {what}") from None


def positive_float(value: str) -> float:
    """A finite number > 0 (e.g. a duration in seconds)."""
    v = _number(value, float)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{value!r} must be a positive number")
    return v


def duration(value: str) -> float:
    """A run length in seconds: > 0 and at most an hour of simulated time
    (:data:`ibvs_sim.experiment.scenario.MAX_DURATION_S`)."""
    from ibvs_sim.experiment.scenario import MAX_DURATION_S

    v = positive_float(value)
    if v > MAX_DURATION_S:
        raise argparse.ArgumentTypeError(
            f"{value!r} s is longer than the longest run, {MAX_DURATION_S:g} s (the "
            "trajectory is kept in memory)"
        )
    return v


def nonneg_float(value: str) -> float:
    """A finite number >= 0 (e.g. a start time in seconds)."""
    v = _number(value, float)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{value!r} must be a number >= 0")
    return v


def positive_int(value: str) -> int:
    """An integer >= 1 (a count)."""
    v = int(_number(value, int))
    if v < 1:
        raise argparse.ArgumentTypeError(f"{value!r} must be an integer >= 1")
    return v


def seed(value: str) -> int:
    """An integer >= 0 (a random seed)."""
    v = int(_number(value, int))
    if v < 0:
        raise argparse.ArgumentTypeError(f"{value!r} must be an integer >= 0")
    return v


def _writable_folder(folder: Path) -> str | None:
    """Why no file can be created in the existing folder ``folder``, or None."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return f"cannot write in {str(folder)!r} ({exc.strerror or exc})"
    return None


def output_dir(value: str) -> str:
    """A folder to write into: an existing writable folder, or one that can be created.

    Checked when the command line is read, so a bad path fails before any work.
    """
    p = Path(value)
    if p.exists():
        if not p.is_dir():
            raise argparse.ArgumentTypeError(f"{value!r} is a file, not a folder")
        why = _writable_folder(p)
    else:
        parent = next(a for a in p.absolute().parents if a.exists())
        if not parent.is_dir():
            raise argparse.ArgumentTypeError(
                f"cannot create folder {value!r}: {str(parent)!r} is a file, not a folder"
            )
        why = _writable_folder(parent)
    if why:
        raise argparse.ArgumentTypeError(f"{value!r}: {why}")
    return value


def _output_file(value: str, suffix: str | None) -> str:
    p = Path(value)
    if suffix is not None and p.suffix != suffix:
        raise argparse.ArgumentTypeError(f"{value!r} must end in {suffix}")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{value!r} is a folder; give a file name")
    folder = p.absolute().parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{value!r}: folder {str(folder)!r} does not exist")
    why = _writable_folder(folder)
    if why is None and p.exists() and not os.access(p, os.W_OK):
        why = "the file exists and is not writable"
    if why:
        raise argparse.ArgumentTypeError(f"{value!r}: {why}")
    return value


def output_file(value: str) -> str:
    """A file to write: not a folder, in an existing writable folder."""
    return _output_file(value, None)


def output_npz(value: str) -> str:
    """An ``.npz`` file to write (see :func:`output_file`)."""
    return _output_file(value, ".npz")


def output_rrd(value: str) -> str:
    """An ``.rrd`` recording to write (see :func:`output_file`)."""
    return _output_file(value, ".rrd")


def add_output_dir(parser: argparse.ArgumentParser, flag: str, help: str) -> None:
    """An optional output folder ``flag DIR`` (checked by :func:`output_dir` before work)."""
    parser.add_argument(flag, type=output_dir, default=None, metavar="DIR", help=help)


def add_seeds_and_reference(parser: argparse.ArgumentParser, seeds_help: str) -> None:
    """Add ``--seeds N`` and ``--reference SPEC`` (the paired tests' reference controller)."""
    parser.add_argument("--seeds", type=positive_int, default=None, metavar="N", help=seeds_help)
    parser.add_argument(
        "--reference",
        type=controller_spec,
        default=None,
        metavar="SPEC",
        help="with --seeds: the controller the others are paired with (default: fampc, or "
        "the first controller where fampc is not run)",
    )


#: The paired tests' reference when ``--reference`` is not given and it is run.
DEFAULT_REFERENCE = "fampc"


def reference_spec(args: argparse.Namespace, specs: list[str]) -> str:
    """``--reference``, or its default among the run controllers' ``specs``: fampc, else
    the first one."""
    if args.reference is not None:
        return str(args.reference)
    return DEFAULT_REFERENCE if DEFAULT_REFERENCE in specs else specs[0]


def print_report(args: argparse.Namespace, info: Any, text: str) -> int:
    """Print ``info`` as one JSON object (``--json``) or ``text`` and the plots folder; 0."""
    if args.json:
        print(json.dumps(info))
    else:
        print(text)
        if getattr(args, "plots", None):
            print(f"plots: {args.plots}")
    return 0


def add_json_and_plots(
    parser: argparse.ArgumentParser,
    plots_help: str,
    json_help: str = "print one JSON object on stdout",
) -> None:
    """The ``--json`` switch and the ``--plots DIR`` folder most commands take."""
    parser.add_argument("--json", action="store_true", help=json_help)
    add_output_dir(parser, "--plots", plots_help)


#: What a parser or a mutually exclusive group of it takes (``add_argument``).
ArgumentTarget = argparse.ArgumentParser | argparse._ActionsContainer


def add_workers(parser: ArgumentTarget, help: str, metavar: str = "N") -> None:
    """``--workers N``: a pool of N processes."""
    parser.add_argument("--workers", type=positive_int, default=None, metavar=metavar, help=help)


def add_duration(parser: ArgumentTarget, help: str = "simulated seconds") -> None:
    """``--duration S``: the run length, at least one period (checked on use)."""
    parser.add_argument("--duration", type=duration, default=None, help=help)


def add_seed(parser: ArgumentTarget, help: str) -> None:
    """``--seed N``: the sensor-noise seed."""
    parser.add_argument("--seed", type=seed, default=None, help=help)


def add_oracle(parser: ArgumentTarget) -> None:
    """``--oracle``: exact projected features instead of rendering."""
    parser.add_argument(
        "--oracle", action="store_true", help="exact projected features instead of rendering"
    )


def add_save_npz(parser: ArgumentTarget, help: str) -> None:
    """``--save FILE.npz`` (checked writable before work)."""
    parser.add_argument("--save", type=output_npz, default=None, metavar="FILE.npz", help=help)


def add_controller(parser: ArgumentTarget, default: str, help: str | None = None) -> None:
    """``--controller SPEC``: one controller (see :data:`CONTROLLER_SPEC_HELP`)."""
    parser.add_argument(
        "--controller",
        type=controller_spec,
        default=default,
        metavar="SPEC",
        help=help or f"{CONTROLLER_SPEC_HELP} (default: {default})",
    )


def robot_name(value: str) -> str:
    """A shipped robot's name (a key of :data:`ibvs_sim.sim.robots.ROBOTS`)."""
    from ibvs_sim.sim.robots import ROBOTS

    if value not in ROBOTS:
        raise argparse.ArgumentTypeError(f"robot {value!r} is unknown; valid: {', '.join(ROBOTS)}")
    return value


#: The shipped robots' names, for the help text without importing the simulator
#: (``ibvs_sim.sim.robots.ROBOTS`` has them; a test keeps the two the same).
ROBOT_NAMES = ("ur3", "ur5e", "panda")


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    """``--robot NAME``: the scenario on that arm instead of its own, with the arm's default
    set-up where the scenario has its robot's (:func:`ibvs_sim.experiment.scenario.with_robot`)."""
    parser.add_argument(
        "--robot",
        type=robot_name,
        default=None,
        metavar="NAME",
        help=f"run on this arm instead of the scenario's ({', '.join(ROBOT_NAMES)}), "
        "with its own default set-up",
    )


#: The camera profiles' names (``ibvs_sim.sensor.camera_config.PROFILE_NAMES``; a test keeps
#: the two the same), for the help text without importing the simulator.
CAMERA_PROFILES = ("ideal", "realsense")


def camera_profile(value: str) -> str:
    """A camera profile's name."""
    if value not in CAMERA_PROFILES:
        raise argparse.ArgumentTypeError(
            f"camera profile {value!r} is unknown; valid: {', '.join(CAMERA_PROFILES)}"
        )
    return value


def add_camera_option(parser: argparse.ArgumentParser) -> None:
    """``--camera PROFILE``: the scenario with that camera instead of its ``[camera]``."""
    parser.add_argument(
        "--camera",
        type=camera_profile,
        default=None,
        metavar="PROFILE",
        help=f"run with this camera profile ({', '.join(CAMERA_PROFILES)}) instead of the "
        "scenario's [camera] (with the rendered source)",
    )
