"""Wall time per stage of every control period of a servo loop.

A :class:`LoopTimer` given to a :class:`~ibvs_sim.experiment.runner.ServoLoop`
(``loop.timer = LoopTimer()``) is told by the loop and its plant when each stage of a
period ends; without one the loop only tests ``timer is None`` at each stage boundary. The
stages of one period, in order (:data:`STAGES`):

* ``features``: the target's motion, the sensor's measurement (rendering and detection,
  or the exact projection), noise and the latency buffer;
* ``arm``: the arm's state for the controller (Jacobians, manipulability and its
  gradient, limits);
* ``controller``: the controller's step (prediction, QP or NLP, fallbacks);
* ``ik``: the camera twist to joint velocities (the IK's QP, the uniform scaling);
* ``physics``: the velocity servo's physics steps for one period (MuJoCo);
* ``bookkeeping``: the rest (the measured twist, the stall detector, the step's row,
  hooks).

Times are seconds from :func:`time.perf_counter`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

#: The stages of one control period, in the order they run.
STAGES: tuple[str, ...] = ("features", "arm", "controller", "ik", "physics", "bookkeeping")
FEATURES, ARM, CONTROLLER, IK, PHYSICS, BOOKKEEPING = range(len(STAGES))


class LoopTimer:
    """Accumulates the wall time of each stage of each period (see the module docstring).

    Args:
        clock: The clock (s); :func:`time.perf_counter` by default.
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self._rows: list[list[float]] = []
        self._row = [0.0] * len(STAGES)
        self._t = 0.0

    def start_period(self) -> None:
        """A period starts now."""
        self._row = [0.0] * len(STAGES)
        self._t = self._clock()

    def mark(self, stage: int) -> None:
        """Stage ``stage`` (an index into :data:`STAGES`) of this period ends now."""
        t = self._clock()
        self._row[stage] += t - self._t
        self._t = t

    def end_period(self) -> None:
        """The period ends now (the time since the last mark is bookkeeping)."""
        self.mark(BOOKKEEPING)
        self._rows.append(self._row)

    def clear(self) -> None:
        """Forget the periods timed so far."""
        self._rows = []

    @property
    def n_periods(self) -> int:
        """Number of periods timed."""
        return len(self._rows)

    def table(self) -> NDArray[np.float64]:
        """Seconds (periods, stages) per stage of every period timed, in :data:`STAGES` order."""
        return np.array(self._rows, dtype=float).reshape(-1, len(STAGES))


__all__ = ["ARM", "BOOKKEEPING", "CONTROLLER", "FEATURES", "IK", "PHYSICS", "STAGES", "LoopTimer"]
