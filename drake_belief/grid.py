"""Voxel grids and the occupancy grid (the paper's metric filter, Sec. III).

A :class:`VoxelGrid` is the index math of a dense axis-aligned grid: ``shape``
cells of edge ``resolution`` whose lowest corner is ``origin``. Cell ``(i, j, k)``
spans ``origin + [i, i+1) * resolution`` along x (and likewise y, z), so when the
origin is a multiple of the resolution the cell boundaries are OctoMap's
(OctoMap keys are ``floor(coordinate / resolution)``). Flat indices are C-order
over ``shape``; a 1-D world of the paper is ``shape=(C, 1, 1)`` and its flat index
is the cell number.

An :class:`OccupancyGrid` stores per-cell log-odds (float32, as OctoMap), which
cells were ever observed, and which cells the robot swept without contact.
"""

from __future__ import annotations

import collections
import itertools
import math
import numbers
import os
import sys
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_belief import _ray_selection, _raycast
from drake_belief._jit import njit
from drake_belief._validation import (
    MAX_GRID_UNITS,
    validate_depth,
    validate_max_range,
    validate_points,
    validate_rigid_transform,
    validate_vector3,
)
from drake_belief.camera import PinholeIntrinsics
from drake_belief.errors import (
    CellOutOfGridError,
    GridTooLargeError,
    InvalidGridError,
    InvalidParameterError,
    InvalidProbabilityError,
    InvalidSensorDataError,
)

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


