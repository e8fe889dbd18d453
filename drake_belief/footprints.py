"""Footprints: the grid cells an object occupies in a given state.

A cell belongs to a shape's footprint when the cell's centre lies inside the
shape (boundary included, up to ``_TOLERANCE`` to absorb rounding of rotated
poses). Cells of the shape outside the grid are dropped: the grid holds no
evidence there, and a cell outside every footprint contributes a factor of 1 to
fusion. All helpers return sorted, duplicate-free int64 flat indices.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_belief._validation import not_rigid_message, rigid_transform_mask, validate_rigid_transform
from drake_belief.errors import InvalidGeometryError, InvalidGridError, InvalidParameterError
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "box_footprint",
    "boxes_footprint",
    "boxes_footprints",
    "cylinder_footprint",
    "segment_footprint",
    "sphere_footprint",
    "union_footprint",
]

ArrayLike = np.typing.ArrayLike

_TOLERANCE = 1e-9


def _as_pose(X_WB: ArrayLike | None, name: str = "X_WB") -> np.ndarray:
    if X_WB is None:
        return np.eye(4)
    return validate_rigid_transform(X_WB, name, InvalidGeometryError)


def _positive_vector(values: ArrayLike, count: int, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.shape != (count,) or not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise InvalidGeometryError(f"{name} must be {count} positive finite numbers, got {values!r}")
    return array


def _candidate_cells(grid: VoxelGrid, lower: np.ndarray, upper: np.ndarray):
    """Flat indices and centres of the cells whose centres lie in a world AABB."""
    # Widened by the inside test's tolerance (metres), so no cell it accepts is left out.
    begin, end = grid.index_range_of_box(lower - _TOLERANCE, upper + _TOLERANCE)
    if np.any(end <= begin):
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    axes = [np.arange(b, e) for b, e in zip(begin, end)]
    ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    flat = np.ravel_multi_index(ijk.T, grid.shape).astype(np.int64)
    return flat, grid.cell_center(ijk)


def _world_aabb(X_WB: np.ndarray, half_extents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    radius = np.abs(X_WB[:3, :3]) @ half_extents
    return X_WB[:3, 3] - radius, X_WB[:3, 3] + radius


def _to_body(X_WB: np.ndarray, points_W: np.ndarray) -> np.ndarray:
    return (points_W - X_WB[:3, 3]) @ X_WB[:3, :3]


def box_footprint(grid: VoxelGrid, size: ArrayLike, X_WB: ArrayLike | None = None) -> np.ndarray:
    """Cells whose centres lie in a box of full edge lengths ``size`` centred at X_WB.

    With X_WB None (or a pure translation) the box is axis-aligned; any rotation works.
    """
    pose = _as_pose(X_WB)
    half = _positive_vector(size, 3, "box size") / 2.0
    flat, centres = _candidate_cells(grid, *_world_aabb(pose, half))
    inside = np.all(np.abs(_to_body(pose, centres)) <= half + _TOLERANCE, axis=1)
    return flat[inside]


def cylinder_footprint(grid: VoxelGrid, radius: float, length: float, X_WB: ArrayLike | None = None) -> np.ndarray:
    """Cells whose centres lie in a cylinder (axis = body z, centred at X_WB)."""
    pose = _as_pose(X_WB)
    radius_value, length_value = _positive_vector([radius, length], 2, "cylinder radius and length")
    half = np.array([radius_value, radius_value, length_value / 2.0])
    flat, centres = _candidate_cells(grid, *_world_aabb(pose, half))
    body = _to_body(pose, centres)
    inside = (np.hypot(body[:, 0], body[:, 1]) <= radius_value + _TOLERANCE) & (
        np.abs(body[:, 2]) <= length_value / 2.0 + _TOLERANCE
    )
    return flat[inside]


def sphere_footprint(grid: VoxelGrid, radius: float, center: ArrayLike) -> np.ndarray:
    """Cells whose centres lie in a ball."""
    (radius_value,) = _positive_vector([radius], 1, "sphere radius")
    centre = np.asarray(center, dtype=np.float64).reshape(-1)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise InvalidGeometryError(f"sphere center must be three finite numbers, got {center!r}")
    flat, centres = _candidate_cells(grid, centre - radius_value, centre + radius_value)
    inside = np.linalg.norm(centres - centre, axis=1) <= radius_value + _TOLERANCE
    return flat[inside]


def segment_footprint(grid: VoxelGrid, start: int, length: int) -> np.ndarray:
    """Cells ``start, ..., start + length - 1`` of a 1-D world (shape (C, 1, 1)), 0-based.

    This is the paper's 1-D object of length L at position x. Cells past the
    end of the world are dropped, like any footprint.
    """
    if grid.shape[1:] != (1, 1):
        raise InvalidGridError(f"segment_footprint needs a 1-D grid of shape (C, 1, 1), got {grid.shape}")
    for value, name in ((length, "length"), (start, "start")):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, np.integer, float, np.floating))
            or not np.isfinite(value)
            or int(value) != value
        ):
            raise InvalidGeometryError(f"segment {name} must be an integer, got {value!r}")
    if length < 0:
        raise InvalidGeometryError(f"segment length must be a non-negative integer, got {length!r}")
    # Only the part inside the world is allocated: the cells are bounded by the grid, not by length.
    begin = min(max(int(start), 0), grid.shape[0])
    end = min(max(int(start) + int(length), 0), grid.shape[0])
    return np.arange(begin, max(begin, end), dtype=np.int64)


def union_footprint(*footprints: ArrayLike) -> np.ndarray:
    """Union of footprints (a compound shape such as a train of several cars)."""
    if not footprints:
        return np.zeros(0, dtype=np.int64)
    arrays = []
    for k, footprint in enumerate(footprints):
        array = np.asarray(footprint)
        if array.ndim > 1 and array.size:
            # A grid-shaped 0/1 array would otherwise be read as the cells 0 and 1 (the cell-set rule,
            # drake_belief.voxel_grid.cell_indices: flat indices are 1-D).
            raise InvalidGeometryError(
                f"footprints[{k}] must be 1-D flat cell indices, got an array of shape {array.shape}; "
                "for a mask use np.flatnonzero(mask)"
            )
        array = array.reshape(-1)
        if array.size == 0:
            continue
        if array.dtype == np.bool_ or not np.issubdtype(array.dtype, np.number):
            raise InvalidGeometryError(f"footprints[{k}] must hold integer cell indices, got {footprint!r}")
        if not np.issubdtype(array.dtype, np.integer):
            if not np.all(np.isfinite(array)) or np.any(array != np.round(array)):
                bad = array[~np.isfinite(array) | (array != np.round(array))][0]
                raise InvalidGeometryError(f"footprints[{k}] holds cell index {bad!r}, which is not an integer")
        if np.any(array < 0):
            raise InvalidGeometryError(f"footprints[{k}] holds negative cell index {array[array < 0][0]!r}")
        arrays.append(array.astype(np.int64))
    if not arrays:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.concatenate(arrays))


def boxes_footprint(
    grid: VoxelGrid, sizes: Sequence[ArrayLike], X_OBs: Sequence[ArrayLike], X_WO: ArrayLike
) -> np.ndarray:
    """Footprint of an object made of boxes: box k has ``sizes[k]`` at ``X_WO @ X_OBs[k]``."""
    pose = _as_pose(X_WO, "X_WO")
    if len(sizes) != len(X_OBs):
        raise InvalidGeometryError(f"got {len(sizes)} box sizes for {len(X_OBs)} box poses")
    return union_footprint(*(box_footprint(grid, s, pose @ _as_pose(X, "X_OB")) for s, X in zip(sizes, X_OBs)))


# boxes_footprints tests at most about this many (pose, candidate cell) pairs at once.
_BATCH_CELLS = 2_000_000


def boxes_footprints(
    grid: VoxelGrid, sizes: Sequence[ArrayLike], X_OBs: Sequence[ArrayLike], X_WOs: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Footprints of one object made of boxes at N poses, batched (:func:`boxes_footprint` per pose).

    The cells of pose n are ``indices[offsets[n]:offsets[n + 1]]``, sorted and
    duplicate-free, the same cells as ``boxes_footprint(grid, sizes, X_OBs, X_WOs[n])``:
    for each box, the candidate cells are those of one AABB around every pose's
    box, and each pose keeps the candidates inside its own AABB and its box.

    Args:
        grid: the voxel grid.
        sizes: full edge lengths of each box.
        X_OBs: pose of each box in the object frame.
        X_WOs: (N, 4, 4) poses of the object.

    Returns:
        ``(indices, offsets)``: int64 flat cell indices and (N + 1,) int64 offsets.

    Raises:
        InvalidGeometryError: poses that are not an (N, 4, 4) array of finite
            rigid transforms (as :func:`boxes_footprint` checks each), bad box sizes.
        InvalidParameterError: as many box sizes as box poses are needed.
    """
    try:
        poses = np.asarray(X_WOs, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidGeometryError(f"X_WOs must be an (N, 4, 4) array of transforms, got {X_WOs!r}") from None
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.all(np.isfinite(poses)):
        raise InvalidGeometryError(f"X_WOs must be a finite (N, 4, 4) array of transforms, got shape {poses.shape}")
    rigid = rigid_transform_mask(poses)
    if not np.all(rigid):
        n = int(np.argmin(rigid))
        raise InvalidGeometryError(not_rigid_message(f"X_WOs[{n}]", poses[n]))
    if len(sizes) != len(X_OBs):
        raise InvalidParameterError(f"got {len(sizes)} box sizes for {len(X_OBs)} box poses")
    count = poses.shape[0]
    pose_chunks, flat_chunks = [], []
    for size, X_OB in zip(sizes, X_OBs):
        half = _positive_vector(size, 3, "box size") / 2.0
        if count == 0:
            continue
        X_WBs = poses @ _as_pose(X_OB, "X_OB")
        rotations, translations = X_WBs[:, :3, :3], X_WBs[:, :3, 3]
        radii = np.abs(rotations) @ half
        # Each pose's candidate index range, as _candidate_cells computes it.
        begins, ends = grid.index_range_of_box(translations - radii - _TOLERANCE, translations + radii + _TOLERANCE)
        begin, end = begins.min(axis=0), ends.max(axis=0)
        if np.any(end <= begin):
            continue
        axes = [np.arange(b, e) for b, e in zip(begin, end)]
        ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        flat = np.ravel_multi_index(ijk.T, grid.shape).astype(np.int64)
        centres = grid.cell_center(ijk)
        # Poses in chunks, so that a wide spread of poses cannot allocate poses x cells at once.
        step = max(1, _BATCH_CELLS // max(1, ijk.shape[0]))
        for start in range(0, count, step):
            chunk = slice(start, min(count, start + step))
            # The candidates form a product of three index ranges, so "inside pose n's range" is one per axis.
            in_axis = [
                (axis[None] >= begins[chunk, a, None]) & (axis[None] < ends[chunk, a, None])
                for a, axis in enumerate(axes)
            ]
            in_range = (
                in_axis[0][:, :, None, None] & in_axis[1][:, None, :, None] & in_axis[2][:, None, None, :]
            ).reshape(in_axis[0].shape[0], -1)
            body = (centres[None] - translations[chunk, None]) @ rotations[chunk]
            inside = in_range & (np.abs(body) <= half + _TOLERANCE).all(axis=2)
            pose_index, cell = np.nonzero(inside)  # by pose, then by flat index (C order)
            pose_chunks.append(pose_index + start)
            flat_chunks.append(flat[cell])
    if not flat_chunks:
        return np.zeros(0, dtype=np.int64), np.zeros(count + 1, dtype=np.int64)
    keys = np.concatenate(pose_chunks).astype(np.int64) * grid.num_cells + np.concatenate(flat_chunks)
    if len(flat_chunks) > 1 and keys.size:
        # Several boxes (or chunks): sorted by pose, then cell, without duplicates (boxes may overlap).
        keys = np.sort(keys)
        keys = keys[np.r_[True, keys[1:] != keys[:-1]]]
    pose_of, indices = np.divmod(keys, grid.num_cells)
    offsets = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(np.bincount(pose_of, minlength=count), out=offsets[1:])
    return indices, offsets
