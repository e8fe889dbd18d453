"""The occupancy grid's process-wide workspace (private): work arrays, threads, memory, copy-on-write.

Nothing here knows what a cell holds; :class:`drake_belief.grid.OccupancyGrid`
uses it to:

- borrow a scan's work arrays (a mark byte per cell and the dirty flags of
  :mod:`drake_belief._raycast`) from a pool that keeps those of grids that are
  gone, all zero, for the next grid of the same size;
- choose how many threads cast a scan's rays (:data:`DEFAULT_SCAN_THREADS`);
- check, before allocating, that the machine has the memory for a grid's state;
- tell whether a state array has holders besides its grid (copy-on-write, by
  :func:`sys.getrefcount`), and copy it first if so.
"""

from __future__ import annotations

import collections
import numbers
import os
import sys
import threading
import weakref

import numpy as np

from drake_belief import _raycast
from drake_belief.errors import GridTooLargeError, InvalidParameterError

# -- the work-array pool ------------------------------------------------------------------------------

# Work arrays of grids that are gone, all zero, for the next grid of the same size (a new grid's first scan
# then does not pay for zeroing and first-touching its marks), least recently returned dropped first.
_IDLE_WORK_LOCK = threading.Lock()
_IDLE_WORK: collections.OrderedDict[int, tuple[np.ndarray, np.ndarray]] = collections.OrderedDict()
_IDLE_WORK_BYTES = 512 * 2**20


def take_work_arrays(owner: object, num_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """A scan's (marks, dirty flags) for ``owner``, a grid of ``num_cells``: an idle pair, or new ones.

    New arrays are calloc'ed (their pages are touched lazily). When ``owner`` is
    collected, the arrays go back to the pool if they are all zero and fit its budget.
    """
    with _IDLE_WORK_LOCK:
        arrays = _IDLE_WORK.pop(num_cells, None)
    if arrays is None:
        arrays = np.zeros(num_cells, dtype=np.uint8), _raycast.dirty_flags(num_cells)
    weakref.finalize(owner, _give_back_work_arrays, num_cells, *arrays)
    return arrays


def _give_back_work_arrays(num_cells: int, marks: np.ndarray, dirty: np.ndarray) -> None:
    """Keep a gone grid's work arrays for the next grid of its size, if they are clean and fit the budget."""
    if marks.nbytes + dirty.nbytes > _IDLE_WORK_BYTES or marks.any() or dirty.any():
        return
    with _IDLE_WORK_LOCK:
        _IDLE_WORK[num_cells] = (marks, dirty)
        _IDLE_WORK.move_to_end(num_cells)
        while sum(m.nbytes + d.nbytes for m, d in _IDLE_WORK.values()) > _IDLE_WORK_BYTES:
            _IDLE_WORK.popitem(last=False)


# -- threads ------------------------------------------------------------------------------------------

# Threads that cast one scan's rays unless a call says otherwise: both cores of a two-core machine.
DEFAULT_SCAN_THREADS = max(
    1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))
)
MAX_SCAN_THREADS = 64


def validate_threads(threads: int | None) -> int:
    """The scan's thread count: ``DEFAULT_SCAN_THREADS`` for None, else an int in [1, 64].

    Raises:
        InvalidParameterError: anything else (a bool, a float, a count out of range).
    """
    if threads is None:
        return DEFAULT_SCAN_THREADS
    if (
        isinstance(threads, (bool, np.bool_))
        or not isinstance(threads, numbers.Integral)
        or not (1 <= threads <= MAX_SCAN_THREADS)
    ):
        raise InvalidParameterError(f"threads must be an int from 1 to {MAX_SCAN_THREADS} or None, got {threads!r}")
    return int(threads)


# -- memory -------------------------------------------------------------------------------------------

# Bytes of state per cell: log-odds (float32), observed, swept, and a scan's work byte (and 1/64 byte of flags).
BYTES_PER_CELL = 7


def available_memory_bytes() -> int | None:
    """Memory the machine can still give (``MemAvailable`` of /proc/meminfo, else sysconf), or None if unknown."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def format_bytes(count: float) -> str:
    """``count`` bytes in binary units, one decimal ("52.2 GiB")."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if count < 1024.0 or unit == "PiB":
            return f"{count:.1f} {unit}"
        count /= 1024.0
    return f"{count:.1f} PiB"  # pragma: no cover


def check_memory_for_grid(shape: tuple[int, int, int], num_cells: int) -> None:
    """Check that the machine has the memory for a grid's state, before allocating it.

    Raises:
        GridTooLargeError: the state (``BYTES_PER_CELL`` bytes per cell) needs more
            memory than :func:`available_memory_bytes` (the message names both).
            Nothing is checked when the available memory is unknown.
    """
    needed = num_cells * BYTES_PER_CELL
    available = available_memory_bytes()
    if available is not None and needed > available:
        raise GridTooLargeError(
            f"a grid of shape {shape} ({num_cells:,} cells) needs {format_bytes(needed)} "
            f"({BYTES_PER_CELL} bytes per cell), but only {format_bytes(available)} of memory is available"
        )


def allocation_failed(shape: tuple[int, int, int], num_cells: int) -> GridTooLargeError:
    """The error for a grid whose state could not be allocated (raise it ``from None``)."""
    return GridTooLargeError(
        f"a grid of shape {shape} ({num_cells:,} cells) needs {format_bytes(num_cells * BYTES_PER_CELL)}; "
        "allocating it failed"
    )


# -- copy-on-write ------------------------------------------------------------------------------------


class _Probe:
    array: np.ndarray


def _reference_count(owner: object, name: str) -> int:
    return sys.getrefcount(owner.__dict__[name])


_probe = _Probe()
_probe.array = np.zeros(1)
# References to a state array that only its owner holds, as :func:`_reference_count` sees them.
_OWNED_REFERENCES = _reference_count(_probe, "array")
del _probe


def owned_array(owner: object, name: str) -> np.ndarray:
    """The read-only array ``owner.__dict__[name]``, first replaced by a copy if anyone else holds it.

    Copy-on-write: an array that a copy of ``owner`` shares, or that a caller
    still holds, is copied (C order, read-only) before ``owner`` may write it in
    place, so that the other holders never see the write. The caller must hold
    no reference to the array itself when it calls this, and must hold the
    owner's lock from this call to the end of its write, the lock that every
    new holder (a copy, a property read) takes: otherwise a holder may appear
    between the count and the write and see the write.
    """
    if _reference_count(owner, name) > _OWNED_REFERENCES:
        owner.__dict__[name] = owner.__dict__[name].copy()
        owner.__dict__[name].setflags(write=False)
    return owner.__dict__[name]


__all__ = [
    "BYTES_PER_CELL",
    "DEFAULT_SCAN_THREADS",
    "MAX_SCAN_THREADS",
    "allocation_failed",
    "available_memory_bytes",
    "check_memory_for_grid",
    "format_bytes",
    "owned_array",
    "take_work_arrays",
    "validate_threads",
]
