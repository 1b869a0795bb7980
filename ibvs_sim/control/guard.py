"""Calling a controller from the loop: its failures as one line naming it.

The closed loop, the gymnasium environment and the benchmarks call a controller's
``reset()`` and ``step(...)`` through :func:`checked_reset` and :func:`checked_step`:

* an exception raised by a controller from outside the package (any class not defined
  in ``ibvs_sim``) becomes a :class:`~ibvs_sim.core.errors.ControllerError` naming the
  controller, the method and the exception (type and message), with the original
  exception as its ``__cause__`` (``ibvs-sim --traceback`` prints its traceback); the
  package's own controllers raise as they are;
* a ``step`` result that is not a :class:`~ibvs_sim.control.types.ControlOutput` with a
  twist of 6 finite numbers is refused, saying what was returned.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ibvs_sim.control.types import ControlOutput
from ibvs_sim.core.errors import ControllerError

#: What the one-line messages suggest to see the controller's own traceback.
TRACEBACK_HINT = "--traceback or IBVS_SIM_TRACEBACK=1 shows where"
_MAX_MESSAGE = 300


def is_outside(controller: Any) -> bool:
    """Whether ``controller`` (an instance) is defined outside the ``ibvs_sim`` package."""
    module = getattr(type(controller), "__module__", "") or ""
    return module != "ibvs_sim" and not module.startswith("ibvs_sim.")


def controller_label(controller: Any, name: str) -> str:
    """``'name' (module:Class)``: the display name and where the class lives."""
    cls = type(controller)
    return f"{name!r} ({cls.__module__}:{cls.__qualname__})"


def exception_text(exc: BaseException) -> str:
    """``Type: message`` on one line (shortened to a few hundred characters)."""
    msg = " ".join(str(exc).split())
    if len(msg) > _MAX_MESSAGE:
        msg = msg[: _MAX_MESSAGE - 3] + "..."
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def call_failed(controller: Any, name: str, method: str, exc: Exception) -> ControllerError:
    """The one-line error for ``method`` (e.g. "step()") of a controller having raised ``exc``."""
    return ControllerError(
        f"controller {controller_label(controller, name)}: {method} raised "
        f"{exception_text(exc)} ({TRACEBACK_HINT})"
    )


def describe(value: Any) -> str:
    """A short description of a value by its type and size (never its whole contents)."""
    if value is None:
        return "None"
    if isinstance(value, np.ndarray):
        return f"ndarray of shape {value.shape}"
    if isinstance(value, (list, tuple)):
        return f"{type(value).__name__} of {len(value)} items"
    if isinstance(value, (str, bytes)):
        text = repr(value)
        return f"{type(value).__name__} {text if len(text) <= 40 else text[:37] + '...'}"
    return type(value).__name__


def twist_problem(twist: Any) -> str | None:
    """Why ``twist`` is not 6 finite numbers (m/s, rad/s), or None when it is."""
    try:
        u = np.asarray(twist, dtype=float)
    except (TypeError, ValueError):
        return f"a twist that is a {describe(twist)}, not numbers"
    if u.shape != (6,):
        if u.ndim == 1:
            return f"a twist of {u.size} numbers, expected 6"
        return f"a twist of shape {u.shape}, expected 6 numbers"
    if not np.isfinite(u).all():
        bad = ", ".join(f"{x:.3g}" for x in u)
        return f"a twist with non-finite values [{bad}]"
    return None


def check_output(out: Any, controller: Any, name: str) -> ControlOutput:
    """``out`` if it is a :class:`ControlOutput` with a twist of 6 finite numbers.

    Raises:
        ControllerError: Naming the controller and what ``step()`` returned.
    """
    if not isinstance(out, ControlOutput):
        why = f"{describe(out)}, expected a ControlOutput"
    else:
        problem = twist_problem(out.twist)
        if problem is None:
            return out
        why = f"a ControlOutput with {problem}"
    raise ControllerError(f"controller {controller_label(controller, name)}: step() returned {why}")


def checked_step(
    controller: Any,
    name: str,
    features: ArrayLike,
    depths: ArrayLike,
    desired: ArrayLike,
    arm: Any = None,
) -> ControlOutput:
    """``controller.step(features, depths, desired[, arm=arm])``, checked.

    Args:
        controller: The controller.
        name: Its display name.
        features: Measured features (N, 2), px (NaN where lost).
        depths: Measured depths (N,), m.
        desired: Desired features (N, 2), px.
        arm: Passed as ``arm=`` when not None (controllers that want the arm).

    Raises:
        ControllerError: An outside controller's ``step`` raised, or the result is not a
            usable command.
    """
    try:
        if arm is None:
            out = controller.step(features, depths, desired)
        else:
            out = controller.step(features, depths, desired, arm=arm)
    except Exception as exc:
        if not is_outside(controller):
            raise
        raise call_failed(controller, name, "step()", exc) from exc
    return check_output(out, controller, name)


def checked_reset(controller: Any, name: str) -> None:
    """``controller.reset()``; an outside controller's exception as a :class:`ControllerError`."""
    try:
        controller.reset()
    except Exception as exc:
        if not is_outside(controller):
            raise
        raise call_failed(controller, name, "reset()", exc) from exc


__all__ = [
    "TRACEBACK_HINT",
    "call_failed",
    "check_output",
    "checked_reset",
    "checked_step",
    "controller_label",
    "describe",
    "exception_text",
    "is_outside",
    "twist_problem",
]
