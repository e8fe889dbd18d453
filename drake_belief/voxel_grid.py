"""Voxel index maths: a dense axis-aligned grid's cells, OctoMap's key arithmetic.

A :class:`VoxelGrid` is the index math of a dense axis-aligned grid: ``shape``
cells of edge ``resolution`` whose lowest corner is ``origin``. Cell ``(i, j, k)``
spans ``origin + [i, i+1) * resolution`` along x (and likewise y, z), so when the
origin is a multiple of the resolution the cell boundaries are OctoMap's
(OctoMap keys are ``floor(coordinate / resolution)``). Flat indices are C-order
over ``shape``; a 1-D world of the paper is ``shape=(C, 1, 1)`` and its flat index
is the cell number.

This is the bottom of the grid's layering (OctoMap's ``OcTreeKey`` arithmetic):
it holds no evidence; :class:`drake_belief.grid.OccupancyGrid` stores evidence
over a :class:`VoxelGrid`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from drake_belief._validation import MAX_GRID_UNITS, is_real
from drake_belief.errors import CellOutOfGridError, InvalidGridError, InvalidParameterError, InvalidTypeError

ArrayLike = np.typing.ArrayLike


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
            # Counts: ints, or floats holding integers (np.ceil's output); not bools, strings or NaN.
            integral = all(is_real(n) and math.isfinite(n) and int(n) == n for n in shape)
            shape_tuple = tuple(int(n) for n in shape) if integral else ()
        except (TypeError, ValueError, OverflowError):
            shape_tuple, integral = (), False
        if not integral:
            raise InvalidGridError(f"grid shape must be three integers, got {shape!r}")
        if len(shape_tuple) != 3:
            raise InvalidGridError(f"grid shape must have three entries (x, y, z), got {shape!r}")
        if any(n <= 0 for n in shape_tuple):
            raise InvalidGridError(f"grid shape {shape_tuple!r} has zero cells; every entry must be >= 1")
        if not is_real(resolution):  # not a bool (True is not 1 m) nor a string
            raise InvalidGridError(f"grid resolution must be a number, got {resolution!r}")
        resolution_value = float(resolution)
        if not math.isfinite(resolution_value) or resolution_value <= 0.0:
            raise InvalidGridError(f"grid resolution must be positive and finite, got {resolution!r}")
        try:
            origin_raw = np.asarray(origin)
        except (TypeError, ValueError):
            origin_raw = np.asarray(None)
        real = np.issubdtype(origin_raw.dtype, np.floating) or np.issubdtype(origin_raw.dtype, np.integer)
        if not real or origin_raw.dtype == np.bool_:
            raise InvalidGridError(f"grid origin must be three finite numbers, got {origin!r}")
        origin_array = np.array(origin_raw, dtype=np.float64).reshape(-1)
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
        if index_array.dtype.kind == "u" and index_array.size and index_array.max() > np.iinfo(np.int64).max:
            # Named as given: a cast to int64 first would print it as a negative number.
            raise CellOutOfGridError(f"cell index entry {int(index_array.max())} is outside grid shape {self._shape}")
        index_array = index_array.reshape(-1, 3).astype(np.int64)
        inside = self.contains_index(index_array)
        if not np.all(inside):
            bad = index_array[~inside][0]
            raise CellOutOfGridError(f"cell index {tuple(int(v) for v in bad)} is outside grid shape {self._shape}")
        return np.asarray(np.ravel_multi_index(index_array.T, self._shape), dtype=np.int64)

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

    A scalar or a 1-D array; an integer array of more dimensions is refused
    (it is a mask or 3-D indices, never flat indices: see :func:`cell_indices`).

    Raises:
        CellOutOfGridError (or ``error``): a non-integer array, an array of more
            than one dimension, or an index outside ``[0, grid.num_cells)``; the
            message names the first bad one.
    """
    array = np.asarray(flat_indices)
    if array.size == 0:
        return np.zeros(0, dtype=np.int64)
    if array.dtype == np.bool_ or not np.issubdtype(array.dtype, np.integer):
        raise error(f"{what}s must be integers, got dtype {array.dtype}")
    if array.ndim > 1:
        raise error(f"{what}s must be a 1-D array of flat indices, got an integer array of shape {array.shape}")
    array = array.reshape(-1)
    # Compared in the array's own dtype, so that a uint64 beyond int64 is named as it is (not wrapped negative).
    bad = (array < 0) | (array >= grid.num_cells)
    if np.any(bad):
        raise error(f"{what} {int(array[bad][0])} is outside the grid of {grid.num_cells} cells (shape {grid.shape})")
    return array.astype(np.int64)


