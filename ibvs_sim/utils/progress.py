"""Progress bars on stderr (tqdm: count, rate and ETA), shown only on a terminal."""

from __future__ import annotations

import sys
from typing import TextIO

from tqdm import tqdm


class ProgressBar:
    """Callable ``(done, total)`` progress reporter; silent when the stream is not a TTY.

    The first call's ``done`` counts as already done (e.g. the finished episodes of a
    resumed sweep), so the rate and ETA are those of the work that runs now. The bar
    closes itself when ``done`` reaches ``total`` (or call :meth:`close`).

    Args:
        label: Text before the bar.
        stream: Output stream (stderr by default).
        enabled: Force on or off; by default on only when ``stream`` is a terminal.
        unit: Name of one item (shown in the rate, e.g. "step/s").
    """

    def __init__(
        self,
        label: str,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        unit: str = "step",
    ) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else bool(enabled)
        self.unit = unit
        self._bar: tqdm | None = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            self._bar = tqdm(
                total=total,
                initial=done,
                desc=self.label,
                unit=self.unit,
                file=self.stream,
                dynamic_ncols=True,
                mininterval=0.1,
                leave=True,
            )
        elif done > self._bar.n:
            self._bar.update(done - self._bar.n)
        if done >= total:
            self.close()

    def close(self) -> None:
        """End the bar's line (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
