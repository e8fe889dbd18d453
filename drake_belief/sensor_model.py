"""The sensor model: log-odds, and OctoMap's inverse sensor model with its clamping.

How one measurement changes one cell's belief, in OctoMap's terms: a hit adds
``logit(prob_hit)``, a miss adds ``logit(prob_miss)``, and the result is clamped
to ``[logit(clamping_min), logit(clamping_max)]``, in float32 as OctoMap's nodes
are. :class:`drake_belief.grid.OccupancyGrid` applies it to the cells a
measurement touches.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from drake_belief._jit import njit
from drake_belief._validation import is_real, validate_real_array
from drake_belief.errors import InvalidProbabilityError

ArrayLike = np.typing.ArrayLike


def logit(probability: float) -> float:
    """Log-odds log(p / (1 - p)) of a probability (+-inf at 1 and 0)."""
    if probability <= 0.0:
        return -math.inf
    if probability >= 1.0:
        return math.inf
    return math.log(probability / (1.0 - probability))


def probability_from_log_odds(log_odds: ArrayLike) -> np.ndarray:
    """Inverse of :func:`logit`, elementwise, in float64 (exact at +-inf)."""
    values = np.asarray(log_odds, dtype=np.float64)
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-values))


@dataclass(frozen=True)
class SensorModel:
    """Inverse sensor model of OctoMap, stored as probabilities with log-odds accessors.

    Defaults are OctoMap's: ``prob_hit = 0.7`` (log-odds 0.85), ``prob_miss = 0.4``
    (-0.41), ``clamping_min = 0.1192`` (-2.0), ``clamping_max = 0.971`` (3.5).
    """

    prob_hit: float = 0.7  # log-odds 0.847
    prob_miss: float = 0.4  # log-odds -0.405
    clamping_min: float = 0.1192  # log-odds -2.0
    clamping_max: float = 0.971  # log-odds 3.5

    def __post_init__(self):
        for name in ("prob_hit", "prob_miss", "clamping_min", "clamping_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 < float(value) < 1.0:
                raise InvalidProbabilityError(f"SensorModel.{name} must be in (0, 1), got {value!r}")
        if not self.prob_hit > 0.5:
            raise InvalidProbabilityError(f"SensorModel.prob_hit must be > 0.5, got {self.prob_hit!r}")
        if not self.prob_miss < 0.5:
            raise InvalidProbabilityError(f"SensorModel.prob_miss must be < 0.5, got {self.prob_miss!r}")
        if not self.clamping_min < self.clamping_max:
            raise InvalidProbabilityError(
                f"SensorModel.clamping_min {self.clamping_min!r} must be below clamping_max {self.clamping_max!r}"
            )

    # Log-odds are float32 like OctoMap's, so updates round exactly as OctoMap's do.
    @property
    def hit_log_odds(self) -> np.float32:
        return np.float32(logit(self.prob_hit))

    @property
    def miss_log_odds(self) -> np.float32:
        return np.float32(logit(self.prob_miss))

    @property
    def clamping_min_log_odds(self) -> np.float32:
        return np.float32(logit(self.clamping_min))

    @property
    def clamping_max_log_odds(self) -> np.float32:
        return np.float32(logit(self.clamping_max))


def validate_probability_array(values: ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``values`` as float64 of ``shape``, every entry in [0, 1].

    Raises:
        InvalidProbabilityError: another shape, NaN or a value outside [0, 1] (the message names the cell).
    """
    array = validate_real_array(values, name, InvalidProbabilityError)
    if array.shape != shape:
        raise InvalidProbabilityError(f"{name} must have shape {shape}, got {array.shape}")
    bad = ~((array >= 0.0) & (array <= 1.0))  # NaN fails both comparisons
    if np.any(bad):
        where = tuple(int(v) for v in np.argwhere(bad)[0])
        raise InvalidProbabilityError(f"{name} must lie in [0, 1]; got {array[where]!r} at cell {where}")
    return array


def validate_prior(prior: float, name: str = "prior") -> float:
    """``prior`` as a float strictly between 0 and 1.

    Raises:
        InvalidProbabilityError: not a number, NaN, or outside (0, 1).
    """
    if isinstance(prior, np.ndarray) and prior.ndim == 0 and prior.dtype.kind in "iuf":
        prior = prior.item()
    if not is_real(prior):  # a string ("0.3" would parse) or a bool is not a probability
        raise InvalidProbabilityError(f"{name} must be a number in (0, 1), got {prior!r}")
    value = float(prior)
    if not 0.0 < value < 1.0:  # also rejects NaN
        raise InvalidProbabilityError(f"{name} must be strictly between 0 and 1, got {prior!r}")
    return value


