"""The latency buffer: the measurement taken ``latency_steps`` control periods earlier.

Measurements are pushed with the step ``k`` they were taken at; :meth:`LatencyBuffer.deliver`
at step ``k`` returns the one taken at ``max(0, k - latency_steps)`` (the oldest one
during the first steps), so a latency of L periods delivers at steps 0, 1, 2, ... the
measurements of steps 0, .., 0 (L + 1 times), 1, 2, ...
"""

from __future__ import annotations

from collections import deque

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.vision.result import TagDetection


class LatencyBuffer:
    """Holds the last ``latency_steps + 1`` measurements with the steps they were taken at.

    Args:
        latency_steps: Control periods between taking a measurement and using it (>= 0).
    """

    def __init__(self, latency_steps: int) -> None:
        if int(latency_steps) != latency_steps or latency_steps < 0:
            raise ConfigError(f"latency_steps={latency_steps!r} must be an integer >= 0")
        self.latency_steps = int(latency_steps)
        self._items: deque[TagDetection] = deque(maxlen=self.latency_steps + 1)
        self._next = 0  # the step the next pushed measurement belongs to

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        """Empty the buffer (a new episode starts at step 0)."""
        self._items.clear()
        self._next = 0

    def push(self, k: int, measurement: TagDetection) -> None:
        """Add the measurement taken at step ``k`` (steps come in order, one each)."""
        if k != self._next:
            raise ConfigError(f"measurement of step {k} pushed, expected step {self._next}")
        self._items.append(measurement)
        self._next = k + 1

    def deliver(self, k: int) -> TagDetection:
        """The measurement the controller may use at step ``k``: the one taken at
        ``max(0, k - latency_steps)``.

        Raises:
            ConfigError: That measurement is not (or no longer) in the buffer.
        """
        first = self._next - len(self._items)  # step of the oldest measurement held
        i = max(0, k - self.latency_steps) - first
        if not 0 <= i < len(self._items):
            raise ConfigError(f"no measurement of step {max(0, k - self.latency_steps)} held")
        return self._items[i]


__all__ = ["LatencyBuffer"]
