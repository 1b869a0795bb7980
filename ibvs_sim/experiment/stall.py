"""Stall detection: the error stopped shrinking while the camera was held back or kept moving.

Two kinds of stall, both only while the measured mean pixel error is above ``converged_px``:

* **limits**: a step is *limited* when the IK had to scale the commanded twist
  (``scale < 1``) or the command uses the arm's joint speed limit (the controller planned
  at it). The run is stalled from the step at which, for ``window_s`` seconds, the error
  has not dropped below ``(1 - min_progress)`` times its first value in the window while
  at least ``limited_fraction`` of the steps were limited.
* **no progress**: the camera keeps moving (the command's largest component is above
  ``moving_fraction`` of its bound on at least half of the steps of the last
  ``no_progress_window_s`` seconds) but the median error of those seconds is not below
  ``(1 - no_progress_min_drop)`` times the median of the seconds before them: a loop that wanders
  or cycles near the goal without reaching it (for example a controller that ignores its
  sensor's latency). Medians of two windows make an oscillating or noisy error count as
  no progress unless it really comes down; the median must also lie above the error the
  measurement noise alone gives (see ``noise_px``). Only for a static target (a moving
  goal's error has no reason to shrink).

The status clears as soon as the error makes progress again; :attr:`StallDetector.reason`
says which kind the latest stalled step was.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ibvs_sim.core.checks import check_fields
from ibvs_sim.core.errors import ConfigError

#: Values of the per-step arm status.
ARM_STATUSES = ("ok", "limited", "stalled")
#: Values of :attr:`StallDetector.reason`.
STALL_REASONS = ("", "limits", "no_progress")


@dataclass(frozen=True)
class StallConfig:
    """When a run counts as stalled.

    Attributes:
        window_s: Time without progress that makes a stall (s).
        min_progress: Relative error decrease that counts as progress (dimensionless).
        limited_fraction: Share of the window's steps that must be limited (0..1].
        converged_px: No stall is reported below this mean pixel error (px).
        no_progress_window_s: Length of the two windows whose median errors the
            no-progress test compares (s).
        moving_fraction: A step moves when its command's largest component exceeds this
            fraction of that component's speed bound (0..1).
        no_progress_min_drop: Relative drop of the median error from one no-progress
            window to the next that counts as progress (0..1; a cycle's window medians
            differ by a few per cent).
    """

    window_s: float = 1.0
    min_progress: float = 0.02
    limited_fraction: float = 0.5
    converged_px: float = 1.0
    no_progress_window_s: float = 3.0
    moving_fraction: float = 0.02
    no_progress_min_drop: float = 0.1

    def __post_init__(self) -> None:
        fractions = ("moving_fraction", "no_progress_min_drop", "min_progress")
        check_fields("stall", self, fractions, "[0, 1)")
        check_fields("stall", self, ("window_s", "converged_px", "no_progress_window_s"), "> 0")
        check_fields("stall", self, ("limited_fraction",), "(0, 1]")


class StallDetector:
    """Tracks the error and the limited steps of a run (one instance per run).

    Args:
        config: Thresholds.
        noise_px: Standard deviation of the pixel noise on each measured coordinate (px);
            the no-progress test needs the median error above ``converged_px`` plus twice
            the noise's own mean pixel error (the error a converged run still measures).
    """

    def __init__(self, config: StallConfig | None = None, *, noise_px: float = 0.0) -> None:
        self.config = config or StallConfig()
        if not (math.isfinite(noise_px) and noise_px >= 0):
            raise ConfigError(f"noise_px={noise_px!r} must be a number >= 0")
        #: Mean pixel error that the measurement noise alone gives (px): ``sqrt(pi / 2)``
        #: times the noise's standard deviation per coordinate.
        self.noise_floor_px = math.sqrt(math.pi / 2.0) * float(noise_px)
        self.reset()

    def reset(self) -> None:
        """Forget the run so far."""
        self._hist: deque[tuple[float, float, bool]] = deque()
        self._recent: deque[tuple[float, float, bool]] = deque()  # two no-progress windows
        self._t0 = math.nan
        #: The kind of the latest stalled step (:data:`STALL_REASONS`; "" when not stalled).
        self.reason = ""

    def update(self, t: float, error_px: float, limited: bool, moving: bool | None = None) -> bool:
        """Add step ``t`` (s) with its measured mean error (px, nan if lost); stalled now?

        Args:
            t: Time of the step (s).
            error_px: Measured mean pixel error (px), nan when lost.
            limited: Whether the arm's limits held the step's command back.
            moving: Whether the step's command moves the camera (see
                :attr:`StallConfig.moving_fraction`); None leaves the no-progress test out.
        """
        stalled = self._limits_stall(t, error_px, limited)
        if stalled:
            self.reason = "limits"
        elif moving is not None and self._no_progress(t, error_px, moving):
            self.reason = "no_progress"
            stalled = True
        else:
            self.reason = ""
        return stalled

    def _no_progress(self, t: float, error_px: float, moving: bool) -> bool:
        c = self.config
        W = c.no_progress_window_s
        if math.isnan(self._t0):
            self._t0 = t
        self._recent.append((t, error_px, bool(moving)))
        while self._recent and self._recent[0][0] < t - 2.0 * W - 1e-9:
            self._recent.popleft()
        if t - self._t0 < 2.0 * W - 1e-9 or not math.isfinite(error_px):
            return False  # less than two windows of history
        before = [e for s, e, _ in self._recent if s < t - W + 1e-9 and math.isfinite(e)]
        window = [(e, m) for s, e, m in self._recent if s >= t - W + 1e-9]
        errors = [e for e, _ in window if math.isfinite(e)]
        if not before or not errors:
            return False
        now = _median(errors)
        if now <= c.converged_px + 2.0 * self.noise_floor_px:
            return False
        moving_share = sum(m for _, m in window) / len(window)
        drop = 1.0 - c.no_progress_min_drop
        return moving_share >= 0.5 and now >= drop * _median(before)

    def _limits_stall(self, t: float, error_px: float, limited: bool) -> bool:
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


def _median(values: list[float]) -> float:
    """The median of finite numbers (as ``np.median``: the mean of the middle two for an
    even count), without the array round trip."""
    v = sorted(values)
    n = len(v)
    mid = n // 2
    return v[mid] if n % 2 else (v[mid - 1] + v[mid]) / 2.0
