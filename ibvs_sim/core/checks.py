"""One-line checks of a settings record's numeric fields.

Every settings dataclass validates itself in ``__post_init__``; the common rules (a
finite number at least 0, a positive number, a fraction, a positive integer) are here
once, with one wording::

    check_fields("stall", self, ("window_s", "converged_px"), "> 0")
    # ConfigError: stall.window_s=-1.0 must be a positive number
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

from ibvs_sim.core.errors import ConfigError

#: Rule name -> (test of a finite real number, what the message says it must be).
RULES: dict[str, tuple[Callable[[float], bool], str]] = {
    ">= 0": (lambda v: v >= 0, "a finite number >= 0"),
    "> 0": (lambda v: v > 0, "a positive number"),
    "[0, 1)": (lambda v: 0 <= v < 1, "in [0, 1)"),
    "[0, 1]": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "(0, 1]": (lambda v: 0 < v <= 1, "in (0, 1]"),
    "int >= 1": (lambda v: int(v) == v and v >= 1, "a positive integer"),
}


def _is_real(v: Any) -> bool:
    """A finite int or float (numpy's included), not a bool."""
    if isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except TypeError:
        return False


def check_fields(owner: str, obj: Any, names: Iterable[str], rule: str) -> None:
    """Raise :class:`ConfigError` at the first field of ``obj`` that breaks ``rule``.

    Args:
        owner: The prefix of the message (a scenario table or a class name).
        obj: The record whose attributes are checked.
        names: The attribute names.
        rule: One of :data:`RULES` (e.g. ``">= 0"``, ``"[0, 1)"``).

    Raises:
        ConfigError: ``"{owner}.{name}={value!r} must be {what}"``; a value that is not a
            finite real number breaks every rule.
    """
    test, what = RULES[rule]
    for name in names:
        v = getattr(obj, name)
        if not (_is_real(v) and test(v)):
            raise ConfigError(f"{owner}.{name}={v!r} must be {what}")
