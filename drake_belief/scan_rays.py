"""A scan's rays, ready for the grid: arguments checked, points or pixels turned into rays in grid units.

:func:`point_cloud_rays` and :func:`depth_image_rays` check the arguments of
:meth:`~drake_belief.grid.OccupancyGrid.integrate_points` and
:meth:`~drake_belief.grid.OccupancyGrid.integrate_depth_image` (in the order
those methods document) and turn the scan into rays over a
:class:`~drake_belief.voxel_grid.VoxelGrid`, with the ray kernels of
``drake_belief._raycast``. They read only the voxel grid: the occupancy grid
casts the rays and updates its cells (its lock, its one update path), and
:meth:`ScanRays.stats` reports the call as :class:`IntegrationStats`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_belief import _raycast, _workspace
from drake_belief._validation import (
    MAX_GRID_UNITS,
    validate_depth,
    validate_flag,
    validate_max_range,
    validate_points,
    validate_rigid_transform,
    validate_vector3,
)
from drake_belief.camera import PinholeIntrinsics
from drake_belief.errors import InvalidSensorDataError
from drake_belief.voxel_grid import VoxelGrid

ArrayLike = np.typing.ArrayLike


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
            whose ray was cut there and updated free cells only (and points
            flagged ``free_only``, whose ray is cut at the point).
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


class ScanRays:
    """One checked scan as rays in grid units, and its point counts.

    Attributes:
        origin_units: the sensor origin in grid units, (3,) float64.
        ends: (M, 3) float64 ray ends in grid units.
        cut: (M,) bool, rays cut at max range (or carving a no-return pixel): they update free cells only.
        collapse: whether rays ending in one crowded cell may be collapsed (not ``every_ray``).
        threads: threads that cast the rays (checked).
    """

    __slots__ = ("collapse", "counts", "cut", "ends", "origin_units", "threads")

    def __init__(
        self,
        origin_units: np.ndarray,
        ends: np.ndarray,
        cut: np.ndarray,
        collapse: bool,
        threads: int,
        counts: tuple[int, int, int, int, int, int],
    ):
        self.origin_units, self.ends, self.cut = origin_units, ends, cut
        self.collapse, self.threads = collapse, threads
        self.counts = counts  # IntegrationStats' point counts, in its field order

    def stats(self, cells_hit: int, cells_freed: int) -> IntegrationStats:
        """The call's :class:`IntegrationStats`, with the cells the grid hit and freed."""
        return IntegrationStats(*self.counts, cells_hit=cells_hit, cells_freed=cells_freed)


def sensor_origin_units(grid: VoxelGrid, origin: np.ndarray, name: str) -> np.ndarray:
    """The sensor origin in grid units, checked to be representable to a cell's precision.

    Raises:
        InvalidSensorDataError: the origin is more than 2**32 cells from the grid (``name`` names it).
    """
    scale, _, _ = grid.unit_transform
    with np.errstate(over="ignore", invalid="ignore"):
        units = grid.to_units(origin)[0]
        magnitude = np.maximum(np.abs(origin) * scale, np.abs(units))
    if not np.all(magnitude < MAX_GRID_UNITS):
        raise InvalidSensorDataError(
            f"{name} = {origin.tolist()!r} is too far from the grid to cast rays to a cell's precision: "
            f"coordinates must stay within 2**32 cells ({MAX_GRID_UNITS * grid.resolution:.6g} m "
            f"at resolution {grid.resolution!r})"
        )
    return units


def free_only_mask(free_only: ArrayLike | None, shape: tuple[int, ...]) -> np.ndarray:
    """A scan's ``free_only`` argument as a contiguous bool array of ``shape`` (None: all False).

    Raises:
        InvalidSensorDataError: not a bool array of that shape.
    """
    if free_only is None:
        return np.zeros(shape, dtype=np.bool_)
    mask = np.asarray(free_only)
    if mask.dtype != np.bool_ or mask.shape != shape:
        raise InvalidSensorDataError(
            f"free_only must be a bool mask of shape {shape}, got dtype {mask.dtype} and shape {mask.shape}"
        )
    return np.ascontiguousarray(mask)