@njit
def update_log_odds(log_odds, observed, cells, update, clamp_min, clamp_max):
    """The sensor model's clamp-and-update (OctoMap's ``updateNode`` + ``updateNodeLogOdds``) of each listed flat cell.

    Adds ``update`` (float32) and clamps to [clamp_min, clamp_max], except that a
    hit (update > 0) on a cell at or above ``clamp_max``, or a miss on a cell at
    or below ``clamp_min``, changes nothing (OctoMap's early abort). Each cell
    must be listed once. A compiled kernel on flat arrays; the grid's one
    update path (``OccupancyGrid``) is its caller.
    """
    hit = update > 0.0
    for position in range(cells.shape[0]):
        flat = cells[position]
        value = log_odds[flat]
        if (hit and not value >= clamp_max) or (not hit and not value <= clamp_min):
            value = value + update
            if value < clamp_min:
                value = clamp_min
            elif value > clamp_max:
                value = clamp_max
            log_odds[flat] = value
        observed[flat] = True


# A grid's log-odds come from few sums of the hit and miss updates, clamped: at most this many distinct values
# are looked up in a table of their probabilities; more, and every cell's probability is computed.
DISTINCT_LOG_ODDS_LIMIT = 1024
_TABLE_SLOTS = 4096  # a power of two, above twice the limit (open addressing stays short)


@njit
def _slot(bits, keys, used):  # pragma: no cover (compiled)
    mask = keys.shape[0] - 1
    h = (np.uint64(bits) * np.uint64(2654435761)) & np.uint64(mask)
    while used[h] and keys[h] != bits:
        h = (h + np.uint64(1)) & np.uint64(mask)
    return h


@njit
def _distinct_values(log_odds, swept, limit, slots):  # pragma: no cover (compiled)
    """A hash table of the distinct float32 bit patterns of the unswept cells: (keys, used, index, values,
    changes); ``values`` is empty when there are more than ``limit`` of them; ``changes`` counts the unswept
    cells whose value differs from the unswept cell before them (each costs the fill a table look-up)."""
    keys = np.zeros(slots, dtype=np.uint32)
    used = np.zeros(slots, dtype=np.bool_)
    index = np.zeros(slots, dtype=np.int64)
    values = np.empty(limit, dtype=np.float32)
    bits = log_odds.view(np.uint32)
    count, changes, last, have_last = 0, 0, np.uint32(0), False
    for j in range(bits.shape[0]):
        if swept[j]:
            continue
        b = bits[j]
        if have_last and b == last:
            continue
        last, have_last = b, True
        changes += 1
        h = _slot(b, keys, used)
        if not used[h]:
            if count == limit:
                return keys, used, index, values[:0], changes
            used[h], keys[h], index[h] = True, b, count
            values[count] = log_odds[j]
            count += 1
    return keys, used, index, values[:count], changes


@njit
def _fill_from_table(log_odds, swept, swept_value, keys, used, index, table, out):  # pragma: no cover (compiled)
    bits = log_odds.view(np.uint32)
    last, last_value, have_last = np.uint32(0), 0.0, False
    for j in range(bits.shape[0]):
        if swept[j]:
            out[j] = swept_value
            continue
        b = bits[j]
        if not (have_last and b == last):
            last, last_value, have_last = b, table[index[_slot(b, keys, used)]], True
        out[j] = last_value


def fusion_probabilities_of(log_odds: np.ndarray, swept: np.ndarray, swept_occupancy: float) -> np.ndarray:
    """:func:`probability_from_log_odds` of float32 ``log_odds`` with the ``swept`` cells at ``swept_occupancy``.

    A new float64 array of the same shape, equal bit for bit to computing every
    cell: while the unswept cells hold at most :data:`DISTINCT_LOG_ODDS_LIMIT`
    distinct values (a grid's updates are sums of the hit and miss log-odds,
    clamped) and at most a quarter of the cells differ from the one before,
    their probabilities are computed once each, by the same numpy arithmetic,
    and two compiled passes fill the cells from that table; otherwise numpy
    computes every cell in one array, step by step.
    """
    flat, swept_flat = np.ascontiguousarray(log_odds, dtype=np.float32).reshape(-1), swept.reshape(-1)
    keys, used, index, values, changes = _distinct_values(flat, swept_flat, DISTINCT_LOG_ODDS_LIMIT, _TABLE_SLOTS)
    # The table pays while runs of equal values are long (a grid's free space, its unobserved cells).
    if (values.shape[0] and 4 * changes <= flat.shape[0]) or not flat.shape[0] or swept_flat.all():
        out = np.empty(flat.shape[0], dtype=np.float64)  # numpy's allocation (huge pages where offered)
        table = probability_from_log_odds(values)
        _fill_from_table(flat, swept_flat, float(swept_occupancy), keys, used, index, table, out)
        return out.reshape(np.shape(log_odds))
    # probability_from_log_odds' arithmetic, step by step in one new array (no temporaries per cell).
    probabilities = np.array(log_odds, dtype=np.float64)
    np.negative(probabilities, out=probabilities)
    with np.errstate(over="ignore"):
        np.exp(probabilities, out=probabilities)
    np.add(probabilities, 1.0, out=probabilities)
    np.divide(1.0, probabilities, out=probabilities)
    np.copyto(probabilities, swept_occupancy, where=swept)
    return probabilities


__all__ = [
    "DISTINCT_LOG_ODDS_LIMIT",
    "SensorModel",
    "fusion_probabilities_of",
    "logit",
    "probability_from_log_odds",
    "update_log_odds",
    "validate_prior",
    "validate_probability_array",
]