class VoxelGrid:
    """A dense axis-aligned voxel grid: shape, resolution and lowest corner.

    Args:
        shape: number of cells along x, y and z (three positive integers).
        resolution: cell edge length in metres (positive, finite).
        origin: the lowest corner of cell (0, 0, 0), in the world frame.

    Raises:
        InvalidGridError: a shape with zero cells or not of three integers, a
            non-positive or non-finite resolution, a non-finite origin; a
            resolution so small that 1 / resolution overflows, a non-finite
            upper corner, or coordinates beyond 2**32 cells from zero, where
            a point cannot be placed in its cell to a cell's precision.
    """

    __slots__ = ("_shape", "_resolution", "_origin", "_unit_scale", "_unit_shift", "_aligned")

    def __init__(
        self,
        shape: Sequence[int],
        resolution: float,
        origin: Sequence[float] = (0.0, 0.0, 0.0),
    ):
        try:
            shape_tuple = tuple(int(n) for n in shape)
            if any(int(n) != n for n in shape):
                raise ValueError
        except (TypeError, ValueError):
            raise InvalidGridError(f"grid shape must be three integers, got {shape!r}") from None
        if len(shape_tuple) != 3:
            raise InvalidGridError(f"grid shape must have three entries (x, y, z), got {shape!r}")
        if any(n <= 0 for n in shape_tuple):
            raise InvalidGridError(f"grid shape {shape_tuple!r} has zero cells; every entry must be >= 1")
        try:
            resolution_value = float(resolution)
        except (TypeError, ValueError):
            raise InvalidGridError(f"grid resolution must be a number, got {resolution!r}") from None
        if not math.isfinite(resolution_value) or resolution_value <= 0.0:
            raise InvalidGridError(f"grid resolution must be positive and finite, got {resolution!r}")
        origin_array = np.array(origin, dtype=np.float64).reshape(-1)
        if origin_array.shape != (3,) or not np.all(np.isfinite(origin_array)):
            raise InvalidGridError(f"grid origin must be three finite numbers, got {origin!r}")
        if math.prod(shape_tuple) >= 2**62:
            raise InvalidGridError(f"grid shape {shape_tuple!r} has too many cells for 64-bit flat indices")
        # The grid's arithmetic: 1 / resolution finite (a subnormal resolution is not), the upper corner
        # finite, and every cell boundary representable to a small fraction of a cell in grid units.
        unit_scale = 1.0 / resolution_value
        with np.errstate(over="ignore", invalid="ignore"):
            upper = origin_array + np.array(shape_tuple, dtype=np.float64) * resolution_value
            extent_units = np.abs(origin_array) * unit_scale + np.array(shape_tuple, dtype=np.float64)
        if not math.isfinite(unit_scale):
            raise InvalidGridError(f"grid resolution {resolution!r} is too small: 1 / resolution is not finite")
        if not np.all(np.isfinite(upper)):
            raise InvalidGridError(
                f"grid of shape {shape_tuple!r} at resolution {resolution!r} from origin {origin_array.tolist()!r} "
                f"has a non-finite upper corner {upper.tolist()!r}"
            )
        if not np.all(extent_units < MAX_GRID_UNITS):
            raise InvalidGridError(
                f"grid of shape {shape_tuple!r} at resolution {resolution!r} from origin {origin_array.tolist()!r} "
                f"spans coordinates beyond 2**32 cells, where a coordinate cannot be represented to a cell's precision"
            )
        origin_array.setflags(write=False)
        self._shape = shape_tuple
        self._resolution = resolution_value
        self._origin = origin_array
        # World to grid units the way OctoMap computes keys, coordinate * (1 / resolution):
        # when the origin is a multiple of the resolution, the origin's key is subtracted
        # (``aligned``), so floor(units) is OctoMap's key minus the origin's, exactly.
        self._unit_scale = unit_scale
        origin_units = origin_array * self._unit_scale
        origin_key = np.round(origin_units)
        self._aligned = bool(np.all(np.abs(origin_units - origin_key) <= 1e-9 * np.maximum(1.0, np.abs(origin_units))))
        self._unit_shift = origin_key if self._aligned else np.zeros(3)
        self._unit_shift.setflags(write=False)

    # -- basic properties --------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int]:
        """Cells along x, y, z."""
        return self._shape

    @property
    def resolution(self) -> float:
        """Cell edge length in metres."""
        return self._resolution

    @property
    def origin(self) -> np.ndarray:
        """Lowest corner of cell (0, 0, 0) (read-only array of 3)."""
        return self._origin

    @property
    def num_cells(self) -> int:
        """Total number of cells."""
        return self._shape[0] * self._shape[1] * self._shape[2]

    @property
    def lower(self) -> np.ndarray:
        """Lowest corner of the grid (same as ``origin``)."""
        return self._origin.copy()

    @property
    def upper(self) -> np.ndarray:
        """Highest corner of the grid."""
        return self._origin + np.array(self._shape, dtype=np.float64) * self._resolution

    def __repr__(self) -> str:
        return (
            f"VoxelGrid(shape={self._shape}, resolution={self._resolution!r}, "
            f"origin={tuple(float(v) for v in self._origin)})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, VoxelGrid):
            return NotImplemented
        return (
            self._shape == other._shape
            and self._resolution == other._resolution
            and bool(np.array_equal(self._origin, other._origin))
        )

    def __hash__(self) -> int:
        return hash((self._shape, self._resolution, tuple(self._origin.tolist())))

    def to_dict(self) -> dict:
        """A JSON-compatible description; :meth:`from_dict` restores it exactly."""
        return {
            "shape": list(self._shape),
            "resolution": self._resolution,
            "origin": [float(v) for v in self._origin],
        }

    @classmethod
    def from_dict(cls, data: dict) -> VoxelGrid:
        """Inverse of :meth:`to_dict`."""
        return cls(shape=data["shape"], resolution=data["resolution"], origin=data["origin"])

    # -- index math ----------------------------------------------------------
    @property
    def unit_transform(self) -> tuple[float, np.ndarray, bool]:
        """``(scale, shift, aligned)`` of :meth:`to_units` (for compiled kernels that repeat it)."""
        return self._unit_scale, self._unit_shift, self._aligned

    def to_units(self, points: ArrayLike) -> np.ndarray:
        """Points in grid units (N, 3): cell (i, j, k) is [i, i+1) x [j, j+1) x [k, k+1).

        Computed as OctoMap computes its keys (``coordinate * (1 / resolution)``,
        minus the origin's key when the origin is a multiple of the resolution),
        so that cell membership is OctoMap's, and the sensor integration's,
        to the last bit.
        """
        points_array = _as_points(points, "points")
        if self._aligned:
            return points_array * self._unit_scale - self._unit_shift
        return (points_array - self._origin) * self._unit_scale

    def point_to_index(self, points: ArrayLike) -> np.ndarray:
        """3-D cell index (int64, shape (N, 3)) of each point; not bounds-checked.

        Points on a boundary between two cells belong to the higher cell (floor).
        Use :meth:`contains_index` or :meth:`point_to_flat_index` to check bounds.
        """
        return np.floor(self.to_units(points)).astype(np.int64)

    def contains_index(self, indices: ArrayLike) -> np.ndarray:
        """Bool array (N,): is each 3-D index a cell of the grid."""
        index_array = np.asarray(indices).reshape(-1, 3)
        shape = np.array(self._shape)
        return np.all((index_array >= 0) & (index_array < shape), axis=1)

    def contains_point(self, points: ArrayLike) -> np.ndarray:
        """Bool array (N,): does each point lie in a cell of the grid (NaN: False)."""
        relative = self.to_units(points)
        with np.errstate(invalid="ignore"):
            inside = (relative >= 0) & (relative < np.array(self._shape))
        return np.all(inside, axis=1)

    def point_to_flat_index(self, points: ArrayLike) -> np.ndarray:
        """Flat index of each point's cell, or -1 where the point is outside the grid."""
        points_array = _as_points(points, "points")
        inside = self.contains_point(points_array)
        flat = np.full(points_array.shape[0], -1, dtype=np.int64)
        if np.any(inside):
            flat[inside] = self.flat_index(self.point_to_index(points_array[inside]))
        return flat

    def flat_index(self, indices: ArrayLike) -> np.ndarray:
        """Flat C-order index (int64, shape (N,)) of each 3-D index.

        Raises:
            CellOutOfGridError: an index outside the grid (the message names it).
        """
        index_array = np.asarray(indices)
        if index_array.size and not np.issubdtype(index_array.dtype, np.integer):
            raise CellOutOfGridError(f"cell indices must be integers, got dtype {index_array.dtype}")
        index_array = index_array.reshape(-1, 3).astype(np.int64)
        inside = self.contains_index(index_array)
        if not np.all(inside):
            bad = index_array[~inside][0]
            raise CellOutOfGridError(f"cell index {tuple(int(v) for v in bad)} is outside grid shape {self._shape}")
        return np.ravel_multi_index(index_array.T, self._shape).astype(np.int64)

    def grid_index(self, flat_indices: ArrayLike) -> np.ndarray:
        """3-D index (int64, shape (N, 3)) of each flat index.

        Raises:
            CellOutOfGridError: a flat index outside ``[0, num_cells)``.
        """
        flat = check_flat_indices(self, flat_indices, what="flat index")
        return np.stack(np.unravel_index(flat, self._shape), axis=1).astype(np.int64)

    def cell_center(self, indices: ArrayLike) -> np.ndarray:
        """Centre (float64, shape (N, 3)) of each 3-D cell index (not bounds-checked)."""
        index_array = np.asarray(indices, dtype=np.float64).reshape(-1, 3)
        return self._origin + (index_array + 0.5) * self._resolution

    def flat_cell_center(self, flat_indices: ArrayLike) -> np.ndarray:
        """Centre (shape (N, 3)) of each flat cell index."""
        return self.cell_center(self.grid_index(flat_indices))

    def cell_centers(self) -> np.ndarray:
        """Centres of all cells, shape ``shape + (3,)``."""
        axes = [self._origin[a] + (np.arange(n) + 0.5) * self._resolution for a, n in enumerate(self._shape)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def index_range_of_box(self, lower: ArrayLike, upper: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Index bounds ``[begin, end)`` of the cells whose centres may lie in a world box.

        The result is clipped to the grid; ``end <= begin`` on an axis means no cell.
        """
        lower_array = np.asarray(lower, dtype=np.float64)
        upper_array = np.asarray(upper, dtype=np.float64)
        shape = np.array(self._shape)
        # Clipped before the conversion to integers, so a huge box cannot overflow int64.
        begin = np.clip(np.ceil((lower_array - self._origin) / self._resolution - 0.5 - 1e-9), 0, shape)
        end = np.clip(np.floor((upper_array - self._origin) / self._resolution - 0.5 + 1e-9) + 1, 0, shape)
        return begin.astype(np.int64), end.astype(np.int64)


def _as_points(points: ArrayLike, name: str) -> np.ndarray:
    try:
        array = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be an (N, 3) array of numbers, got {points!r}") from None
    if array.ndim == 1 and array.shape[0] == 3:
        array = array.reshape(1, 3)
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidParameterError(f"{name} must have shape (N, 3), got {array.shape}")
    return array


def check_flat_indices(
    grid: VoxelGrid,
    flat_indices: ArrayLike,
    what: str = "cell index",
    error: type[CellOutOfGridError] = CellOutOfGridError,
) -> np.ndarray:
    """Validate flat cell indices against a grid and return them as int64 (1-D).

    Raises:
        CellOutOfGridError (or ``error``): a non-integer array, or an index
            outside ``[0, grid.num_cells)``; the message names the first bad one.
    """
    array = np.asarray(flat_indices)
    if array.size == 0:
        return np.zeros(0, dtype=np.int64)
    if not np.issubdtype(array.dtype, np.integer):
        raise error(f"{what}s must be integers, got dtype {array.dtype}")
    array = array.reshape(-1).astype(np.int64)
    bad = (array < 0) | (array >= grid.num_cells)
    if np.any(bad):
        raise error(f"{what} {int(array[bad][0])} is outside the grid of {grid.num_cells} cells (shape {grid.shape})")
    return array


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


def _validate_probability_array(values: ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != shape:
        raise InvalidProbabilityError(f"{name} must have shape {shape}, got {array.shape}")
    bad = ~((array >= 0.0) & (array <= 1.0))  # NaN fails both comparisons
    if np.any(bad):
        where = tuple(int(v) for v in np.argwhere(bad)[0])
        raise InvalidProbabilityError(f"{name} must lie in [0, 1]; got {array[where]!r} at cell {where}")
    return array


def _validate_prior(prior: float, name: str = "prior") -> float:
    try:
        value = float(prior)
    except (TypeError, ValueError):
        raise InvalidProbabilityError(f"{name} must be a number in (0, 1), got {prior!r}") from None
    if not 0.0 < value < 1.0:  # also rejects NaN
        raise InvalidProbabilityError(f"{name} must be strictly between 0 and 1, got {prior!r}")
    return value


@dataclass(frozen=True)
class IntegrationStats:
    """What one call of ``integrate_points`` / ``integrate_depth_image`` did.

    Attributes:
        points_total: points given (pixels, for a depth image).
        points_integrated: points that cast a ray ending at a return, including
            those cut at max range.
        points_skipped_nonfinite: points skipped because a coordinate is NaN or
            +-inf (for a depth image: NaN pixels, and no-return pixels that did not
            carve free space).
        points_cut_at_max_range: integrated points farther than ``max_range``,
            whose ray was cut there and updated free cells only.
        points_too_close: depth-image pixels at 0 (Drake: closer than the
            camera's minimum depth); skipped. Always 0 for a point cloud.
        no_return_rays_carved: depth-image pixels with no return (+inf) whose ray
            carved free space up to ``max_range``. Always 0 for a point cloud.
        cells_hit: grid cells updated as occupied.
        cells_freed: grid cells updated as free.
    """

    points_total: int = 0
    points_integrated: int = 0
    points_skipped_nonfinite: int = 0
    points_cut_at_max_range: int = 0
    points_too_close: int = 0
    no_return_rays_carved: int = 0
    cells_hit: int = 0
    cells_freed: int = 0

    @property
    def cells_updated(self) -> int:
        """Cells updated by the scan (hit or freed)."""
        return self.cells_hit + self.cells_freed


@njit
def _update_cells(log_odds, observed, cells, update, clamp_min, clamp_max):
    """The one clamp-and-update: OctoMap's ``updateNode`` + ``updateNodeLogOdds`` on each listed flat cell.

    Adds ``update`` (float32) and clamps to [clamp_min, clamp_max], except that a
    hit (update > 0) on a cell at or above ``clamp_max``, or a miss on a cell at
    or below ``clamp_min``, changes nothing (OctoMap's early abort). Each cell
    must be listed once.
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


# Work arrays of grids that are gone, all zero, for the next grid of the same size (a new grid's first scan
# then does not pay for zeroing and first-touching its marks), least recently returned dropped first.
_IDLE_WORK_LOCK = threading.Lock()
_IDLE_WORK: collections.OrderedDict[int, tuple[np.ndarray, np.ndarray]] = collections.OrderedDict()
_IDLE_WORK_BYTES = 512 * 2**20


def _take_work_arrays(num_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """A scan's (marks, dirty flags) for a grid of ``num_cells``: an idle pair, or new ones (calloc, lazy pages)."""
    with _IDLE_WORK_LOCK:
        arrays = _IDLE_WORK.pop(num_cells, None)
    if arrays is None:
        arrays = np.zeros(num_cells, dtype=np.uint8), _raycast.dirty_flags(num_cells)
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


# Threads that cast one scan's rays unless a call says otherwise: both cores of a two-core machine.
DEFAULT_SCAN_THREADS = max(
    1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))
)
_MAX_SCAN_THREADS = 64


def _validate_threads(threads: int | None) -> int:
    """The scan's thread count: ``DEFAULT_SCAN_THREADS`` for None, else an int in [1, 64]."""
    if threads is None:
        return DEFAULT_SCAN_THREADS
    if (
        isinstance(threads, (bool, np.bool_))
        or not isinstance(threads, numbers.Integral)
        or not (1 <= threads <= _MAX_SCAN_THREADS)
    ):
        raise InvalidParameterError(f"threads must be an int from 1 to {_MAX_SCAN_THREADS} or None, got {threads!r}")
    return int(threads)


# Bytes of state per cell: log-odds (float32), observed, swept, and a scan's work byte (and 1/64 byte of flags).
_BYTES_PER_CELL = 7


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


def _format_bytes(count: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if count < 1024.0 or unit == "PiB":
            return f"{count:.1f} {unit}"
        count /= 1024.0
    return f"{count:.1f} PiB"  # pragma: no cover


class _Probe:
    pass


# Every state of every grid in this process gets a new number (see OccupancyGrid.state_id).
_STATE_IDS = itertools.count(1)


def _reference_count(owner: object, name: str) -> int:
    return sys.getrefcount(owner.__dict__[name])


_probe = _Probe()
_probe.array = np.zeros(1)
# References to a state array that only its grid holds, as :func:`_reference_count` sees them.
_OWNED_REFERENCES = _reference_count(_probe, "array")
del _probe


class OccupancyGrid:
    """Per-cell occupancy log-odds with an observed mask and a swept mask.

    This is the metric filter of the paper: every cell starts at the prior psi
    and is updated independently. ``log_odds`` holds log(p / (1 - p)) in float32
    (OctoMap's precision). ``observed`` records cells that were ever updated, so
    "unknown" differs from "at the prior". ``swept`` records cells that the
    robot's body occupied without contact (Sec. VI-C); fusion treats them as
    observed empty with occupancy ``swept_occupancy``.

    The grid owns every update (point clouds, depth images, hit and miss
    cells, swept masks), with one clamp-and-update routine, as OctoMap's
    ``OccupancyOcTreeBase`` does. An update writes only the cells it touches,
    so a scan costs what it touches, not the grid's size.

    Copy-on-write: :meth:`copy` (and ``fuse``'s snapshot, and a Drake context's
    clone) shares the state arrays instead of copying them, and the arrays are
    read-only. An update writes an array in place only when no one else holds
    it (no copy of the grid, no array handed out by ``log_odds``, ``observed``
    or ``swept`` and still referenced): otherwise it first copies that array.
    So a copy, or an array read earlier, never sees a later update.

    Args:
        grid: the voxel grid.
        prior: psi, the prior probability that a cell holds stuff, in (0, 1).
        sensor_model: OctoMap-style hit / miss / clamping parameters.
        swept_occupancy: occupancy that fusion uses for swept cells, in (0, 1);
            small but not 0 so that a slightly wrong robot model cannot make the
            belief inconsistent.

    Raises:
        InvalidProbabilityError: a prior of 0 or 1 (or NaN), a swept occupancy outside (0, 1).
        GridTooLargeError: the grid's state (7 bytes per cell) needs more memory
            than the machine has available (the message names the size).
    """

    def __init__(
        self,
        grid: VoxelGrid,
        prior: float = 0.5,
        sensor_model: SensorModel | None = None,
        swept_occupancy: float = 0.001,
    ):
        if not isinstance(grid, VoxelGrid):
            raise TypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
        self._grid = grid
        self._prior = _validate_prior(prior)
        self._swept_occupancy = _validate_prior(swept_occupancy, "swept_occupancy")
        self._sensor_model = sensor_model if sensor_model is not None else SensorModel()
        if not isinstance(self._sensor_model, SensorModel):
            raise TypeError(f"sensor_model must be a SensorModel, got {type(sensor_model).__name__}")
        needed = grid.num_cells * _BYTES_PER_CELL
        available = available_memory_bytes()
        if available is not None and needed > available:
            raise GridTooLargeError(
                f"a grid of shape {grid.shape} ({grid.num_cells:,} cells) needs {_format_bytes(needed)} "
                f"({_BYTES_PER_CELL} bytes per cell), but only {_format_bytes(available)} of memory is available"
            )
        self._marks = self._dirty = None
        try:
            self.reset()
        except MemoryError:
            raise GridTooLargeError(
                f"a grid of shape {grid.shape} ({grid.num_cells:,} cells) needs {_format_bytes(needed)}; "
                "allocating it failed"
            ) from None

    # -- parameters ------------------------------------------------------------
    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def prior(self) -> float:
        """psi, as given."""
        return self._prior

    @property
    def prior_log_odds(self) -> np.float32:
        """logit(psi) in the grid's float32 precision: the value of an untouched cell."""
        return np.float32(logit(self._prior))

    @property
    def effective_prior(self) -> float:
        """psi as the grid stores it (float32 log-odds): the value fusion divides by."""
        return float(probability_from_log_odds(self.prior_log_odds))

    @property
    def sensor_model(self) -> SensorModel:
        return self._sensor_model

    @property
    def swept_occupancy(self) -> float:
        return self._swept_occupancy

    # -- state (read-only; change it through the methods) --------------------------
    @property
    def log_odds(self) -> np.ndarray:
        """float32 array of ``grid.shape`` (read-only; later updates never change it)."""
        return self._log_odds

    @property
    def observed(self) -> np.ndarray:
        """bool array of ``grid.shape``: has the cell ever been updated (read-only; later updates never change it)."""
        return self._observed

    @property
    def swept(self) -> np.ndarray:
        """bool array of ``grid.shape``: swept by the robot without contact (read-only; never changed later)."""
        return self._swept

    @property
    def state_id(self) -> int:
        """A number that changes whenever this grid's state changes, shared by copies that share the state.

        Updates may write the state arrays in place (copy-on-write), so the
        identity of ``log_odds`` does not tell two states apart; this does. A
        value computed from the state (say, fusion probabilities) can be kept
        under this key. Unique within the process (an unpickled grid gets a new one).
        """
        return self._state_id

    def probabilities(self) -> np.ndarray:
        """P(m_j occupied | w_j) for every cell, float64 array of ``grid.shape``."""
        return probability_from_log_odds(self._log_odds)

    def fusion_probabilities(self) -> np.ndarray:
        """The p_j that fusion uses: :meth:`probabilities`, with swept cells at ``swept_occupancy``."""
        probabilities = self.probabilities()
        probabilities[self._swept] = self._swept_occupancy
        return probabilities

    # -- setting state -----------------------------------------------------------
    def set_probabilities(self, probabilities: ArrayLike, observed: ArrayLike | None = None) -> None:
        """Set P(m_j occupied | w_j) of every cell directly (no clamping).

        Args:
            probabilities: array of ``grid.shape`` in [0, 1]; 0 and 1 are allowed
                and mean certainly free / occupied.
            observed: bool array of ``grid.shape``; by default the cells observed
                before, and every cell whose value differs from the prior.

        Raises:
            InvalidProbabilityError: wrong shape, NaN or a value outside [0, 1]
                (the grid is left unchanged).
            InvalidParameterError: an ``observed`` mask of the wrong shape or dtype.
        """
        values = _validate_probability_array(probabilities, self._grid.shape, "probabilities")
        with np.errstate(divide="ignore"):
            log_odds = np.log(values) - np.log1p(-values)
        self.set_log_odds(log_odds, observed)

    def set_log_odds(self, log_odds: ArrayLike, observed: ArrayLike | None = None) -> None:
        """Set the log-odds of every cell directly (float32; +-inf allowed, NaN not).

        Args:
            log_odds: array of ``grid.shape``.
            observed: bool array of ``grid.shape``; by default the cells observed
                before, and every cell whose value differs from the prior.

        Raises:
            InvalidProbabilityError: wrong shape or NaN (the grid is left unchanged).
            InvalidParameterError: an ``observed`` mask of the wrong shape or dtype.
        """
        try:
            array = np.array(log_odds, dtype=np.float32, order="C")
        except (TypeError, ValueError):
            raise InvalidProbabilityError(f"log_odds must be an array of numbers, got {log_odds!r}") from None
        if array.shape != self._grid.shape:
            raise InvalidProbabilityError(f"log_odds must have shape {self._grid.shape}, got {array.shape}")
        if np.any(np.isnan(array)):
            where = tuple(int(v) for v in np.argwhere(np.isnan(array))[0])
            raise InvalidProbabilityError(f"log_odds must not be NaN; got NaN at cell {where}")
        observed_mask = self._validate_mask(observed, "observed") if observed is not None else None
        if observed_mask is None:
            observed_mask = self._observed | (array != self.prior_log_odds)
        self._replace(log_odds=array, observed=observed_mask)

    # -- sensor integration --------------------------------------------------------
    def integrate_points(
        self,
        points_W: ArrayLike,
        sensor_origin_W: ArrayLike,
        max_range: float | None = None,
        *,
        every_ray: bool = False,
        threads: int | None = None,
    ) -> IntegrationStats:
        """Integrate one point cloud scan, with OctoMap's semantics (:mod:`drake_belief.integration`).

        Each point casts a ray from the sensor origin: cells crossed before the
        point's cell are free, the point's cell is occupied; each cell is
        updated at most once per scan (occupied over free), with clamping
        (OctoMap's ``insertPointCloud`` with ``discretize = false``). Cells set
        to probability 0 or 1 stay there unless seen the other way, which moves
        them to the clamping bound.

        Args:
            points_W: (N, 3) float array of points in the world frame; rows with
                NaN or +-inf are skipped and counted.
            sensor_origin_W: the sensor position in the world frame.
            max_range: rays longer than this are cut there and update free cells
                only; None for no limit.
            every_ray: cast every ray instead of collapsing rays that end in one
                crowded cell (exact OctoMap semantics, slower on dense clouds).
            threads: threads that cast the rays (the result is the same for
                any number); None for ``DEFAULT_SCAN_THREADS`` (2, or 1 on a
                one-core machine). Small scans use one thread whatever this says.

        Returns:
            Counts of points integrated, skipped, cut, and of cells hit and freed.

        Raises:
            InvalidSensorDataError: bad shapes, dtypes or values, or a sensor
                origin so far from the grid (more than 2**32 cells) that its
                rays cannot be cast to a cell's precision (the grid is left unchanged).
            InvalidParameterError: ``threads`` not None or an int from 1 to 64.
        """
        points = validate_points(points_W)
        origin = validate_vector3(sensor_origin_W, "sensor_origin_W")
        max_range_value = validate_max_range(max_range)
        num_threads = _validate_threads(threads)
        origin_units = self._sensor_origin_units(origin, "sensor_origin_W")
        scale, shift, aligned = self._grid.unit_transform
        ends, cut, num_cut = _raycast.points_to_rays(
            points, origin, max_range_value, scale, shift, aligned, self._grid.origin
        )
        hit, freed = self._cast_and_update(origin_units, ends, cut, collapse=not every_ray, threads=num_threads)
        return IntegrationStats(
            points_total=points.shape[0],
            points_integrated=ends.shape[0],
            points_skipped_nonfinite=points.shape[0] - ends.shape[0],
            points_cut_at_max_range=int(num_cut),
            cells_hit=hit,
            cells_freed=freed,
        )

    def integrate_depth_image(
        self,
        depth: ArrayLike,
        intrinsics: object,
        X_WC: ArrayLike,
        max_range: float | None = None,
        no_return_is_free: bool = True,
        *,
        threads: int | None = None,
    ) -> IntegrationStats:
        """Integrate one depth image (Drake's convention), with OctoMap's semantics.

        Each pixel with a return is back-projected (:func:`drake_belief.camera.back_project`)
        and integrated as by :meth:`integrate_points` with the camera position
        as the sensor origin. Pixel values follow Drake's convention: metres
        along the optical axis; 0 means closer than the camera's minimum depth
        (skipped), +inf farther than its maximum (no return), NaN invalid
        (skipped). With ``no_return_is_free`` and a ``max_range`` (the sensor's
        range), a no-return pixel's ray carves free space up to ``max_range``
        (and, like a cut ray, leaves the cell at max range alone); without a
        ``max_range`` the extent of that free space is unknown, so no-return
        pixels are skipped and counted as non-finite.

        Args:
            depth: (height, width) float32/float64 depth in metres: 0 too close,
                +inf no return, NaN invalid.
            intrinsics: a :class:`~drake_belief.camera.PinholeIntrinsics` or
                any object with ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``.
            X_WC: pose of the camera C (x right, y down, z forward) in the world:
                a 4x4 array or a pydrake ``RigidTransform``.
            max_range: rays longer than this are cut there; None for no limit.
            no_return_is_free: with a ``max_range``, no-return pixels carve free
                space along their ray up to ``max_range``.
            threads: threads that cast the rays, as in :meth:`integrate_points`.

        Returns:
            Counts of pixels integrated, skipped, cut, carved, and of cells hit and freed.

        Raises:
            InvalidSensorDataError: bad shapes, dtypes, intrinsics, pose or values,
                or a camera so far from the grid (more than 2**32 cells) that its
                rays cannot be cast to a cell's precision (the grid is left unchanged).
            InvalidParameterError: ``threads`` not None or an int from 1 to 64.
        """
        camera = PinholeIntrinsics.from_any(intrinsics)
        image = validate_depth(depth, camera.height, camera.width)
        pose = validate_rigid_transform(X_WC, "X_WC", InvalidSensorDataError)
        max_range_value = validate_max_range(max_range)
        if not isinstance(no_return_is_free, (bool, np.bool_)):
            raise InvalidSensorDataError(f"no_return_is_free must be a bool, got {no_return_is_free!r}")
        num_threads = _validate_threads(threads)
        origin = pose[:3, 3].copy()
        origin_units = self._sensor_origin_units(origin, "X_WC (its translation)")
        carve_range = max_range_value if bool(no_return_is_free) and max_range_value > 0.0 else -1.0
        x_scale, y_scale = camera.pixel_scales()
        scale, shift, aligned = self._grid.unit_transform
        ends, cut, counts = _raycast.pixels_to_rays(
            np.ascontiguousarray(image),
            x_scale,
            y_scale,
            np.ascontiguousarray(pose[:3, :3]),
            origin,
            carve_range,
            max_range_value,
            scale,
            shift,
            aligned,
            self._grid.origin,
        )
        too_close, invalid, no_return, num_cut, carved = (int(v) for v in counts)
        hit, freed = self._cast_and_update(origin_units, ends, cut, collapse=True, threads=num_threads)
        return IntegrationStats(
            points_total=image.size,
            points_integrated=ends.shape[0] - carved,
            points_skipped_nonfinite=invalid + no_return - carved,
            points_cut_at_max_range=num_cut,
            points_too_close=too_close,
            no_return_rays_carved=carved,
            cells_hit=hit,
            cells_freed=freed,
        )

    def integrate_hits(self, cells: ArrayLike) -> int:
        """One occupied (hit) update of the given cells, clamped as the sensor model says (e.g. contacts).

        Args:
            cells: flat cell indices (each updated once, however often listed),
                or a bool mask of ``grid.shape``.

        Returns:
            The number of cells updated.

        Raises:
            CellOutOfGridError: an index outside the grid; InvalidParameterError:
                a mask of the wrong shape. The grid is left unchanged.
        """
        flat = self._cells_argument(cells)
        self._update(flat, self._sensor_model.hit_log_odds)
        return int(flat.shape[0])

    def integrate_misses(self, cells: ArrayLike) -> int:
        """One free (miss) update of the given cells, clamped as the sensor model says.

        Args:
            cells: flat cell indices (each updated once), or a bool mask of ``grid.shape``.

        Returns:
            The number of cells updated.

        Raises:
            CellOutOfGridError: an index outside the grid; InvalidParameterError:
                a mask of the wrong shape. The grid is left unchanged.
        """
        flat = self._cells_argument(cells)
        self._update(flat, self._sensor_model.miss_log_odds)
        return int(flat.shape[0])

    # -- swept cells ---------------------------------------------------------------
    def mark_swept(self, mask: ArrayLike) -> None:
        """Add cells to the swept mask (bool array of ``grid.shape``); they stay swept."""
        cells = self._validate_mask(mask, "swept mask")
        swept = self._writable("_swept")
        swept.setflags(write=True)
        try:
            np.logical_or(swept, cells, out=swept)
        finally:
            swept.setflags(write=False)

    def set_swept(self, mask: ArrayLike) -> None:
        """Replace the swept mask (bool array of ``grid.shape``)."""
        self._replace(swept=self._validate_mask(mask, "swept mask"))

    def reset(self) -> None:
        """Forget all evidence: every cell back at the prior, unobserved, unswept."""
        shape = self._grid.shape
        self._replace(
            log_odds=np.full(shape, self.prior_log_odds, dtype=np.float32),
            observed=np.zeros(shape, dtype=bool),
            swept=np.zeros(shape, dtype=bool),
        )

    def copy(self) -> OccupancyGrid:
        """An independent copy: changing either grid later leaves the other as it was.

        Costs nothing per cell: the copy shares the state arrays, and whichever
        grid is updated first copies them then (copy-on-write).
        """
        other = OccupancyGrid.__new__(OccupancyGrid)
        other.__dict__.update(self.__dict__)
        other._marks = other._dirty = None  # a scan's work arrays are each grid's own
        return other

    def __copy__(self) -> OccupancyGrid:
        return self.copy()

    def __deepcopy__(self, memo: dict) -> OccupancyGrid:
        # Sharing is safe (copy-on-write), and it makes a Drake context's clone of a state holding a grid cheap.
        return self.copy()

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_marks"] = state["_dirty"] = None  # work arrays, all zero: not worth pickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._state_id = next(_STATE_IDS)  # ids are per process
        for name in ("_log_odds", "_observed", "_swept"):
            self.__dict__[name].setflags(write=False)

    # -- internals -----------------------------------------------------------------
    def _sensor_origin_units(self, origin: np.ndarray, name: str) -> np.ndarray:
        """The sensor origin in grid units, checked to be representable to a cell's precision."""
        scale, _, _ = self._grid.unit_transform
        with np.errstate(over="ignore", invalid="ignore"):
            units = self._grid.to_units(origin)[0]
            magnitude = np.maximum(np.abs(origin) * scale, np.abs(units))
        if not np.all(magnitude < MAX_GRID_UNITS):
            raise InvalidSensorDataError(
                f"{name} = {origin.tolist()!r} is too far from the grid to cast rays to a cell's precision: "
                f"coordinates must stay within 2**32 cells ({MAX_GRID_UNITS * self._grid.resolution:.6g} m "
                f"at resolution {self._grid.resolution!r})"
            )
        return units

    def _cast_and_update(
        self, origin_units: np.ndarray, ends: np.ndarray, cut: np.ndarray, collapse: bool, threads: int = 1
    ) -> tuple[int, int]:
        """Mark hits, cast the rays, then update each marked cell once; returns (cells hit, cells freed)."""
        if ends.shape[0] == 0:
            return 0, 0
        if self._marks is None:  # a scan's work arrays, zero between scans: a gone grid's, or new ones
            self._marks, self._dirty = _take_work_arrays(self._grid.num_cells)
            weakref.finalize(self, _give_back_work_arrays, self._grid.num_cells, self._marks, self._dirty)
        rays = _ray_selection.select_rays(
            origin_units, ends, cut, collapse, _ray_selection.EXTREME_DIRECTIONS, _ray_selection.EDGE_BIN_FACTOR
        )
        shape = np.array(self._grid.shape, dtype=np.int64)
        hits, frees = _raycast.mark_scan_threaded(
            origin_units, ends, cut, rays, shape, self._marks, self._dirty, threads
        )
        log_odds, observed = self._writable("_log_odds"), self._writable("_observed")
        model = self._sensor_model
        log_odds.setflags(write=True)
        observed.setflags(write=True)
        try:
            for cells, update in ((hits, model.hit_log_odds), (frees, model.miss_log_odds)):
                _update_cells(
                    log_odds.reshape(-1),
                    observed.reshape(-1),
                    cells,
                    update,
                    model.clamping_min_log_odds,
                    model.clamping_max_log_odds,
                )
        finally:
            log_odds.setflags(write=False)
            observed.setflags(write=False)
        return int(hits.shape[0]), int(frees.shape[0])

    def _update(self, flat: np.ndarray, update: np.float32) -> None:
        if flat.shape[0] == 0:
            return
        model = self._sensor_model
        log_odds, observed = self._writable("_log_odds"), self._writable("_observed")
        log_odds.setflags(write=True)
        observed.setflags(write=True)
        try:
            _update_cells(
                log_odds.reshape(-1),
                observed.reshape(-1),
                flat,
                update,
                model.clamping_min_log_odds,
                model.clamping_max_log_odds,
            )
        finally:
            log_odds.setflags(write=False)
            observed.setflags(write=False)

    def _cells_argument(self, cells: ArrayLike) -> np.ndarray:
        """Unique flat indices from flat indices or a bool mask of ``grid.shape``."""
        array = np.asarray(cells)
        if array.dtype == np.bool_:
            if array.shape != self._grid.shape:
                raise InvalidParameterError(f"cell mask must have shape {self._grid.shape}, got {array.shape}")
            return np.flatnonzero(array).astype(np.int64)
        return np.unique(check_flat_indices(self._grid, array))

    def _writable(self, name: str) -> np.ndarray:
        """The state array ``name``, copied first unless this grid is its only holder (copy-on-write)."""
        self._state_id = next(_STATE_IDS)  # the caller is about to change the state
        if _reference_count(self, name) > _OWNED_REFERENCES:
            self.__dict__[name] = self.__dict__[name].copy()  # C order, writable; made read-only below
            self.__dict__[name].setflags(write=False)
        return self.__dict__[name]

    def _replace(
        self, log_odds: np.ndarray | None = None, observed: np.ndarray | None = None, swept: np.ndarray | None = None
    ) -> None:
        """Make already-validated C-ordered arrays of this grid's own the state, read-only."""
        self._state_id = next(_STATE_IDS)
        for name, array in (("_log_odds", log_odds), ("_observed", observed), ("_swept", swept)):
            if array is not None:
                if array.base is not None:  # copy-on-write counts references to the array that owns the data
                    array = array.copy()
                array.setflags(write=False)
                self.__dict__[name] = array

    def _validate_mask(self, mask: ArrayLike, name: str) -> np.ndarray:
        """A C-ordered copy of a bool mask of ``grid.shape``."""
        array = np.asarray(mask)
        if array.shape != self._grid.shape:
            raise InvalidParameterError(f"{name} must have shape {self._grid.shape}, got {array.shape}")
        if array.dtype != np.bool_:
            raise InvalidParameterError(f"{name} must be a bool array, got dtype {array.dtype}")
        return np.array(array, order="C")

    def __repr__(self) -> str:
        return (
            f"OccupancyGrid({self._grid!r}, prior={self._prior!r}, "
            f"observed_cells={int(self._observed.sum())}, swept_cells={int(self._swept.sum())})"
        )
