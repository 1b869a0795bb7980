"""Independent jobs run here or in a pool of processes, in order, with a progress callback.

Used by the studies that run many episodes on one machine (``suite``, ``compare --seeds``);
sweeps across machines use Dask instead (:mod:`ibvs_sim.sweep`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

#: Called after each finished job with (jobs done, jobs in all).
Progress = Callable[[int, int], None]


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple[Any, ...]],
    workers: int | None = None,
    progress: Progress | None = None,
) -> list[Any]:
    """``[fn(*job) for job in jobs]``, in a pool of ``workers`` processes when that is > 1.

    ``fn`` and the jobs' arguments must be picklable for the pool. The results come in the
    jobs' order. An exception (a failed job, Ctrl-C, SIGTERM as ``KeyboardInterrupt``)
    drops the queued jobs at once instead of waiting for them, and is raised again.
    """
    out: list[Any] = []
    if progress:
        progress(0, len(jobs))  # the start: the rate and time left count from here
    if workers is None or workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs, 1):
            out.append(fn(*job))
            if progress:
                progress(i, len(jobs))
        return out
    ex = ProcessPoolExecutor(max_workers=min(workers, len(jobs)))
    try:
        futures = [ex.submit(fn, *job) for job in jobs]
        for i, fut in enumerate(futures, 1):
            out.append(fut.result())
            if progress:
                progress(i, len(jobs))
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown()
    return out


__all__ = ["Progress", "run_jobs"]
