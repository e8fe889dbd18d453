"""Which hypotheses of two objects share a cell, from sorted cell lists and bitsets (no incidence matrices).

The non-interpenetration factor of Eqn 14 needs, for two objects that may
touch, the pairs (h_a, h_b) of hypotheses whose footprints share a cell. The
dense way multiplies two (H, shared cells) float incidence matrices, a BLAS
product whose speed depends on BLAS threading and machine load. Here:

1. the cells both objects can cover: the intersection of their sorted cell
   lists (``ObjectBelief.cells()``, computed once per belief);
2. for each such cell, the set of B's hypotheses that cover it, as a bitset of
   ceil(H_b / 64) words;
3. for each hypothesis h_a, the OR of the bitsets of its shared cells: the
   hypotheses of B it overlaps.

The work is sum over h_a of |J(h_a) ∩ shared| · H_b / 64 word operations, in
one single-threaded compiled loop, and memory is |shared| · H_b / 8 bytes.
"""

from __future__ import annotations

import numpy as np

from drake_belief._jit import njit
from drake_belief.belief import ObjectBelief


@njit
def _overlap_bitsets(offsets_a, positions_a, offsets_b, positions_b, shared_count, count_b):  # pragma: no cover
    words = (count_b + 63) // 64
    cell_bits = np.zeros((shared_count, words), dtype=np.uint64)
    for h in range(offsets_b.shape[0] - 1):
        word = h >> 6
        bit = np.uint64(1) << np.uint64(h & 63)
        for e in range(offsets_b[h], offsets_b[h + 1]):
            p = positions_b[e]
            if p >= 0:
                cell_bits[p, word] |= bit
    count_a = offsets_a.shape[0] - 1
    result = np.zeros((count_a, count_b), dtype=np.bool_)
    row = np.zeros(words, dtype=np.uint64)
    for h in range(count_a):
        row[:] = 0
        touched = False
        for e in range(offsets_a[h], offsets_a[h + 1]):
            p = positions_a[e]
            if p >= 0:
                touched = True
                for w in range(words):
                    row[w] |= cell_bits[p, w]
        if touched:
            for index in range(count_b):
                result[h, index] = (row[index >> 6] >> np.uint64(index & 63)) & np.uint64(1) != 0
    return result


@njit
def _positions_from_lookup(indices, lookup, low):  # pragma: no cover (compiled)
    span = lookup.shape[0]
    positions = np.empty(indices.shape[0], dtype=np.int64)
    for e in range(indices.shape[0]):
        offset = indices[e] - low
        positions[e] = lookup[offset] if 0 <= offset < span else -1
    return positions


def _shared_positions(belief: ObjectBelief, shared: np.ndarray) -> np.ndarray:
    """For each footprint entry, its index in ``shared``, or -1 where the cell is not shared.

    A lookup table over the flat-index span of the shared cells when that span
    is compact (one pass over the entries), a binary search otherwise.
    """
    indices = belief.footprint_indices
    low, span = int(shared[0]), int(shared[-1]) - int(shared[0]) + 1
    if span <= max(4 * indices.shape[0], 1 << 16):
        lookup = np.full(span, -1, dtype=np.int64)
        lookup[shared - low] = np.arange(shared.shape[0])
        return _positions_from_lookup(indices, lookup, low)
    position = np.minimum(np.searchsorted(shared, indices), shared.shape[0] - 1)
    return np.where(shared[position] == indices, position, -1).astype(np.int64)


def footprint_overlaps_sparse(belief_a: ObjectBelief, belief_b: ObjectBelief) -> np.ndarray:
    """Bool (H_a, H_b): do hypothesis h_a of one object and h_b of the other share a cell.

    The same answer as ``drake_belief.fusion.footprint_overlaps``, without
    incidence matrices or BLAS (see the module docstring for the cost).
    """
    shared = np.intersect1d(belief_a.cells(), belief_b.cells(), assume_unique=True)
    if shared.size == 0:
        return np.zeros((belief_a.num_hypotheses, belief_b.num_hypotheses), dtype=bool)
    return _overlap_bitsets(
        belief_a.footprint_offsets,
        _shared_positions(belief_a, shared),
        belief_b.footprint_offsets,
        _shared_positions(belief_b, shared),
        shared.shape[0],
        belief_b.num_hypotheses,
    )
