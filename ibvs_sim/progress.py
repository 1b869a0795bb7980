"""A minimal progress bar on stderr, shown only on a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """Callable ``(done, total)`` progress reporter; silent when the stream is not a TTY.

    Args:
        label: Text before the bar.
        stream: Output stream (stderr by default).
        enabled: Force on or off; by default on only when ``stream`` is a terminal.
    """

    def __init__(
        self, label: str, stream: TextIO | None = None, enabled: bool | None = None
    ) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._t0 = time.perf_counter()
        self._last = -1.0

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        frac = done / max(total, 1)
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        self.stream.write(
            f"\r{self.label} [{bar}] {100 * frac:5.1f}% {done}/{total} {now - self._t0:5.1f}s"
        )
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()
