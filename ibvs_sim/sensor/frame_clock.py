"""The camera's frame clock: when each frame is exposed, when it is complete, which one is used.

The camera takes frames at its own rate, independent of the control period. Frame ``n``
(any integer: the camera was running while the arm rested before the run) starts its
exposure at ``n * period_s``; a rolling shutter starts row ``r`` ``r / H * readout_s``
later and every row integrates ``exposure_s``, so the frame is complete at
``n * period_s + readout_s + exposure_s`` and its exposure middle, the time the frame
stands for (``frame_time_s``), is ``n * period_s + (readout_s + exposure_s) / 2``.

At a control step at time ``t`` the controller uses the newest frame that was complete
``latency_s`` earlier (the sensor's ``latency_steps`` periods: detection and transfer),
so a frame is never from the future and its age ``t - frame_time`` lies within
``latency_s + (readout_s + exposure_s) / 2`` and that plus one frame period.

Times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ibvs_sim.core.errors import ConfigError

#: Slack (s) on comparing a completion time with a step's time (float rounding).
_EPS_S = 1e-9


@dataclass(frozen=True)
class FrameClock:
    """Frame times of a camera (see the module docstring).

    Attributes:
        period_s: Seconds between frame starts (1 / frame rate).
        exposure_s: Exposure time of a row.
        readout_s: Rolling-shutter readout (0: a global shutter).
        latency_s: Time between a frame's completion and its use.
    """

    period_s: float
    exposure_s: float = 0.0
    readout_s: float = 0.0
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ConfigError(f"frame period {self.period_s!r} s is invalid: must be > 0")
        for name in ("exposure_s", "readout_s", "latency_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"frame clock {name} = {v!r} is invalid: must be >= 0")

    @property
    def span_s(self) -> float:
        """From a frame's first exposed row's start to its last row's end."""
        return self.readout_s + self.exposure_s

    def start(self, n: int) -> float:
        """Exposure start of frame ``n``'s first row."""
        return n * self.period_s

    def complete(self, n: int) -> float:
        """When frame ``n`` is complete (its last row read out)."""
        return self.start(n) + self.span_s

    def middle(self, n: int) -> float:
        """Exposure middle of frame ``n`` (the time it stands for, ``frame_time_s``)."""
        return self.start(n) + 0.5 * self.span_s

    def newest(self, t: float) -> int:
        """The frame the controller uses at time ``t``: the newest one complete by
        ``t - latency_s``."""
        n = math.floor((t - self.latency_s - self.span_s) / self.period_s + _EPS_S)
        # float rounding: step back while the frame is not complete yet
        while self.complete(n) > t - self.latency_s + _EPS_S:
            n -= 1
        return n

    @property
    def max_age_s(self) -> float:
        """Largest age of a used frame at the step that uses it."""
        return self.latency_s + 0.5 * self.span_s + self.period_s


__all__ = ["FrameClock"]
