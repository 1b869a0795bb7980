"""The built-in controllers and what each can do: one registry, no name checks elsewhere.

Front ends (tables, figures, the bench, recordings) ask here for a controller's label,
colour and capabilities instead of comparing its name; an outside controller gets its
own name as label and a colour of its own (:func:`controller_style`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the registry itself imports no controller (the command line's help reads it)
    from ibvs_sim.control.config import ControllerConfig
    from ibvs_sim.core.camera import Intrinsics

Factory = Callable[["ControllerConfig", "Intrinsics"], Any]


@dataclass(frozen=True)
class ControllerInfo:
    """A built-in controller.

    Attributes:
        label: Display name in tables and legends.
        colour: Matplotlib colour of its lines and bars.
        description: One line on what it is.

    What a controller can do is its class's to say (``wants_arm``, ``uses_feedforward``,
    ``compensates_latency``, ``solves_online``, ``has_alpha_surface``; see
    :mod:`ibvs_sim.control.protocol`), for outside controllers as for these.
    """

    label: str
    colour: str
    description: str = ""


#: The package's controllers, in the order tables list them.
BUILTIN_CONTROLLERS: dict[str, ControllerInfo] = {
    "fampc": ControllerInfo("FAMPC", "tab:green", "linear MPC, fuzzy input weight (the paper's)"),
    "mpc-l": ControllerInfo("MPC-L", "tab:blue", "linear MPC, low fixed input weight"),
    "mpc-h": ControllerInfo("MPC-H", "tab:orange", "linear MPC, high fixed input weight"),
    "ibvs": ControllerInfo("classic IBVS", "tab:red", "the classic law -lambda L^+ e"),
    "nmpc": ControllerInfo("NMPC", "tab:purple", "nonlinear MPC (CasADi and IPOPT)"),
}
#: Controllers of ``compare``: the paper's three, then the classic law.
COMPARE_CONTROLLERS = ("mpc-l", "mpc-h", "fampc", "ibvs")
#: Controllers of a suite run unless others are named.
SUITE_CONTROLLERS = ("fampc", "mpc-l", "mpc-h", "nmpc")
#: Colours of outside controllers, in the order they appear.
_OUTSIDE_COLOURS = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


#: Where each built-in controller's constructor lives (module, attribute).
_FACTORIES = {
    "fampc": ("ibvs_sim.control.fampc", "FuzzyAdaptiveMPC"),
    "mpc-l": ("ibvs_sim.control.fampc", "mpc_low"),
    "mpc-h": ("ibvs_sim.control.fampc", "mpc_high"),
    "ibvs": ("ibvs_sim.control.ibvs", "ClassicIBVS"),
    "nmpc": ("ibvs_sim.control.nmpc", "NonlinearMPC"),
}


def builtin_factory(name: str) -> Factory:
    """The constructor of a built-in controller; only its own module is imported (the
    NMPC's brings CasADi, the linear MPCs' OSQP and DAQP)."""
    module, attr = _FACTORIES[name]
    return getattr(importlib.import_module(module), attr)


def controller_style(name: str, index: int = 0) -> tuple[str, str]:
    """``(label, colour)`` of a controller by its display name; an outside one gets its
    name and the ``index``-th spare colour."""
    info = BUILTIN_CONTROLLERS.get(name)
    if info is not None:
        return info.label, info.colour
    return name, _OUTSIDE_COLOURS[index % len(_OUTSIDE_COLOURS)]


__all__ = [
    "BUILTIN_CONTROLLERS",
    "COMPARE_CONTROLLERS",
    "SUITE_CONTROLLERS",
    "ControllerInfo",
    "builtin_factory",
    "controller_style",
]
