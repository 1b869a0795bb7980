"""Ctrl-C and SIGTERM across native solver calls.

IPOPT (through CasADi) runs Python's signal handlers inside its own callbacks and turns the
``KeyboardInterrupt`` they raise into a failed solve ("NonIpopt_Exception_Thrown"); OSQP
installs its own SIGINT handler while it iterates and returns the status "interrupted".
Either way the servo loop would take the interrupt for a failed solve, fall back and go on.
:func:`signals_after_solve` holds SIGINT and SIGTERM during a call and delivers them to the
previous handlers when it returns; :func:`raise_if_interrupted` re-raises OSQP's caught Ctrl-C.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

#: The signals that end a run (Ctrl-C; SIGTERM from ``timeout``, ``kill``, schedulers).
HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: OSQP's status value of a solve that Ctrl-C stopped (``osqp.SolverStatus.OSQP_SIGINT``).
OSQP_SIGINT = 10


@contextmanager
def signals_after_solve() -> Iterator[None]:
    """Hold SIGINT and SIGTERM inside the block; deliver the first one that came after it.

    Outside the main thread (where Python cannot set handlers, e.g. a Dask worker's task)
    the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[tuple[int, FrameType | None]] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append((signum, frame))

    previous = {s: signal.signal(s, hold) for s in HELD_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if pending:
            signum, frame = pending[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)  # e.g. KeyboardInterrupt, or the CLI's Terminated
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)  # the default action, now that it is back


def raise_if_interrupted(osqp_result: Any) -> None:
    """Raise ``KeyboardInterrupt`` when an OSQP solve ended because Ctrl-C arrived."""
    if int(osqp_result.info.status_val) == OSQP_SIGINT:
        raise KeyboardInterrupt("interrupted during the QP solve")


__all__ = ["HELD_SIGNALS", "OSQP_SIGINT", "raise_if_interrupted", "signals_after_solve"]
