"""One thread that runs every GL call of a renderer.

An EGL context is current in one thread at a time, and the context a renderer makes in
one thread cannot be made current in another while that one holds it; so a renderer
creates its context on its own :class:`GLThread` and runs all its GL work there. MuJoCo
releases the GIL while it draws and reads pixels back, so a frame can render on this
thread while the caller's thread runs the controller and the physics.

The thread is a daemon, so a renderer that is never closed does not keep the interpreter
alive; :func:`atexit`-time closing (see :mod:`ibvs_sim.sim.render`) frees the contexts
while the thread still runs. A thread does not survive ``fork``: a child must not use
one made by its parent (the renderer checks the process id first).
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar

__all__ = ["GLThread", "run_now"]

T = TypeVar("T")


class GLThread:
    """A single worker thread that runs submitted calls in order.

    Args:
        name: Name of the thread (shown in debuggers and thread dumps).
    """

    def __init__(self, name: str) -> None:
        self.pid = os.getpid()
        self._jobs: queue.SimpleQueue[tuple[Future[Any], Callable[[], Any]] | None] = (
            queue.SimpleQueue()
        )
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
        self._thread.start()

    @property
    def ident(self) -> int | None:
        """Thread id of the worker."""
        return self._thread.ident

    def on_thread(self) -> bool:
        """Whether the calling thread is this worker."""
        return threading.get_ident() == self._thread.ident

    def is_alive(self) -> bool:
        """Whether the worker still runs (it does not in a forked child)."""
        return os.getpid() == self.pid and self._thread.is_alive()

    def submit(self, fn: Callable[[], T]) -> Future[T]:
        """Queue ``fn()`` to run on the worker after what was queued before; its result
        (or exception) comes back through the returned future."""
        if not self.is_alive():
            raise RuntimeError("the GL thread is not running")
        fut: Future[T] = Future()
        self._jobs.put((fut, fn))
        return fut

    def call(self, fn: Callable[[], T]) -> T:
        """Run ``fn()`` on the worker and return its result (directly when called there)."""
        if self.on_thread():
            return fn()
        return self.submit(fn).result()

    def stop(self) -> None:
        """Let the worker finish what is queued, then end (joined unless called on it)."""
        if not self.is_alive():
            return
        self._jobs.put(None)
        if not self.on_thread():
            self._thread.join()

    def _serve(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            _run(*job)
            del job  # hold no result (a frame) between jobs


def run_now(fn: Callable[[], T]) -> Future[T]:
    """Run ``fn()`` in the calling thread into a done future (a stand-in for a thread)."""
    fut: Future[T] = Future()
    _run(fut, fn)
    return fut


def _run(fut: Future[Any], fn: Callable[[], Any]) -> None:
    """Run one job into its future (locals, and so the result, go when it returns)."""
    if not fut.set_running_or_notify_cancel():
        return
    try:
        result = fn()
    except BaseException as exc:  # handed to the waiting caller
        fut.set_exception(exc)
    else:
        fut.set_result(result)
