"""Progress on stderr: a tqdm bar (count, rate and ETA) on a terminal; off a terminal,
optionally a plain line now and then (for long jobs whose output goes to a log)."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import TextIO

from tqdm import tqdm

#: Off a terminal, a progress line at least every this many seconds of work...
LINE_EVERY_S = 60.0
#: ...and whenever another tenth of the work is done.
LINE_EVERY_FRACTION = 0.1


def _clock(seconds: float) -> str:
    """``h:mm:ss`` or ``m:ss``."""
    s = round(seconds)
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class ProgressBar:
    """Callable ``(done, total)`` progress reporter.

    The first call's ``done`` counts as already done (e.g. the finished episodes of a
    resumed sweep), so the rate and ETA are those of the work that runs now. The bar
    closes itself when ``done`` reaches ``total`` (or call :meth:`close`).

    Args:
        label: Text before the bar.
        stream: Output stream (stderr by default).
        enabled: Force the bar on or off; by default on only when ``stream`` is a terminal.
        unit: Name of one item (shown in the rate, e.g. "step/s").
        lines: Where the bar is off only because ``stream`` is not a terminal (``enabled``
            None), write a plain line ``label: done/total unit (pct), elapsed, left`` each
            time another :data:`LINE_EVERY_FRACTION` of the work is done, at least every
            :data:`LINE_EVERY_S` seconds, and at the end (tqdm's bar is of no use in a log).
        clock: Seconds since some start (``time.monotonic`` by default).
    """

    def __init__(
        self,
        label: str,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        unit: str = "step",
        lines: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        tty = self.stream.isatty()
        self.enabled = tty if enabled is None else bool(enabled)
        self.lines = bool(lines) and enabled is None and not tty
        self.unit = unit
        self._bar: tqdm | None = None
        self._clock = clock
        self._start: tuple[float, int] | None = None  # (time, done) at the first call
        self._last_line = 0.0
        self._next_mark = 0
        self._closed = False

    def __call__(self, done: int, total: int) -> None:
        if self.lines:
            self._line(done, total)
            return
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

    def _line(self, done: int, total: int) -> None:
        """The plain-line mode of :meth:`__call__`."""
        now = self._clock()
        step = max(1, math.ceil(total * LINE_EVERY_FRACTION))
        if self._start is None:
            self._start, self._last_line = (now, done), now
            self._next_mark = (done // step + 1) * step
            return
        if self._closed:
            return
        end = done >= total
        if not (end or done >= self._next_mark or now - self._last_line >= LINE_EVERY_S):
            return
        t0, d0 = self._start
        elapsed = now - t0
        text = f"{self.label}: {done}/{total} {self.unit}s ({100 * done / max(total, 1):.0f} %)"
        text += f", {_clock(elapsed)} elapsed"
        if not end and done > d0:
            text += f", about {_clock(elapsed / (done - d0) * (total - done))} left"
        self.stream.write(text + "\n")
        self.stream.flush()
        self._last_line = now
        self._next_mark = (done // step + 1) * step
        self._closed = end

    def close(self) -> None:
        """End the bar's line (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
