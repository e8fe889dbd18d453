"""Brute-force geometry references for the tests."""

from __future__ import annotations


def segment_crosses_box(start, end, lower, upper) -> float:
    """Length (as a fraction of the segment) of the segment's part inside the box (slab method)."""
    t0, t1 = 0.0, 1.0
    direction = end - start
    for axis in range(3):
        if abs(direction[axis]) < 1e-15:
            if not lower[axis] <= start[axis] < upper[axis]:
                return 0.0
            continue
        a = (lower[axis] - start[axis]) / direction[axis]
        b = (upper[axis] - start[axis]) / direction[axis]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return max(0.0, t1 - t0)
