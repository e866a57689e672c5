"""
Independent rows of a compiled kernel, worked on by several threads: the search's bounds.

The search kernels (:mod:`grasp_planner.core._search_kernel`) release the GIL and treat every
row (a combination, a pair of candidates) on its own, so contiguous slices of the rows can run
on other cores at once and their results be put back in row order: the answer is the same bit
for bit whatever the number of threads, the slicing or which thread ran which slice. Slices
are handed out as threads become free, since rows differ much in cost (a refinement stops
early at its floor, or runs every Newton step).

The thread count is that of the CPUs this process may run on, at most :data:`MAX_THREADS`;
``GRASP_PLANNER_THREADS`` overrides it (1: everything on the calling thread), read at the
first use, and :func:`set_search_threads` sets it (the dataset's Ray tasks set 1: each has one
CPU of its own).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import os
import threading
from typing import Callable, Optional, TypeVar

Result = TypeVar('Result')

#: Threads at most, whatever the CPU count (the kernels' rows rarely fill more).
MAX_THREADS = 4
#: Rows below which a call runs on the calling thread (a thread hand-off costs tens of us).
MIN_SPLIT_ROWS = 64
#: Slices per thread: enough for free threads to take over the rows a slow slice leaves.
SLICES_PER_THREAD = 4
#: The environment variable that sets the thread count.
THREADS_VARIABLE = 'GRASP_PLANNER_THREADS'

_LOCK = threading.Lock()
_POOL: Optional[ThreadPoolExecutor] = None
_THREADS: Optional[int] = None


def thread_count() -> int:
    """Return the number of threads the kernels' rows are split over (>= 1)."""
    global _THREADS
    with _LOCK:
        if _THREADS is None:
            _THREADS = _configured_threads(os.environ.get(THREADS_VARIABLE))
        return _THREADS


def set_search_threads(threads: int) -> None:
    """Set the number of threads for the rest of the process (>= 1; a Ray task: its CPUs)."""
    global _THREADS
    if int(threads) < 1:
        raise ValueError(f'the thread count must be at least 1, got {threads}')
    with _LOCK:
        _THREADS = int(threads)


def _configured_threads(value: Optional[str]) -> int:
    """Return the thread count for a value of GRASP_PLANNER_THREADS (None: the CPU count)."""
    if value is not None and value.strip():
        try:
            wanted = int(value)
        except ValueError as error:
            raise ValueError(f'{THREADS_VARIABLE} must be a positive integer, got '
                             f'{value!r}') from error
        if wanted < 1:
            raise ValueError(f'{THREADS_VARIABLE} must be a positive integer, got {value!r}')
        return wanted
    try:
        available = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):   # not on Linux
        available = os.cpu_count() or 1
    return max(1, min(available, MAX_THREADS))


def _pool(threads: int) -> ThreadPoolExecutor:
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=threads,
                                       thread_name_prefix='grasp_planner_rows')
        return _POOL


def map_rows(work: Callable[[int, int], Result], rows: int,
             threads: Optional[int] = None) -> list[Result]:
    """
    Return ``[work(start, stop), ...]`` over contiguous slices covering ``range(rows)``, in order.

    ``work`` must touch only its own rows (it runs on several threads at once) and should
    release the GIL for most of its time, as the compiled kernels do. With one thread, or fewer
    than :data:`MIN_SPLIT_ROWS` rows, it is one call ``work(0, rows)`` on this thread.
    """
    count = thread_count() if threads is None else threads
    if count <= 1 or rows < MIN_SPLIT_ROWS:
        return [work(0, rows)]
    slices = min(count * SLICES_PER_THREAD, rows // (MIN_SPLIT_ROWS // 4))
    bounds = [rows * index // slices for index in range(slices + 1)]
    pool = _pool(count)
    futures = [pool.submit(work, bounds[index], bounds[index + 1])
               for index in range(slices)]
    return [future.result() for future in futures]
