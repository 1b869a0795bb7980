"""One control period's input after parsing: what a controller's command is computed from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.control.arm import ArmState


@dataclass(frozen=True, slots=True)
class StepInput:
    """The measurement of one step, checked and carried forward to the step's time.

    Attributes:
        t0: ``time.perf_counter()`` at the start of the step (s), for the solve time.
        p: Features (N, 2), px, in order p1..pN.
        Z: Depths (N,), m.
        ref: Reference over the horizon (Np, 2N), px.
        d: The target's estimated image motion (2N,), px/s, or None without feed-forward.
        arm: The arm's Jacobian, joint velocities and limits (None on a free camera).
    """

    t0: float
    p: NDArray[np.float64]
    Z: NDArray[np.float64]
    ref: NDArray[np.float64]
    d: NDArray[np.float64] | None
    arm: ArmState | None