# -- cell sets: the one rule for masks and indices ---------------------------------------------------------------

CELLS_RULE = "a cell set is a bool mask (of the grid's shape, or flat of num_cells) or integer flat cell indices (1-D)"


def _cell_set(grid: VoxelGrid, cells: ArrayLike, name: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(flat bool mask, None) or (None, int64 flat indices, unsorted, maybe repeated): the one rule, checked."""
    if not isinstance(grid, VoxelGrid):
        raise InvalidTypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
    try:
        array = np.asarray(cells)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name}: {CELLS_RULE}; got {cells!r}") from None
    if array.dtype == np.bool_:
        if array.shape != grid.shape and array.shape != (grid.num_cells,):
            raise InvalidParameterError(
                f"{name} as a bool mask must have the grid's shape {grid.shape} (or ({grid.num_cells},), flat), "
                f"got shape {array.shape}"
            )
        return array.reshape(-1), None
    if array.size == 0 and array.ndim == 1:
        return None, np.zeros(0, dtype=np.int64)
    if not np.issubdtype(array.dtype, np.integer):
        raise InvalidParameterError(
            f"{name} must be a bool mask of shape {grid.shape} or integer flat cell indices, got dtype {array.dtype}"
        )
    if array.ndim > 1:
        if array.shape == grid.shape:
            raise InvalidParameterError(
                f"{name} is an integer array (dtype {array.dtype}) of the grid's shape {grid.shape}, which is "
                f"neither a mask nor flat indices: pass a bool mask ({name}.astype(bool)) or flat indices "
                f"(np.flatnonzero({name}))"
            )
        raise InvalidParameterError(
            f"{name} as integer flat cell indices must be 1-D, got shape {array.shape} (dtype {array.dtype}); "
            "3-D cell indices (N, 3) convert with VoxelGrid.flat_index"
        )
    return None, check_flat_indices(grid, array, what=f"{name} flat index")


def cell_indices(grid: VoxelGrid, cells: ArrayLike, name: str = "cells") -> np.ndarray:
    """The sorted, unique flat indices (int64) of a cell set, checked against ``grid``.

    The one rule of the whole API for an argument that names cells: a **bool**
    array of ``grid.shape`` (or of shape ``(num_cells,)``, C order) is a mask;
    an **integer** array (or list) of one dimension, or an integer scalar, is
    flat C-order indices (duplicates count once); an empty list is no cells.
    Anything else is refused, in particular an integer array of the grid's
    shape (a 0/1 mask in ``uint8``, say), which would otherwise be read as the
    indices 0 and 1: the message says to pass ``mask.astype(bool)`` or
    ``np.flatnonzero(mask)``.

    Raises:
        InvalidParameterError: a bool array of another shape, an integer array
            of more than one dimension, or a dtype that is neither bool nor
            integer (the message names ``name``, the shape and the dtype).
        InvalidTypeError: ``grid`` is not a :class:`VoxelGrid`.
        CellOutOfGridError: a flat index outside the grid (named).
    """
    mask, flat = _cell_set(grid, cells, name)
    if mask is not None:
        return np.flatnonzero(mask).astype(np.int64)
    assert flat is not None
    return np.unique(flat)


def cell_set(grid: VoxelGrid, cells: ArrayLike, name: str = "cells") -> tuple[np.ndarray | None, np.ndarray | None]:
    """A cell set checked against ``grid`` (:func:`cell_indices`'s rule) with no pass over the grid's cells.

    Returns:
        ``(mask, None)`` for a bool mask: the caller's array as a flat view (a copy only when it is not
        contiguous); ``(None, indices)`` for flat indices: sorted, unique, int64.

    Raises:
        The errors of :func:`cell_indices`.
    """
    mask, flat = _cell_set(grid, cells, name)
    if mask is not None:
        return mask, None
    assert flat is not None
    return None, np.unique(flat)


def cell_mask(grid: VoxelGrid, cells: ArrayLike, name: str = "cells") -> np.ndarray:
    """A new C-ordered bool array of ``grid.shape`` holding a cell set (:func:`cell_indices`'s rule).

    Raises:
        The errors of :func:`cell_indices`.
    """
    mask, flat = _cell_set(grid, cells, name)
    if mask is not None:
        return np.array(mask.reshape(grid.shape), dtype=np.bool_, order="C")
    result = np.zeros(grid.num_cells, dtype=np.bool_)
    result[flat] = True
    return result.reshape(grid.shape)


__all__ = ["CELLS_RULE", "VoxelGrid", "cell_indices", "cell_mask", "cell_set", "check_flat_indices"]
