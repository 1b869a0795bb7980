"""Stall detection: the error stopped shrinking while the arm's limits held the command back.

A step is *limited* when the IK had to scale the commanded twist (``scale < 1``) or the
command uses the arm's joint speed limit (the controller planned at it). The run is
*stalled* from the step at which, for ``window_s`` seconds, the measured mean pixel error
has not dropped below ``(1 - min_progress)`` times its best value in the window while at
least ``limited_fraction`` of the steps were limited, and the error is still above
``converged_px``. The status clears as soon as the error makes progress again.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ibvs_sim.core.errors import ConfigError

#: Values of the per-step arm status.
ARM_STATUSES = ("ok", "limited", "stalled")


@dataclass(frozen=True)
class StallConfig:
    """When a run counts as stalled.

    Attributes:
        window_s: Time without progress that makes a stall (s).
        min_progress: Relative error decrease that counts as progress (dimensionless).
        limited_fraction: Share of the window's steps that must be limited (0..1].
        converged_px: No stall is reported below this mean pixel error (px).
    """

    window_s: float = 1.0
    min_progress: float = 0.02
    limited_fraction: float = 0.5
    converged_px: float = 1.0

    def __post_init__(self) -> None:
        for name in ("window_s", "converged_px"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"stall.{name}={v!r} must be a positive number")
        if not 0 <= self.min_progress < 1:
            raise ConfigError(f"stall.min_progress={self.min_progress!r} must be in [0, 1)")
        if not 0 < self.limited_fraction <= 1:
            raise ConfigError(f"stall.limited_fraction={self.limited_fraction!r} must be in (0, 1]")


class StallDetector:
    """Tracks the error and the limited steps of a run (one instance per run).

    Args:
        config: Thresholds.
    """

    def __init__(self, config: StallConfig | None = None) -> None:
        self.config = config or StallConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the run so far."""
        self._hist: deque[tuple[float, float, bool]] = deque()

    def update(self, t: float, error_px: float, limited: bool) -> bool:
        """Add step ``t`` (s) with its measured mean error (px, nan if lost); stalled now?"""
        c = self.config
        self._hist.append((t, error_px, bool(limited)))
        while self._hist and self._hist[0][0] < t - c.window_s - 1e-9:
            self._hist.popleft()
        if self._hist[0][0] > t - c.window_s + 1e-9:
            return False  # less than a window of history
        errors = [e for _, e, _ in self._hist if math.isfinite(e)]
        if not errors or not math.isfinite(error_px) or error_px <= c.converged_px:
            return False
        first = errors[0]
        progressed = min(errors) < (1.0 - c.min_progress) * first
        limited_share = sum(lim for _, _, lim in self._hist) / len(self._hist)
        return (not progressed) and limited_share >= c.limited_fraction
