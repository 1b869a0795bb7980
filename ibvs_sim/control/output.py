"""What a controller returns for one control period: the command and its diagnostics.

The twist is in the OpenCV camera frame, ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError

#: Values of :attr:`ControlOutput.status`.
STATUSES = ("ok", "soft", "fallback")
#: ``solver_status`` of a step whose solve failed by
#: :meth:`~ibvs_sim.control.base.Controller.set_solver_fault`.
INJECTED_FAILURE = "injected solver failure"


@dataclass(frozen=True)
class ControlOutput:
    """One control step's command and diagnostics.

    Attributes:
        twist: Commanded camera twist (6,), OpenCV camera frame, m/s and rad/s.
        status: One of :data:`STATUSES`: "ok" (the default: solved, output bounds held),
            "soft" (solved with a positive output-bound slack) or "fallback" (no usable
            solution: the previous command was decelerated toward zero within the
            velocity-change bounds). Any other value raises :class:`ConfigError`.
        alpha: Input weight used this step (nan for controllers without one).
        S: Predicted error level of Eq. 22 (px), nan where not computed.
        M: Its rate ``|S(k) - S(k-1)| / Ts`` (px/s), nan where not computed.
        predicted: Predicted features ``y(k+1|k) .. y(k+Np|k)`` (Np, 2N), px, under the
            returned command (nan when no prediction was possible).
        solve_time_s: Wall time of the whole step (linearize, predict, weight, solve), s.
        slack: Output-bound slack of the solution (px); 0 when the bounds hold.
        solver_status: The solver's own status text ("solved", "max iterations reached",
            ...), or a short reason for a fallback.
        iterations: Solver iterations (0 where no iterative solver ran).
        clip: Largest correction (m/s or rad/s) applied when clipping the solver's command
            into the velocity and velocity-change bounds (solver tolerance).
    """

    twist: NDArray[np.float64]
    status: str = "ok"
    alpha: float = math.nan
    S: float = math.nan
    M: float = math.nan
    predicted: NDArray[np.float64] | None = None
    solve_time_s: float = 0.0
    slack: float = 0.0
    solver_status: str = ""
    iterations: int = 0
    clip: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.status, str) and self.status in STATUSES):
            raise ConfigError(
                f"ControlOutput status {self.status!r} is not one of {', '.join(STATUSES)}"
            )


__all__ = ["INJECTED_FAILURE", "STATUSES", "ControlOutput"]
