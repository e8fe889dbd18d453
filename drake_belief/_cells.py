"""Cell posteriors computed only where they differ from the grid's own (near objects).

``Posterior.occupancy`` is P(m_j occupied | z, w) = s_j + p_j (1 - s_j) (Eqns 6
and 10), where s_j = sum_i P(m_j = object i | z, w) is zero at every cell that
no footprint covers; there the cell posterior is the grid's own p_j. So a
posterior needs only

* the sorted cells that some footprint covers and their s_j (16 bytes per
  covered cell, :func:`sparse_object_cells`), and
* the grid's fusion probabilities p_j (swept cells at ``swept_occupancy``),
  which depend on the grid alone: :func:`grid_fusion_probabilities` computes
  them once per grid state and shares them between every posterior of that
  state (:attr:`OccupancyGrid.state_id` names the state: updates may write the
  arrays in place, so their identity does not).

The dense occupancy is then a copy of the grid's probabilities with the covered
cells overwritten (:func:`sparse_occupancy`): per query, O(covered cells) of
arithmetic and one copy, instead of a bincount over every cell, a fresh sigmoid
of every cell and three temporaries (32 bytes per cell).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np

from drake_belief._jit import njit
from drake_belief.grid import OccupancyGrid

# Grid states whose fusion probabilities are kept (a posterior of the current state and one of the previous).
_CACHE_SIZE = 2
_cache: list[tuple[tuple, np.ndarray]] = []
_cache_lock = threading.Lock()


def _state_key(occupancy: OccupancyGrid) -> tuple:
    return (occupancy.state_id, float(occupancy.swept_occupancy))


def grid_fusion_probabilities(occupancy: OccupancyGrid) -> np.ndarray:
    """``occupancy.fusion_probabilities()``, read-only, computed once per grid state.

    The value is kept for the last ``_CACHE_SIZE`` grid states and returned
    again for any grid or snapshot in the same state (the same ``state_id``).
    """
    snapshot = occupancy.copy()  # the key and the values of one state, whatever another thread does to the grid
    key = _state_key(snapshot)
    with _cache_lock:
        for cached_key, values in _cache:
            if cached_key == key:
                return values
    values = snapshot.fusion_probabilities()
    values.setflags(write=False)
    with _cache_lock:
        if all(cached_key != key for cached_key, _ in _cache):  # another thread may have filled it meanwhile
            _cache.insert(0, (key, values))
            del _cache[_CACHE_SIZE:]
    return values


@njit
def _add_footprint_sums(indices, offsets, probabilities, sums, low):  # pragma: no cover (compiled)
    """sums[j - low] += P(h) for every entry j of every hypothesis h, in entry order."""
    for h in range(offsets.shape[0] - 1):
        p = probabilities[h]
        for e in range(offsets[h], offsets[h + 1]):
            sums[indices[e] - low] += p


def sparse_object_cells(posteriors: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """The cells that some footprint covers, and s_j there.

    Args:
        posteriors: objects with ``.belief`` (an :class:`~drake_belief.ObjectBelief`)
            and ``.probabilities`` (H,), such as ``Posterior.objects``.

    Returns:
        ``(cells, s)``: sorted unique flat cell indices (int64) and
        s_j = sum over the objects and their hypotheses of P(h) [j in J(h)],
        clipped to 1, at those cells. Summed in the order of
        ``Posterior.object_cell_probability`` (the footprint entries of every
        object, concatenated), so the values are the same bit for bit.
    """
    if not posteriors:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    cell_sets = [p.belief.cells() for p in posteriors]  # cached per belief
    cells = cell_sets[0] if len(cell_sets) == 1 else np.unique(np.concatenate(cell_sets))
    if cells.shape[0] == 0:
        return cells, np.zeros(0)
    entries = sum(p.belief.footprint_indices.shape[0] for p in posteriors)
    low, span = int(cells[0]), int(cells[-1]) - int(cells[0]) + 1
    if span <= max(4 * entries, 1 << 16):
        # The covered cells span a compact range of flat indices (one object, or a few close together):
        # one compiled pass over the entries into that range, then the covered cells picked out,
        # O(entries + span), no per-entry temporaries.
        dense = np.zeros(span)
        for p in posteriors:
            _add_footprint_sums(
                p.belief.footprint_indices,
                p.belief.footprint_offsets,
                np.asarray(p.probabilities, dtype=np.float64),
                dense,
                low,
            )
        sums = dense[cells - low]
    else:
        indices = np.concatenate([p.belief.footprint_indices for p in posteriors])
        weights = np.concatenate([np.repeat(p.probabilities, p.belief.footprint_sizes) for p in posteriors])
        sums = np.bincount(np.searchsorted(cells, indices), weights=weights, minlength=cells.shape[0])
    return cells, np.minimum(sums, 1.0)


def sparse_occupancy(occupancy: OccupancyGrid, cells: np.ndarray, object_cells: np.ndarray) -> np.ndarray:
    """P(m_j occupied | z, w) for every cell: the grid's p_j, with s_j + p_j (1 - s_j) at ``cells``.

    Args:
        occupancy: the grid (or the posterior's snapshot of it).
        cells: sorted flat cell indices that some footprint covers.
        object_cells: s_j at those cells.

    Returns:
        float64 array of ``grid.shape`` (a new, writable array).
    """
    values = np.array(grid_fusion_probabilities(occupancy))  # a copy
    flat = values.reshape(-1)
    p = flat[cells]
    flat[cells] = object_cells + p * (1.0 - object_cells)
    return values


def occupancy_near_objects(
    occupancy: OccupancyGrid, cells: np.ndarray, object_cells: np.ndarray, robot_cells: np.ndarray | None = None
) -> np.ndarray:
    """s_j + p_j (1 - s_j) at the given cells only (elsewhere the posterior is the grid's p_j); a bool mask
    ``robot_cells`` of the grid's shape counts those cells as swept too (read at ``cells`` only)."""
    log_odds = occupancy.log_odds.reshape(-1)[cells].astype(np.float64)
    with np.errstate(over="ignore"):
        p = 1.0 / (1.0 + np.exp(-log_odds))
    p[occupancy.swept.reshape(-1)[cells]] = occupancy.swept_occupancy
    if robot_cells is not None:
        p[robot_cells.reshape(-1)[cells]] = occupancy.swept_occupancy
    return object_cells + p * (1.0 - object_cells)


@njit
def _type_sums_at_cells(indices, offsets, probabilities, types, num_types, cells):  # pragma: no cover (compiled)
    """(num_types, len(cells)): sum over hypotheses h of type t of P(h) [j in J(h)], at the sorted ``cells``
    (which must hold every footprint entry), added in the order of the dense per-type sums (so bit for bit)."""
    count = cells.shape[0]
    sums = np.zeros((num_types, count), dtype=np.float64)
    if count == 0:
        return sums
    low = cells[0]
    span = cells[-1] - low + 1
    compact = span <= 4 * indices.shape[0] + 65536
    local = np.empty(span if compact else 0, dtype=np.int64)
    if compact:
        for k in range(count):
            local[cells[k] - low] = k
    for h in range(offsets.shape[0] - 1):
        p = probabilities[h]
        if p == 0.0:
            continue
        t = types[h]
        for e in range(offsets[h], offsets[h + 1]):
            k = local[indices[e] - low] if compact else np.searchsorted(cells, indices[e])
            sums[t, k] += p
    return sums


def type_sums_near(belief, probabilities: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """An explicit object's per-type cell sums at the cells its footprints cover, nothing per grid cell.

    Args:
        belief: an :class:`~drake_belief.ObjectBelief` (its ``types``; none: all type 0).
        probabilities: (H,) P(h) of its hypotheses.

    Returns:
        ``(cells, sums, num_types)``: ``belief.cells()`` (sorted, read-only), the (num_types, len(cells))
        sums there (read-only), equal bit for bit to ``Posterior.type_cell_sums`` at those cells (it is
        zero elsewhere), and the number of types (the largest type index + 1).
    """
    types = belief.types if belief.types is not None else np.zeros(belief.num_hypotheses, dtype=np.int64)
    num_types = int(types.max()) + 1 if types.size else 1
    cells = belief.cells()
    sums = _type_sums_at_cells(
        belief.footprint_indices,
        belief.footprint_offsets,
        np.asarray(probabilities, dtype=np.float64),
        types,
        num_types,
        cells,
    )
    sums.setflags(write=False)
    return cells, sums, num_types


def scatter(num_cells: int, cells: np.ndarray, values: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    """A new array (rows of ``values``, num_cells) of ``dtype``: zero, with ``values`` (cast) at ``cells``.

    ``values`` is 1-D (one per cell) or 2-D (rows of them). The zeros come from ``np.zeros`` (pages the
    operating system zeroes when first touched), so only the pages that hold a covered cell are written.
    """
    result = np.zeros(values.shape[:-1] + (num_cells,), dtype=dtype)
    result[..., cells] = values
    return result
