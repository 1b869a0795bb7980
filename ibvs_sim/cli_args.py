"""Argument types shared by the ``ibvs-sim`` subcommands (each error names the valid values)."""

from __future__ import annotations

import argparse
import math


def controller_name(value: str) -> str:
    """A controller name from :data:`ibvs_sim.control.CONTROLLER_NAMES` (case-insensitive)."""
    from ibvs_sim.control import CONTROLLER_NAMES

    key = value.strip().lower()
    if key not in CONTROLLER_NAMES:
        raise argparse.ArgumentTypeError(
            f"unknown controller {value!r}; valid: {', '.join(CONTROLLER_NAMES)}"
        )
    return key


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
