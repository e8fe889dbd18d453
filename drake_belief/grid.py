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

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drake_belief.errors import (
    CellOutOfGridError,
    InvalidGridError,
    InvalidParameterError,
    InvalidProbabilityError,
)

if TYPE_CHECKING:
    from drake_belief.integration import IntegrationStats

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
            non-positive or non-finite resolution, a non-finite origin.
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
        origin_array.setflags(write=False)
        self._shape = shape_tuple
        self._resolution = resolution_value
        self._origin = origin_array
        # World to grid units the way OctoMap computes keys, coordinate * (1 / resolution):
        # when the origin is a multiple of the resolution, the origin's key is subtracted
        # (``aligned``), so floor(units) is OctoMap's key minus the origin's, exactly.
        self._unit_scale = 1.0 / resolution_value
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


def validate_rigid_transform(X: ArrayLike, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """``X`` as a float64 4x4 array, checked to be a finite rigid transform.

    Raises:
        ``error``: not 4x4, not finite, or not rigid (orthonormal rotation with
            determinant +1, last row 0 0 0 1); the message names ``name`` and the value.
    """
    try:
        pose = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name} must be a 4x4 homogeneous transform, got {X!r}") from None
    if pose.shape != (4, 4):
        raise error(f"{name} must be a 4x4 homogeneous transform, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise error(f"{name} must be finite, got {pose.tolist()!r}")
    rotation = pose[:3, :3]
    if (not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0.0
            or not np.array_equal(pose[3], [0.0, 0.0, 0.0, 1.0])):
        raise error(f"{name} must be a rigid transform (orthonormal rotation, last row 0 0 0 1), got {pose.tolist()!r}")
    return pose


def check_flat_indices(grid: VoxelGrid, flat_indices: ArrayLike, what: str = "cell index",
                       error: type[CellOutOfGridError] = CellOutOfGridError) -> np.ndarray:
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
        raise error(
            f"{what} {int(array[bad][0])} is outside the grid of {grid.num_cells} cells (shape {grid.shape})"
        )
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


class OccupancyGrid:
    """Per-cell occupancy log-odds with an observed mask and a swept mask.

    This is the metric filter of the paper: every cell starts at the prior psi
    and is updated independently. ``log_odds`` holds log(p / (1 - p)) in float32
    (OctoMap's precision). ``observed`` records cells that were ever updated, so
    "unknown" differs from "at the prior". ``swept`` records cells that the
    robot's body occupied without contact (Sec. VI-C); fusion treats them as
    observed empty with occupancy ``swept_occupancy``.

    The three state arrays are never changed in place: every update installs
    new, read-only arrays. So :meth:`copy` and the snapshot that ``fuse`` keeps
    share arrays instead of copying whole grids.

    Args:
        grid: the voxel grid.
        prior: psi, the prior probability that a cell holds stuff, in (0, 1).
        sensor_model: OctoMap-style hit / miss / clamping parameters.
        swept_occupancy: occupancy that fusion uses for swept cells, in (0, 1);
            small but not 0 so that a slightly wrong robot model cannot make the
            belief inconsistent.

    Raises:
        InvalidProbabilityError: a prior of 0 or 1 (or NaN), a swept occupancy outside (0, 1).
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
        self.reset()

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

    # -- state (read-only views; change it through the methods) ------------------
    @property
    def log_odds(self) -> np.ndarray:
        """float32 array of ``grid.shape`` (read-only)."""
        return self._log_odds

    @property
    def observed(self) -> np.ndarray:
        """bool array of ``grid.shape``: has the cell ever been updated (read-only)."""
        return self._observed

    @property
    def swept(self) -> np.ndarray:
        """bool array of ``grid.shape``: swept by the robot without contact (read-only)."""
        return self._swept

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
        self._install(log_odds=array, observed=observed_mask)

    def integrate_points(self, points_W: ArrayLike, sensor_origin_W: ArrayLike,
                         max_range: float | None = None) -> IntegrationStats:
        """Integrate one point cloud scan, with OctoMap's semantics (DESIGN.md, "Occupancy grid semantics").

        Each cell is updated at most once (occupied over free), with clamping;
        cells set to probability 0 or 1 stay there unless seen the other way,
        which moves them to the clamping bound. See
        :func:`drake_belief.integration.integrate_points` and that module's docstring.

        Args:
            points_W: (N, 3) float array of points in the world frame; rows with
                NaN or +-inf are skipped and counted.
            sensor_origin_W: the sensor position in the world frame.
            max_range: rays longer than this are cut there and update free cells
                only; None for no limit.

        Returns:
            Counts of points integrated, skipped, cut, and of cells hit and freed.

        Raises:
            InvalidSensorDataError: bad shapes, dtypes or values (the grid is left unchanged).
        """
        from drake_belief.integration import integrate_points

        return integrate_points(self, points_W, sensor_origin_W, max_range)

    def integrate_depth_image(self, depth: ArrayLike, intrinsics: object, X_WC: ArrayLike,
                              max_range: float | None = None, no_return_is_free: bool = True) -> IntegrationStats:
        """Integrate one depth image (Drake's convention), with OctoMap's semantics.

        Pixels with a return are integrated as :meth:`integrate_points` does;
        with ``no_return_is_free`` and a ``max_range``, +inf pixels carve free
        space along their ray up to ``max_range``. See
        :func:`drake_belief.integration.integrate_depth_image`.

        Args:
            depth: (height, width) float32/float64 depth in metres: 0 too close,
                +inf no return, NaN invalid.
            intrinsics: a :class:`~drake_belief.integration.PinholeIntrinsics` or
                any object with ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``.
            X_WC: 4x4 pose of the camera C (x right, y down, z forward) in the world.
            max_range: rays longer than this are cut there; None for no limit.
            no_return_is_free: with a ``max_range``, no-return pixels carve free
                space along their ray up to ``max_range``.

        Returns:
            Counts of pixels integrated, skipped, cut, carved, and of cells hit and freed.

        Raises:
            InvalidSensorDataError: bad shapes, dtypes, intrinsics, pose or values
                (the grid is left unchanged).
        """
        from drake_belief.integration import integrate_depth_image

        return integrate_depth_image(self, depth, intrinsics, X_WC, max_range, no_return_is_free)

    def mark_swept(self, mask: ArrayLike) -> None:
        """Add cells to the swept mask (bool array of ``grid.shape``); they stay swept."""
        self._install(swept=self._swept | self._validate_mask(mask, "swept mask"))

    def set_swept(self, mask: ArrayLike) -> None:
        """Replace the swept mask (bool array of ``grid.shape``)."""
        self._install(swept=self._validate_mask(mask, "swept mask"))

    def reset(self) -> None:
        """Forget all evidence: every cell back at the prior, unobserved, unswept."""
        shape = self._grid.shape
        self._install(
            log_odds=np.full(shape, self.prior_log_odds, dtype=np.float32),
            observed=np.zeros(shape, dtype=bool),
            swept=np.zeros(shape, dtype=bool),
        )

    def copy(self) -> OccupancyGrid:
        """An independent copy: changing either grid later leaves the other as it was.

        Costs nothing per cell: the state arrays are read-only and every update
        installs new ones, so the copy shares them.
        """
        other = OccupancyGrid.__new__(OccupancyGrid)
        other.__dict__.update(self.__dict__)
        return other

    def _install(self, log_odds: np.ndarray | None = None, observed: np.ndarray | None = None,
                 swept: np.ndarray | None = None) -> None:
        """Make already-validated C-ordered arrays the state, read-only (shared by copies from then on)."""
        for name, array in (("_log_odds", log_odds), ("_observed", observed), ("_swept", swept)):
            if array is not None:
                array.setflags(write=False)
                setattr(self, name, array)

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