def point_cloud_rays(
    grid: VoxelGrid,
    points_W: ArrayLike,
    sensor_origin_W: ArrayLike,
    max_range: float | None,
    every_ray: bool,
    threads: int | None,
    free_only: ArrayLike | None = None,
) -> ScanRays:
    """The rays of one point cloud (the arguments of ``OccupancyGrid.integrate_points``, checked).

    ``free_only``: None, or an (N,) bool mask of points whose rays update free
    cells only (cut where they end, counted as cut).

    Raises:
        InvalidSensorDataError: bad points, origin, max range, ``every_ray`` or
            ``free_only`` mask, or an origin too far from the grid.
        InvalidParameterError: ``threads`` not None or an int from 1 to 64.
    """
    points = validate_points(points_W)
    origin = validate_vector3(sensor_origin_W, "sensor_origin_W")
    max_range_value = validate_max_range(max_range)
    collapse = not validate_flag(every_ray, "every_ray", InvalidSensorDataError)
    num_threads = _workspace.validate_threads(threads)
    origin_units = sensor_origin_units(grid, origin, "sensor_origin_W")
    scale, shift, aligned = grid.unit_transform
    free_mask = free_only_mask(free_only, (points.shape[0],))
    ends, cut, num_cut = _raycast.points_to_rays(
        points, origin, max_range_value, scale, shift, aligned, grid.origin, free_mask
    )
    total, integrated = points.shape[0], ends.shape[0]
    counts = (total, integrated, total - integrated, int(num_cut), 0, 0)
    return ScanRays(origin_units, ends, cut, collapse, num_threads, counts)


def depth_image_rays(
    grid: VoxelGrid,
    depth: ArrayLike,
    intrinsics: object,
    X_WC: ArrayLike,
    max_range: float | None,
    no_return_is_free: bool,
    threads: int | None,
    free_only: ArrayLike | None = None,
) -> ScanRays:
    """The rays of one depth image (the arguments of ``OccupancyGrid.integrate_depth_image``, checked).

    ``free_only``: None, or a (height, width) bool mask of return pixels whose
    rays update free cells only (cut where they end, counted as cut).

    Raises:
        InvalidSensorDataError: bad image, intrinsics, pose, max range, flag or
            ``free_only`` mask, or a camera too far from the grid.
        InvalidParameterError: ``threads`` not None or an int from 1 to 64.
    """
    camera = PinholeIntrinsics.from_any(intrinsics)
    image = validate_depth(depth, camera.height, camera.width)
    pose = validate_rigid_transform(X_WC, "X_WC", InvalidSensorDataError)
    max_range_value = validate_max_range(max_range)
    validate_flag(no_return_is_free, "no_return_is_free", InvalidSensorDataError)
    num_threads = _workspace.validate_threads(threads)
    free_mask = free_only_mask(free_only, image.shape)
    origin = pose[:3, 3].copy()
    origin_units = sensor_origin_units(grid, origin, "X_WC (its translation)")
    carve_range = max_range_value if bool(no_return_is_free) and max_range_value > 0.0 else -1.0
    x_scale, y_scale = camera.pixel_scales()
    scale, shift, aligned = grid.unit_transform
    ends, cut, pixel_counts = _raycast.pixels_to_rays(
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
        grid.origin,
        free_mask,
    )
    too_close, invalid, no_return, num_cut, carved = (int(v) for v in pixel_counts)
    counts = (image.size, ends.shape[0] - carved, invalid + no_return - carved, num_cut, too_close, carved)
    return ScanRays(origin_units, ends, cut, True, num_threads, counts)


__all__ = [
    "IntegrationStats",
    "ScanRays",
    "depth_image_rays",
    "free_only_mask",
    "point_cloud_rays",
    "sensor_origin_units",
]
