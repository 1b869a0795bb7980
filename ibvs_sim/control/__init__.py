"""Visual-servo controllers: linear MPC (fixed or fuzzy weight), nonlinear MPC and the
classic IBVS law.

All controllers share :class:`~ibvs_sim.control.base.Controller`'s interface
(``reset()``, ``step(features, depths, desired) -> ControlOutput``), take every parameter
from one :class:`~ibvs_sim.control.config.ControllerConfig`, work in the OpenCV camera
frame and never import MuJoCo. Controllers from outside the package follow the protocol
of :mod:`ibvs_sim.control.protocol` and are named by the specs of
:mod:`ibvs_sim.control.resolve` (``package.module:ClassName`` or an entry point).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ibvs_sim.control.base import Controller
    from ibvs_sim.control.config import ControllerConfig
    from ibvs_sim.control.fampc import FuzzyAdaptiveMPC
    from ibvs_sim.control.ibvs import ClassicIBVS
    from ibvs_sim.control.mpc import FixedAlpha, LinearMPC
    from ibvs_sim.control.nmpc import NMPCOptions, NonlinearMPC
    from ibvs_sim.control.output import STATUSES, ControlOutput
    from ibvs_sim.control.protocol import ServoController
    from ibvs_sim.control.resolve import ENTRY_POINT_GROUP, ControllerFactory, resolve_controller
    from ibvs_sim.core.camera import Intrinsics

#: Where each name of the package lives: the package imports a module (and its solvers)
#: only when one of its names is first used, so that e.g. the registry can be read
#: without loading OSQP, SciPy or CasADi.
_LAZY: dict[str, str] = {
    "Controller": "base",
    "ControllerConfig": "config",
    "FuzzyAdaptiveMPC": "fampc",
    "ClassicIBVS": "ibvs",
    "FixedAlpha": "mpc",
    "LinearMPC": "mpc",
    "NMPCOptions": "nmpc",
    "NonlinearMPC": "nmpc",
    "STATUSES": "output",
    "ControlOutput": "output",
    "ServoController": "protocol",
    "ENTRY_POINT_GROUP": "resolve",
    "ControllerFactory": "resolve",
    "resolve_controller": "resolve",
    "CONTROLLER_NAMES": "resolve",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    mod = importlib.import_module(f"{__name__}.{module}")
    value = getattr(mod, "BUILTIN_NAMES" if name == "CONTROLLER_NAMES" else name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def make_controller(
    name: str, config: ControllerConfig | None = None, intrinsics: Intrinsics | None = None
) -> ServoController:
    """Build a controller from a spec.

    Args:
        name: One of :data:`CONTROLLER_NAMES` (case-insensitive), ``package.module:Class``
            or an entry-point name (see :func:`~ibvs_sim.control.resolve.resolve_controller`).
        config: Parameters; the defaults when None.
        intrinsics: Camera intrinsics; the paper's camera when None.

    Raises:
        ConfigError: On an unknown name (the message lists the valid ones) or a spec that
            does not give a controller.
    """
    from ibvs_sim.control.config import ControllerConfig
    from ibvs_sim.control.resolve import resolve_controller
    from ibvs_sim.core.camera import PAPER_INTRINSICS

    cfg = ControllerConfig() if config is None else config
    intr = PAPER_INTRINSICS if intrinsics is None else intrinsics
    return resolve_controller(name).build(cfg, intr)


__all__ = [
    "CONTROLLER_NAMES",
    "ENTRY_POINT_GROUP",
    "STATUSES",
    "ClassicIBVS",
    "ControlOutput",
    "Controller",
    "ControllerConfig",
    "ControllerFactory",
    "FixedAlpha",
    "FuzzyAdaptiveMPC",
    "LinearMPC",
    "NMPCOptions",
    "NonlinearMPC",
    "ServoController",
    "make_controller",
    "resolve_controller",
]
