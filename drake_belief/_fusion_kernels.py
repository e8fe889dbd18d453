"""Numba kernels of fusion: per-hypothesis log scores and per-type cell sums.

Private: :mod:`drake_belief.fusion` and :mod:`drake_belief.posterior` validate the arguments and call them.
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._jit import njit
from drake_belief._log_odds import swept_log_odds


@njit
def _log_sigmoid(log_odds):
    """log(1 / (1 + exp(-l))) = min(l, 0) - log1p(exp(-|l|)), exact at +-inf."""
    return min(log_odds, 0.0) - math.log1p(math.exp(-abs(log_odds)))


@njit
def hypothesis_scores_kernel(indices, offsets, log_odds, swept, swept_log_odds, prior_log_odds, num_cells):
    """sum_{j in J(h)} log(p_j / psi) for every hypothesis h (Eqn 14's cell factor, in log space).

    Each cell's log ratio is computed once, the first time an entry reaches it
    (a cell that many samples share costs one ``exp`` and ``log1p``), and read
    back for every later entry; swept cells count at ``swept_log_odds``.

    Args:
        indices, offsets: the belief's footprints (hypothesis h owns
            ``indices[offsets[h]:offsets[h + 1]]``), validated against the grid.
        log_odds: flat float32 log odds of the grid; swept: flat bool swept mask.
        swept_log_odds: log odds of a swept cell; prior_log_odds: the prior psi as log odds
            (an untouched cell gives exactly 0).
        num_cells: the grid's cell count.
    """
    prior_log_sigmoid = _log_sigmoid(prior_log_odds)
    count = offsets.shape[0] - 1
    scores = np.zeros(count, dtype=np.float64)
    if indices.shape[0] == 0:
        return scores
    # Work arrays over the span of flat indices the footprints reach, not the whole grid.
    low, high = indices.min(), indices.max()
    ratio = np.empty(high - low + 1, dtype=np.float64)
    known = np.zeros(high - low + 1, dtype=np.bool_)
    for h in range(count):
        total = 0.0
        for e in range(offsets[h], offsets[h + 1]):
            j = indices[e]
            if not known[j - low]:
                value = swept_log_odds if swept[j] else np.float64(log_odds[j])
                ratio[j - low] = _log_sigmoid(value) - prior_log_sigmoid
                known[j - low] = True
            total += ratio[j - low]
        scores[h] = total
    return scores


@njit
def type_cell_sums_kernel(indices, offsets, probabilities, types, num_types, num_cells):
    """(num_types, num_cells): sum over hypotheses h of type t of P(h) [j in J(h)] (Eqn 10 per type).

    The dense form, kept as the reference of the sums at the covered cells that ``Posterior`` computes
    (:func:`drake_belief._cells.type_sums_near`, the same additions in the same order).
    """
    sums = np.zeros((num_types, num_cells), dtype=np.float64)
    for h in range(offsets.shape[0] - 1):
        p = probabilities[h]
        if p == 0.0:
            continue
        t = types[h]
        for e in range(offsets[h], offsets[h + 1]):
            sums[t, indices[e]] += p
    return sums


@njit
def pair_marginals_kernel(overlaps, p_a, p_b):  # pragma: no cover (compiled)
    """Marginals of the pair joint P(h_a, h_b) ∝ p_a[h_a] p_b[h_b] [no shared cell] (Eqn 14 for two objects).

    One pass over the (H_a, H_b) bool overlap matrix, no (H_a, H_b) float
    array: ``m_a[h] = p_a[h] sum_{k: no overlap} p_b[k]``, ``m_b`` likewise
    (sums over the compatible states, so nothing cancels), and the surviving
    mass ``Z = sum_h m_a[h]``.

    Returns:
        ``(m_a, m_b, Z)``: unnormalised marginals and their common total.
    """
    count_a, count_b = overlaps.shape
    m_a = np.empty(count_a, dtype=np.float64)
    free_b = np.zeros(count_b, dtype=np.float64)
    for h in range(count_a):
        pa = p_a[h]
        if pa == 0.0:
            m_a[h] = 0.0
            continue
        free = 0.0
        for k in range(count_b):
            if not overlaps[h, k]:
                free += p_b[k]
                free_b[k] += pa
        m_a[h] = pa * free
    m_b = p_b * free_b
    return m_a, m_b, m_a.sum()


def cell_log_ratios_kernel(log_odds, swept, swept_log_odds, prior_log_odds):
    """log(p_j / psi) of every cell (swept cells at ``swept_log_odds``), the formula of hypothesis_scores_kernel
    (the whole-grid reference of :class:`FootprintScorer`).

    The result is allocated by numpy, which asks the operating system for huge pages for a large array
    (where it offers them only on request, a first touch of numba's own allocation costs several times more
    per cell than the arithmetic), then filled by a compiled pass.
    """
    ratio = np.empty(log_odds.shape[0], dtype=np.float64)
    _cell_log_ratios_into(log_odds, swept, swept_log_odds, prior_log_odds, ratio)
    return ratio


@njit
def _cell_log_ratios_into(log_odds, swept, swept_log_odds, prior_log_odds, ratio):  # pragma: no cover (compiled)
    prior_log_sigmoid = _log_sigmoid(prior_log_odds)
    swept_ratio = _log_sigmoid(swept_log_odds) - prior_log_sigmoid
    # The formula is a function of the cell's value alone, so a cell at the prior (exactly 0) or at the value
    # of the cell before it takes the value already known, to the bit, without an exp and a log1p.
    last_value, last_ratio = prior_log_odds, 0.0
    for j in range(log_odds.shape[0]):
        if swept[j]:
            ratio[j] = swept_ratio
            continue
        value = np.float64(log_odds[j])
        if value == prior_log_odds:
            ratio[j] = 0.0
        elif value == last_value:
            ratio[j] = last_ratio
        else:
            last_value, last_ratio = value, _log_sigmoid(value) - prior_log_sigmoid
            ratio[j] = last_ratio


@njit
def footprint_sums_kernel(indices, offsets, ratio):  # pragma: no cover (compiled)
    """sum over each footprint of ``ratio`` (per cell), in entry order (as hypothesis_scores_kernel sums)."""
    count = offsets.shape[0] - 1
    scores = np.zeros(count, dtype=np.float64)
    for h in range(count):
        total = 0.0
        for e in range(offsets[h], offsets[h + 1]):
            total += ratio[indices[e]]
        scores[h] = total
    return scores


class FootprintScorer:
    """sum over footprints of log(p_j / psi), each cell's ratio computed once, only at the cells footprints index.

    The per-cell formula of :func:`cell_log_ratios_kernel` and :func:`hypothesis_scores_kernel` (swept cells
    and the robot's cells at ``swept_log_odds``), summed in entry order as :func:`footprint_sums_kernel` sums
    that kernel's whole-grid array: the same numbers to the bit, with no pass over the grid's other cells.
    The ratios are kept over the span of flat indices the footprints reached so far, across calls (the stages
    of one draw score many footprint sets against one grid state); the span grows when a call reaches past it.

    Args:
        log_odds: flat float32 log odds of the grid; swept: its flat bool swept mask (one state, not changed
            while the scorer is used).
        swept_log_odds: log odds of a swept cell; prior_log_odds: the prior psi as log odds.
        robot_mask: a flat bool mask of the grid's cells counted as swept too, or None;
        robot_indices: or their sorted, unique flat indices (int64), or None.
    """

    def __init__(self, log_odds, swept, swept_log_odds, prior_log_odds, robot_mask=None, robot_indices=None):
        self._log_odds, self._swept = log_odds, swept
        self._swept_log_odds, self._prior_log_odds = float(swept_log_odds), float(prior_log_odds)
        self._robot_mask, self._robot_indices = robot_mask, robot_indices
        self._low, self._ratio, self._known = 0, np.zeros(0, dtype=np.float64), np.zeros(0, dtype=np.bool_)
        self._robot = np.zeros(0, dtype=np.bool_)

    @classmethod
    def of_grid(cls, occupancy, robot_mask=None, robot_indices=None) -> FootprintScorer:
        """The scorer of an :class:`~drake_belief.grid.OccupancyGrid`'s state (the robot's cells as above)."""
        state = occupancy.copy()  # one state (copy-on-write: nothing copied)
        return cls(
            state.log_odds.reshape(-1),
            state.swept.reshape(-1),
            swept_log_odds(state),
            float(np.float64(state.prior_log_odds)),
            robot_mask=robot_mask,
            robot_indices=robot_indices,
        )

    def sums(self, indices, offsets):
        """(H,) float64: sum over ``indices[offsets[h]:offsets[h + 1]]`` of each cell's log ratio."""
        count = offsets.shape[0] - 1
        if indices.shape[0] == 0:
            return np.zeros(count, dtype=np.float64)
        low, high = int(indices.min()), int(indices.max())
        if low < self._low or high >= self._low + self._ratio.shape[0]:
            self._grow(low, high)
        robot, robot_low = self._robot, self._low
        if self._robot_mask is not None:
            robot, robot_low = self._robot_mask, 0
        return _footprint_scores(
            indices,
            offsets,
            self._log_odds,
            self._swept,
            robot,
            robot_low,
            self._swept_log_odds,
            self._prior_log_odds,
            self._ratio,
            self._known,
            self._low,
        )

    def _grow(self, low: int, high: int) -> None:
        if self._ratio.shape[0]:
            low, high = min(low, self._low), max(high, self._low + self._ratio.shape[0] - 1)
        ratio = np.empty(high - low + 1, dtype=np.float64)
        known = np.zeros(high - low + 1, dtype=np.bool_)
        if self._ratio.shape[0]:
            start = self._low - low
            ratio[start : start + self._ratio.shape[0]] = self._ratio
            known[start : start + self._known.shape[0]] = self._known
        if self._robot_indices is not None:
            robot = np.zeros(high - low + 1, dtype=np.bool_)
            first, last = np.searchsorted(self._robot_indices, [low, high + 1])
            robot[self._robot_indices[first:last] - low] = True
            self._robot = robot
        self._low, self._ratio, self._known = low, ratio, known


@njit
def _footprint_scores(
    indices, offsets, log_odds, swept, robot, robot_low, swept_log_odds, prior_log_odds, ratio, known, low
):  # pragma: no cover (compiled)
    prior_log_sigmoid = _log_sigmoid(prior_log_odds)
    count = offsets.shape[0] - 1
    scores = np.zeros(count, dtype=np.float64)
    robot_count = robot.shape[0]
    for h in range(count):
        total = 0.0
        for e in range(offsets[h], offsets[h + 1]):
            j = indices[e]
            k = j - low
            if not known[k]:
                r = j - robot_low
                in_robot = r >= 0 and r < robot_count and robot[r]
                value = swept_log_odds if swept[j] or in_robot else np.float64(log_odds[j])
                ratio[k] = _log_sigmoid(value) - prior_log_sigmoid
                known[k] = True
            total += ratio[k]
        scores[h] = total
    return scores
