"""The library's worker threads, and one call's work shared out among them (private).

Compiled kernels that release the GIL (``nogil``) run in a process-wide pool
of worker threads (:func:`scan_pool`) beside the calling thread. A call cuts
its work into parts and :func:`run_shared` shares them out as the threads go
(:class:`SharedParts`): a thread slowed by the rest of the machine (another
process on its core) does fewer parts instead of holding up the call.
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
from collections.abc import Callable

_POOL_LOCK = threading.Lock()
_POOL: concurrent.futures.ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_POOL_PID = 0


def scan_pool(workers: int) -> concurrent.futures.ThreadPoolExecutor:
    """The module's worker threads (at least ``workers``), made on first use and again in a forked child."""
    global _POOL, _POOL_SIZE, _POOL_PID
    with _POOL_LOCK:
        if _POOL is None or _POOL_SIZE < workers or _POOL_PID != os.getpid():
            if _POOL is not None and _POOL_PID == os.getpid():
                _POOL.shutdown(wait=False)
            _POOL = concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="drake_belief-scan")
            _POOL_SIZE = workers
            _POOL_PID = os.getpid()
        return _POOL


class SharedParts:
    """The parts ``0 .. num_parts - 1`` of one call, shared out among ``threads`` threads as they go.

    Thread ``t`` first takes the parts of its own run of consecutive parts
    (the ``t``-th of ``threads`` about equal runs), front to back; once its run
    is done, it takes the last part of the run with the most parts left. So a
    slowed thread does less of the work instead of holding up the others, and
    each thread's parts stay mostly neighbours (a scan's neighbouring rays,
    which mark neighbouring cells). Every part is taken exactly once;
    :meth:`take` is safe from any thread.
    """

    def __init__(self, num_parts: int, threads: int) -> None:
        runs = [num_parts * t // threads for t in range(threads + 1)]
        self._front = runs[:-1]
        self._back = runs[1:]
        self._lock = threading.Lock()

    def stop(self) -> None:
        """Take every part that is left: from now on :meth:`take` gives -1 to every thread."""
        with self._lock:
            self._back = list(self._front)

    def take(self, thread: int) -> int:
        """The next part for ``thread`` (0 .. threads - 1), or -1 when every part is taken."""
        with self._lock:
            front, back = self._front, self._back
            if front[thread] < back[thread]:
                front[thread] += 1
                return front[thread] - 1
            victim = max(range(len(front)), key=lambda t: back[t] - front[t])
            if back[victim] <= front[victim]:
                return -1
            back[victim] -= 1
            return back[victim]


def run_shared(num_parts: int, threads: int, work: Callable[[int], None]) -> None:
    """Call ``work(p)`` once for each part p in ``range(num_parts)``, in ``threads`` threads at once.

    The calling thread is one of them and the pool's workers are the others;
    the parts are shared out by :class:`SharedParts`. Returns when every
    part is done. A part that raises stops the sharing (no thread starts
    another part), and once every thread has stopped its exception is raised
    here (the calling thread's, else the first worker's). ``work`` should
    spend its time in code that releases the GIL.
    """
    parts = SharedParts(num_parts, threads)

    def drain(thread: int) -> None:
        while (p := parts.take(thread)) >= 0:
            try:
                work(p)
            except BaseException:
                parts.stop()
                raise

    futures = [scan_pool(threads - 1).submit(drain, t) for t in range(1, threads)]
    try:
        drain(0)
    finally:
        errors = [future.exception() for future in futures]  # (waits for each)
    for error in errors:
        if error is not None:
            raise error


__all__ = ["SharedParts", "run_shared", "scan_pool"]
