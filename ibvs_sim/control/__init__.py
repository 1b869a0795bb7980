"""Visual-servo controllers: linear MPC (fixed or fuzzy weight), nonlinear MPC and the
classic IBVS law.

All controllers share :class:`~ibvs_sim.control.types.Controller`'s interface
(``reset()``, ``step(features, depths, desired) -> ControlOutput``), take every parameter
from one :class:`~ibvs_sim.control.config.ControllerConfig`, work in the OpenCV camera
frame and never import MuJoCo.
"""

from __future__ import annotations

from ibvs_sim.control.config import ControllerConfig
from ibvs_sim.control.fampc import FuzzyAdaptiveMPC, mpc_high, mpc_low
from ibvs_sim.control.ibvs import ClassicIBVS
from ibvs_sim.control.mpc import FixedAlpha, LinearMPC
from ibvs_sim.control.nmpc import NMPCOptions, NonlinearMPC
from ibvs_sim.control.types import STATUSES, Controller, ControlOutput
from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError

#: Names accepted by :func:`make_controller`.
CONTROLLER_NAMES = ("fampc", "mpc-l", "mpc-h", "ibvs", "nmpc")


def make_controller(
    name: str, config: ControllerConfig | None = None, intrinsics: Intrinsics | None = None
) -> Controller:
    """Build a controller by name.

    Args:
        name: One of :data:`CONTROLLER_NAMES` (case-insensitive).
        config: Parameters; the defaults when None.
        intrinsics: Camera intrinsics; the paper's camera when None.

    Raises:
        ConfigError: On an unknown name (the message lists the valid ones).
    """
    from ibvs_sim.core.camera import PAPER_INTRINSICS

    cfg = ControllerConfig() if config is None else config
    intr = PAPER_INTRINSICS if intrinsics is None else intrinsics
    key = str(name).strip().lower()
    if key == "fampc":
        return FuzzyAdaptiveMPC(cfg, intr)
    if key == "mpc-l":
        return mpc_low(cfg, intr)
    if key == "mpc-h":
        return mpc_high(cfg, intr)
    if key == "ibvs":
        return ClassicIBVS(cfg, intr)
    if key == "nmpc":
        return NonlinearMPC(cfg, intr)
    raise ConfigError(f"unknown controller {name!r}; valid names: {', '.join(CONTROLLER_NAMES)}")


__all__ = [
    "CONTROLLER_NAMES",
    "STATUSES",
    "ClassicIBVS",
    "ControlOutput",
    "Controller",
    "ControllerConfig",
    "FixedAlpha",
    "FuzzyAdaptiveMPC",
    "LinearMPC",
    "NMPCOptions",
    "NonlinearMPC",
    "make_controller",
]
