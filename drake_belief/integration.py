"""Point clouds and depth images into an occupancy grid, with OctoMap's semantics.

This implements DESIGN.md, "Occupancy grid semantics", the way OctoMap's
``OccupancyOcTreeBase::insertPointCloud`` (with ``discretize = false``) does it
(Hornung et al., "OctoMap: an efficient probabilistic 3D mapping framework based
on octrees", Autonomous Robots 2013, Sec. 5.1 and ``computeUpdate``):

- each point casts a ray from the sensor origin; the cells the ray crosses
  before the point's own cell are *free*, the point's cell is *occupied*;
- one scan updates a cell at most once, and a cell that is both some ray's end
  and on another ray is a hit (occupied wins: OctoMap's free set minus its
  occupied set);
- a point farther than ``max_range`` from the sensor has its ray cut at
  ``max_range``; the cut ray updates free cells only, and the cell where it was
  cut is left alone (OctoMap's ``computeRayKeys`` to ``new_end``);
- an update adds the hit or miss log-odds in float32 and clamps to
  ``[clamping_min, clamping_max]`` (OctoMap's ``updateNodeLogOdds``), except that
  a hit on a cell already at or above ``clamping_max`` and a miss on a cell at or
  below ``clamping_min`` change nothing (OctoMap's early abort in ``updateNode``).
  So a cell set to +inf stays +inf when hit and drops to ``clamping_max`` when
  seen free; a cell at -inf stays -inf when seen free and rises to
  ``clamping_min`` when hit. A cell at the prior is updated like any other.

The grid is bounded, OctoMap's tree is not: rays are clipped to the grid, so a
sensor outside the grid, or a ray that leaves it, still updates the cells inside.
Cells are indexed OctoMap's way, ``floor(coordinate / resolution)`` (computed as
OctoMap does, multiplying by ``1 / resolution``) offset by the grid origin, so the
cells are OctoMap's voxels when the origin is a multiple of the resolution.

Speed. The traversal is Amanatides and Woo's ("A Fast Voxel Traversal Algorithm
for Ray Tracing", Eurographics 1987), the one in OctoMap's ``computeRayKeys``,
with OctoMap's tie-breaking and end test, compiled with numba. Instead of
OctoMap's hash sets, one scan writes into two dense per-cell mark arrays
(occupied, free), so "each cell once, occupied wins" costs two bytes per cell,
and the grid is then updated once per marked cell.

Duplicate endpoints are collapsed before casting (OctoMap's ``discretize`` idea,
but without moving the points): rays are grouped by endpoint cell; a cell with
at most six rays casts them all, a crowded cell only its six angularly extreme
rays, and rays on the edge of the scan's coverage are always cast
(:func:`_mark_hits_and_select_rays`). Hits never change, and a sparse cloud is
cast exactly. A dense cloud is not quite exact, because rays to different
points of one cell cross different cells, and a cell that only a dropped ray
clips is missed. On the table-top benchmark (``benchmarks/integrate_vs_octomap.py``,
640x480 depth image) casting every ray agrees with OctoMap in every cell, and
collapsing agrees with it in 99.95% (2 cm) and 99.99% (1 cm) of the cells that
either touched (99.993% and 99.999% of all grid cells), for about 2.7 (2 cm)
and 1.6 (1 cm) times the speed of casting every ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from drake_belief.errors import InvalidSensorDataError
from drake_belief.grid import validate_rigid_transform

if TYPE_CHECKING:
    from drake_belief.grid import OccupancyGrid

ArrayLike = np.typing.ArrayLike

# -- public types --------------------------------------------------------------------------------


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Pinhole camera intrinsics, Drake's ``CameraInfo`` convention.

    Pixel ``(u, v)`` (column, row) with depth ``d`` back-projects to
    ``((u - cx) / fx * d, (v - cy) / fy * d, d)`` in the camera frame C (x right,
    y down, z forward). Any object with these six attributes, as values or as
    methods, is accepted wherever a ``PinholeIntrinsics`` is, and so is Drake's
    ``CameraInfo``; see :meth:`from_any`.

    Args:
        width: image width in pixels (positive integer).
        height: image height in pixels (positive integer).
        fx: focal length along x in pixels (positive, finite).
        fy: focal length along y in pixels (positive, finite).
        cx: principal point x in pixels (finite).
        cy: principal point y in pixels (finite).

    Raises:
        InvalidSensorDataError: a non-positive or non-integer size, a
            non-positive or non-finite focal length, a non-finite principal point.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise InvalidSensorDataError(f"PinholeIntrinsics.{name} must be a positive integer, got {value!r}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
                raise InvalidSensorDataError(f"PinholeIntrinsics.{name} must be positive and finite, got {value!r}")
        for name in ("cx", "cy"):
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(float(value)):
                raise InvalidSensorDataError(f"PinholeIntrinsics.{name} must be finite, got {value!r}")

    @classmethod
    def from_any(cls, intrinsics: object) -> PinholeIntrinsics:
        """A :class:`PinholeIntrinsics` from any object with the six attributes.

        Attributes may be values or zero-argument methods; Drake's names
        ``focal_x``, ``focal_y``, ``center_x``, ``center_y`` are accepted for
        ``fx``, ``fy``, ``cx``, ``cy``, so a ``pydrake.systems.sensors.CameraInfo``
        works as it is.

        Raises:
            InvalidSensorDataError: an attribute is missing or has a bad value.
        """
        if isinstance(intrinsics, cls):
            return intrinsics
        values = {}
        for name, alternative in (("width", None), ("height", None), ("fx", "focal_x"), ("fy", "focal_y"),
                                  ("cx", "center_x"), ("cy", "center_y")):
            if hasattr(intrinsics, name):
                value = getattr(intrinsics, name)
            elif alternative is not None and hasattr(intrinsics, alternative):
                value = getattr(intrinsics, alternative)
            else:
                raise InvalidSensorDataError(
                    f"intrinsics must have attributes width, height, fx, fy, cx, cy; "
                    f"{type(intrinsics).__name__} has no {name!r}"
                )
            if callable(value):
                value = value()
            values[name] = value
        for name in ("width", "height"):
            value = values[name]
            if _is_real(value) and not isinstance(value, bool) and float(value) == int(value):
                values[name] = int(value)
        return cls(**values)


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


# -- public functions ------------------------------------------------------------------------------


def integrate_points(occupancy: OccupancyGrid, points_W: ArrayLike, sensor_origin_W: ArrayLike,
                     max_range: float | None = None) -> IntegrationStats:
    """Integrate one point cloud scan into an occupancy grid (DESIGN.md, "Occupancy grid semantics").

    Semantics are OctoMap's ``insertPointCloud(scan, origin, maxrange)`` with
    ``discretize = false``, on a bounded grid; see the module docstring.

    Args:
        occupancy: the :class:`~drake_belief.grid.OccupancyGrid` to update (in place).
        points_W: (N, 3) float array of points in the world frame; rows with a NaN
            or +-inf coordinate are skipped and counted.
        sensor_origin_W: the sensor position in the world frame (3 finite numbers).
        max_range: rays longer than this (metres, Euclidean from the sensor) are
            cut here and update free cells only; None for no limit.

    Returns:
        The counts of what was done.

    Raises:
        InvalidSensorDataError: points not of shape (N, 3) or not of a real
            floating or integer dtype, a non-finite sensor origin, a non-positive
            or NaN max range. The grid is left unchanged.
    """
    points = _validate_points(points_W)
    origin = _validate_vector3(sensor_origin_W, "sensor_origin_W")
    max_range_value = _validate_max_range(max_range)
    return _integrate_points(occupancy, points, origin, max_range_value, collapse=True)


def integrate_depth_image(occupancy: OccupancyGrid, depth: ArrayLike, intrinsics: object, X_WC: ArrayLike,
                          max_range: float | None = None, no_return_is_free: bool = True) -> IntegrationStats:
    """Integrate one depth image into an occupancy grid (DESIGN.md, "Occupancy grid semantics").

    Each pixel with a return is back-projected (pinhole model, camera frame C:
    x right, y down, z forward) and integrated as by :func:`integrate_points` with
    the camera position as the sensor origin. Pixel values follow Drake's depth
    image convention: metres along the optical axis; 0 means closer than the
    camera's minimum depth (skipped), +inf farther than its maximum (no return),
    NaN invalid (skipped).

    A pixel with no return still says that its ray is free as far as the sensor
    sees. With ``no_return_is_free`` and a ``max_range`` (the sensor's range), such
    a ray carves free space up to ``max_range`` (and, like a cut ray, leaves the
    cell at max range alone). Without a ``max_range`` the extent of that free
    space is unknown, so no-return pixels are skipped and counted as non-finite.
    A point cloud cannot do this at all: a +inf point has no direction.

    Args:
        occupancy: the :class:`~drake_belief.grid.OccupancyGrid` to update (in place).
        depth: (height, width) float32 or float64 depth image in metres.
        intrinsics: a :class:`PinholeIntrinsics`, or any object with ``width``,
            ``height``, ``fx``, ``fy``, ``cx``, ``cy`` (see :meth:`PinholeIntrinsics.from_any`).
        X_WC: 4x4 pose of the camera C in the world W (finite, rotation orthonormal).
        max_range: rays longer than this (metres, Euclidean from the camera) are
            cut here; None for no limit.
        no_return_is_free: carve free space along no-return (+inf) pixels' rays up
            to ``max_range``.

    Returns:
        The counts of what was done (pixels count as points).

    Raises:
        InvalidSensorDataError: a depth image that is not 2-D float32/float64, or
            whose size disagrees with the intrinsics, or that holds a negative
            value or -inf; bad intrinsics; a pose that is not a finite rigid
            4x4 transform; a non-positive or NaN max range. The grid is left unchanged.
    """
    camera = PinholeIntrinsics.from_any(intrinsics)
    image = _validate_depth(depth, camera)
    pose = _validate_pose(X_WC, "X_WC")
    max_range_value = _validate_max_range(max_range)
    if not isinstance(no_return_is_free, (bool, np.bool_)):
        raise InvalidSensorDataError(f"no_return_is_free must be a bool, got {no_return_is_free!r}")
    carve = bool(no_return_is_free) and max_range_value > 0.0
    frame = _GridFrame(occupancy.grid)
    x_scale = (np.arange(camera.width, dtype=np.float64) - float(camera.cx)) / float(camera.fx)
    y_scale = (np.arange(camera.height, dtype=np.float64) - float(camera.cy)) / float(camera.fy)
    ends, cut, counts = _pixels_to_rays(
        np.ascontiguousarray(image), x_scale, y_scale, np.ascontiguousarray(pose[:3, :3]), pose[:3, 3].copy(),
        max_range_value, carve, frame.scale, frame.shift, frame.aligned, frame.origin,
    )
    too_close, invalid, no_return, num_cut, carved = (int(v) for v in counts)
    hit, freed = _cast_and_update(occupancy, frame.to_units(pose[:3, 3]), ends, cut, collapse=True)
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


# -- validation ------------------------------------------------------------------------------------


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _validate_points(points_W: ArrayLike) -> np.ndarray:
    array = np.asarray(points_W)
    real = np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)
    if array.dtype == np.bool_ or not real:
        raise InvalidSensorDataError(f"points_W must be a real float (or integer) array, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidSensorDataError(f"points_W must have shape (N, 3), got {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float64)


def _validate_vector3(value: ArrayLike, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidSensorDataError(f"{name} must be three finite numbers, got {value!r}") from None
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidSensorDataError(f"{name} must be three finite numbers, got {value!r}")
    return array


def _validate_max_range(max_range: float | None) -> float:
    """The max range as a float; -1.0 (OctoMap's "no limit") for None."""
    if max_range is None:
        return -1.0
    if not _is_real(max_range):
        raise InvalidSensorDataError(f"max_range must be a positive number or None, got {max_range!r}")
    value = float(max_range)
    if not value > 0.0:  # also rejects NaN
        raise InvalidSensorDataError(f"max_range must be positive, got {max_range!r}")
    if math.isinf(value):
        return -1.0
    return value


def _validate_pose(X: ArrayLike, name: str) -> np.ndarray:
    return validate_rigid_transform(X, name, InvalidSensorDataError)


def _validate_depth(depth: ArrayLike, camera: PinholeIntrinsics) -> np.ndarray:
    image = np.asarray(depth)
    if image.dtype not in (np.float32, np.float64):
        raise InvalidSensorDataError(f"depth image must be float32 or float64 (metres), got dtype {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:  # Drake's ImageDepth32F.data is (height, width, 1)
        image = image[:, :, 0]
    if image.ndim != 2:
        raise InvalidSensorDataError(f"depth image must have shape (height, width), got {image.shape}")
    if image.shape != (camera.height, camera.width):
        raise InvalidSensorDataError(
            f"depth image shape {image.shape} disagrees with the intrinsics' (height, width) = "
            f"({camera.height}, {camera.width})"
        )
    with np.errstate(invalid="ignore"):
        negative = image < 0.0
    if np.any(negative):
        row, column = (int(v) for v in np.argwhere(negative)[0])
        raise InvalidSensorDataError(
            f"depth image holds a negative value {float(image[row, column])!r} at pixel (row {row}, column {column}); "
            "Drake's convention is 0 too close, +inf too far, NaN invalid"
        )
    return image


# -- the pipeline ----------------------------------------------------------------------------------


class _GridFrame:
    """The grid's world-to-units map (:meth:`VoxelGrid.to_units`), unpacked for the numba kernels."""

    def __init__(self, grid):
        self._grid = grid
        self.scale, self.shift, self.aligned = grid.unit_transform
        self.origin = np.array(grid.origin, dtype=np.float64)

    def to_units(self, point_W: np.ndarray) -> np.ndarray:
        """One point (3,) in grid units."""
        return self._grid.to_units(point_W)[0]


def _integrate_points(occupancy, points: np.ndarray, origin: np.ndarray, max_range: float,
                      collapse: bool = True) -> IntegrationStats:
    """:func:`integrate_points` after validation; ``collapse=False`` casts every ray (tests, benchmark)."""
    frame = _GridFrame(occupancy.grid)
    ends, cut, num_cut = _points_to_rays(points, origin, max_range, frame.scale, frame.shift, frame.aligned,
                                         frame.origin)
    hit, freed = _cast_and_update(occupancy, frame.to_units(origin), ends, cut, collapse)
    return IntegrationStats(
        points_total=points.shape[0],
        points_integrated=ends.shape[0],
        points_skipped_nonfinite=points.shape[0] - ends.shape[0],
        points_cut_at_max_range=int(num_cut),
        cells_hit=hit,
        cells_freed=freed,
    )


def _cast_and_update(occupancy, origin_units: np.ndarray, ends: np.ndarray, cut: np.ndarray,
                     collapse: bool) -> tuple[int, int]:
    """Mark hits, cast the rays, then update each marked cell once; returns (cells hit, cells freed).

    Nothing is written to ``occupancy`` before the final update, which cannot fail.
    """
    if ends.shape[0] == 0:
        return 0, 0
    grid = occupancy.grid
    shape = np.array(grid.shape, dtype=np.int64)
    occupied = np.zeros(grid.num_cells, dtype=np.uint8)
    free = np.zeros(grid.num_cells, dtype=np.uint8)
    box = np.empty(6, dtype=np.int64)
    rays = _mark_hits_and_select_rays(origin_units, ends, cut, shape, occupied, collapse, _EXTREME_DIRECTIONS,
                                      _EDGE_BIN_FACTOR, box)
    _mark_free(origin_units, ends, rays, shape, free)
    model = occupancy.sensor_model
    # The grid's arrays are read-only (copies of the grid share them): update new ones, then install them.
    log_odds, observed = occupancy.log_odds.copy(), occupancy.observed.copy()
    hit, freed = _apply_marks(
        occupied, free, box, shape, log_odds.reshape(-1), observed.reshape(-1),
        model.hit_log_odds, model.miss_log_odds, model.clamping_min_log_odds, model.clamping_max_log_odds,
    )
    occupancy._install(log_odds=log_odds, observed=observed)
    return int(hit), int(freed)


# -- numba kernels ----------------------------------------------------------------------------------
# Serial on purpose: on the two-core machines this was measured on, numba's parallel loops were no
# faster for the ray casting and several times slower for the grid update; serial is also deterministic.


@numba.njit(cache=True)
def _to_units(x, y, z, scale, shift, aligned, grid_origin):
    if aligned:
        return x * scale - shift[0], y * scale - shift[1], z * scale - shift[2]
    return (x - grid_origin[0]) * scale, (y - grid_origin[1]) * scale, (z - grid_origin[2]) * scale


@numba.njit(cache=True)
def _length(dx, dy, dz):
    """Euclidean length, without overflow for huge finite components."""
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if math.isfinite(length):
        return length
    scale = max(abs(dx), max(abs(dy), abs(dz)))
    dx, dy, dz = dx / scale, dy / scale, dz / scale
    return scale * math.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True)
def _points_to_rays(points, origin, max_range, scale, shift, aligned, grid_origin):
    """Finite points as ray ends in grid units, cut at max range (OctoMap's ``computeUpdate``).

    Returns (ends, cut, number cut).
    """
    n = points.shape[0]
    ends = np.empty((n, 3), dtype=np.float64)
    cut = np.zeros(n, dtype=np.bool_)
    ox, oy, oz = origin[0], origin[1], origin[2]
    count = 0
    num_cut = 0
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        is_cut = False
        if max_range > 0.0:
            dx, dy, dz = x - ox, y - oy, z - oz
            length = _length(dx, dy, dz)
            if length > max_range:  # OctoMap keeps (p - origin).norm() <= maxrange
                x = ox + dx / length * max_range
                y = oy + dy / length * max_range
                z = oz + dz / length * max_range
                is_cut = True
        ux, uy, uz = _to_units(x, y, z, scale, shift, aligned, grid_origin)
        if not (math.isfinite(ux) and math.isfinite(uy) and math.isfinite(uz)):
            continue  # finite, but beyond 1e308 grid cells: as good as infinite
        ends[count, 0], ends[count, 1], ends[count, 2] = ux, uy, uz
        cut[count] = is_cut
        num_cut += is_cut
        count += 1
    return ends[:count], cut[:count], num_cut


@numba.njit(cache=True)
def _pixels_to_rays(depth, x_scale, y_scale, R_WC, p_WC, max_range, carve, scale, shift, aligned, grid_origin):
    """Back-project a depth image into ray ends in grid units.

    Returns (ends, cut, counts) with counts = (too close, invalid, no return,
    cut at max range, no return carved).
    """
    height, width = depth.shape
    n = height * width
    ends = np.empty((n, 3), dtype=np.float64)
    cut = np.zeros(n, dtype=np.bool_)
    counts = np.zeros(5, dtype=np.int64)
    ox, oy, oz = p_WC[0], p_WC[1], p_WC[2]
    count = 0
    for row in range(height):
        for column in range(width):
            d = np.float64(depth[row, column])
            no_return = False
            if d > 0.0 and d < np.inf:
                xc, yc, zc = x_scale[column] * d, y_scale[row] * d, d
            elif d == 0.0:
                counts[0] += 1
                continue
            elif d == np.inf:
                counts[2] += 1
                if not carve:
                    continue
                no_return = True
                norm = math.sqrt(x_scale[column] * x_scale[column] + y_scale[row] * y_scale[row] + 1.0)
                xc, yc, zc = x_scale[column] / norm, y_scale[row] / norm, 1.0 / norm
            else:
                counts[1] += 1  # NaN
                continue
            dx = R_WC[0, 0] * xc + R_WC[0, 1] * yc + R_WC[0, 2] * zc
            dy = R_WC[1, 0] * xc + R_WC[1, 1] * yc + R_WC[1, 2] * zc
            dz = R_WC[2, 0] * xc + R_WC[2, 1] * yc + R_WC[2, 2] * zc
            is_cut = False
            if no_return:  # a unit direction: carve up to max range
                x, y, z = ox + dx * max_range, oy + dy * max_range, oz + dz * max_range
                is_cut = True
            else:
                x, y, z = dx + ox, dy + oy, dz + oz
                if max_range > 0.0:
                    length = _length(dx, dy, dz)
                    if length > max_range:
                        x = ox + dx / length * max_range
                        y = oy + dy / length * max_range
                        z = oz + dz / length * max_range
                        is_cut = True
            ux, uy, uz = _to_units(x, y, z, scale, shift, aligned, grid_origin)
            if not (math.isfinite(ux) and math.isfinite(uy) and math.isfinite(uz)):
                if not no_return:
                    counts[1] += 1  # a finite depth beyond 1e308 grid cells: as good as invalid
                continue
            ends[count, 0], ends[count, 1], ends[count, 2] = ux, uy, uz
            cut[count] = is_cut
            if no_return:
                counts[4] += 1
            elif is_cut:
                counts[3] += 1
            count += 1
    return ends[:count], cut[:count], counts


_KEY_BITS = 20  # per axis: endpoint cells within +-2**19 cells of the grid origin are grouped
# Lateral directions (cos, sin) in which a crowded endpoint cell keeps its angularly extreme rays: 3 -> 6 rays.
_EXTREME_DIRECTIONS = np.array([[math.cos(a), math.sin(a)] for a in np.arange(3) * math.pi / 3])
_EDGE_BIN_FACTOR = 3.0  # angular bins for finding the edge of the scan, in mean ray spacings


@numba.njit(cache=True)
def _boundary_rays(origin, ends, bin_factor):
    """Rays on the edge of the scan's angular coverage (the image border, the rim of a hole).

    Ray directions are projected onto a plane across their mean direction (a
    virtual image) and binned at ``bin_factor`` times their mean spacing; a ray
    whose bin has an empty neighbour bin is on the edge. There the union of the
    rays is one-sided, so each of these rays may be the only one to cross some
    cells, and they are always cast. Rays more than about 80 degrees from the
    mean direction count as on the edge. A sparse cloud is all edge.
    """
    n = ends.shape[0]
    edge = np.zeros(n, dtype=np.bool_)
    if n < 16:
        edge[:] = True
        return edge
    ox, oy, oz = origin[0], origin[1], origin[2]
    mx, my, mz = 0.0, 0.0, 0.0
    for r in range(0, n, max(n // 4096, 1)):  # the mean direction of a subsample is enough
        rx, ry, rz = ends[r, 0] - ox, ends[r, 1] - oy, ends[r, 2] - oz
        norm = _length(rx, ry, rz)
        if norm > 0.0 and math.isfinite(norm):
            mx, my, mz = mx + rx / norm, my + ry / norm, mz + rz / norm
    norm = math.sqrt(mx * mx + my * my + mz * mz)
    if norm == 0.0:
        edge[:] = True
        return edge
    wx, wy, wz = mx / norm, my / norm, mz / norm
    if abs(wx) <= abs(wy) and abs(wx) <= abs(wz):
        ax, ay, az = 0.0, wz, -wy
    elif abs(wy) <= abs(wz):
        ax, ay, az = -wz, 0.0, wx
    else:
        ax, ay, az = wy, -wx, 0.0
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / norm, ay / norm, az / norm
    bx, by, bz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
    u = np.empty(n)
    v = np.empty(n)
    low_u, low_v, high_u, high_v = np.inf, np.inf, -np.inf, -np.inf
    inside = 0
    for r in range(n):
        rx, ry, rz = ends[r, 0] - ox, ends[r, 1] - oy, ends[r, 2] - oz
        along = rx * wx + ry * wy + rz * wz
        if not along > 0.17 * _length(rx, ry, rz):  # beyond ~80 degrees (or overflowing)
            edge[r] = True
            continue
        inverse = 1.0 / along
        u[r] = (rx * ax + ry * ay + rz * az) * inverse
        v[r] = (rx * bx + ry * by + rz * bz) * inverse
        if not (math.isfinite(u[r]) and math.isfinite(v[r])):
            edge[r] = True
            continue
        low_u, high_u = min(low_u, u[r]), max(high_u, u[r])
        low_v, high_v = min(low_v, v[r]), max(high_v, v[r])
        inside += 1
    if inside < 16 or not (math.isfinite(high_u - low_u) and math.isfinite(high_v - low_v)):
        edge[:] = True
        return edge
    spacing = math.sqrt(max((high_u - low_u) * (high_v - low_v), 1e-300) / inside)
    size = bin_factor * max(spacing, 1e-12)
    # At most about 4 bins per ray (a wide, thin fan makes the mean spacing misleading).
    while (high_u - low_u) / size * (high_v - low_v) / size > 4.0 * inside + 1024.0:
        size *= 1.5
    nu = int((high_u - low_u) / size) + 3
    nv = int((high_v - low_v) / size) + 3
    inverse_size = 1.0 / size
    count = np.zeros(nu * nv, dtype=np.int32)
    bin_of = np.empty(n, dtype=np.int64)
    for r in range(n):
        if not edge[r]:
            i = min(int((u[r] - low_u) * inverse_size) + 1, nu - 2)
            j = min(int((v[r] - low_v) * inverse_size) + 1, nv - 2)
            bin_of[r] = i * nv + j
            count[i * nv + j] += 1
    for r in range(n):
        if edge[r]:
            continue
        b = bin_of[r]
        if (count[b - nv - 1] == 0 or count[b - nv] == 0 or count[b - nv + 1] == 0 or count[b - 1] == 0
                or count[b + 1] == 0 or count[b + nv - 1] == 0 or count[b + nv] == 0 or count[b + nv + 1] == 0):
            edge[r] = True
    return edge



@numba.njit(cache=True, inline="always")
def _axis_start(k, o, d):
    """Amanatides-Woo set-up along one axis: step, t of the first boundary, t per cell (1e300: never)."""
    if d > 0.0:
        return 1, (k + 1.0 - o) / d, 1.0 / d
    if d < 0.0:
        return -1, (k - o) / d, -1.0 / d
    return 0, 1e300, 1e300

@numba.njit(cache=True)
def _mark_hits_and_select_rays(origin, ends, cut, shape, occupied, collapse, directions, edge_bin_factor, box):
    """Mark the end cells of uncut rays occupied, and choose the rays to cast.

    Collapsing duplicate endpoints: rays are grouped by the cell of their end
    point (any cell, in the grid or not; rays cut at max range apart from the
    others). A group of at most ``2 * len(directions)`` rays casts them all,
    which is exact. A larger group casts only its angularly extreme rays: each
    ray's direction is given two angular coordinates across the group's first
    ray, and the rays with the least and greatest coordinate along each of the
    lateral ``directions`` are kept. The rays of one group are within a cell of
    each other at their ends and converge towards the sensor, so the extreme
    rays, with those of the neighbouring groups, cross nearly every cell that the
    group's other rays cross; where there are no neighbouring groups, on the edge
    of the scan, every ray is cast (:func:`_boundary_rays`). Without
    ``collapse`` every ray is cast.

    Writes into ``box`` the index box [box[0:3], box[3:6]) that holds every cell
    a ray can touch, clipped to the grid. Returns the indices of the rays to cast,
    in input order.
    """
    n = ends.shape[0]
    nx, ny, nz = shape[0], shape[1], shape[2]
    low_x, low_y, low_z = origin[0], origin[1], origin[2]
    high_x, high_y, high_z = origin[0], origin[1], origin[2]
    for r in range(n):
        x, y, z = ends[r, 0], ends[r, 1], ends[r, 2]
        low_x, low_y, low_z = min(low_x, x), min(low_y, y), min(low_z, z)
        high_x, high_y, high_z = max(high_x, x), max(high_y, y), max(high_z, z)
        if not cut[r] and 0.0 <= x < nx and 0.0 <= y < ny and 0.0 <= z < nz:
            occupied[(int(math.floor(x)) * ny + int(math.floor(y))) * nz + int(math.floor(z))] = 1
    box[0] = int(min(max(math.floor(low_x) - 1.0, 0.0), nx))
    box[1] = int(min(max(math.floor(low_y) - 1.0, 0.0), ny))
    box[2] = int(min(max(math.floor(low_z) - 1.0, 0.0), nz))
    box[3] = int(min(max(math.floor(high_x) + 2.0, 0.0), nx))
    box[4] = int(min(max(math.floor(high_y) + 2.0, 0.0), ny))
    box[5] = int(min(max(math.floor(high_z) + 2.0, 0.0), nz))
    if not collapse:
        return np.arange(n)
    # Group by end cell: packed cell keys, then an open-addressing hash table from key to group id,
    # consulted only where the key changes (consecutive rays of a depth image often share their cell).
    half = 1 << (_KEY_BITS - 1)
    keys = np.empty(n, dtype=np.int64)
    runs = 0
    previous = -2
    for r in range(n):
        x = math.floor(ends[r, 0])
        y = math.floor(ends[r, 1])
        z = math.floor(ends[r, 2])
        far = not (-half <= x < half and -half <= y < half and -half <= z < half)
        if far or not math.isfinite(_length(ends[r, 0] - origin[0], ends[r, 1] - origin[1], ends[r, 2] - origin[2])):
            keys[r] = -1  # far away: a group of its own
        else:
            key = ((((int(x) + half) << _KEY_BITS) | (int(y) + half)) << _KEY_BITS | (int(z) + half)) << 1
            keys[r] = key | 1 if cut[r] else key
        if keys[r] != previous:
            runs += 1
            previous = keys[r]
    bits = 1
    while (1 << bits) < 2 * runs:
        bits += 1
    size = 1 << bits
    shift = np.uint64(64 - bits)
    table_key = np.full(size, -1, dtype=np.int64)
    table_group = np.empty(size, dtype=np.int64)
    group_of = np.empty(n, dtype=np.int64)
    num_groups = 0
    for r in range(n):
        key = keys[r]
        if key < 0:
            group_of[r] = -1
            continue
        if r > 0 and key == keys[r - 1]:
            group_of[r] = group_of[r - 1]
            continue
        slot = np.int64((np.uint64(key) * np.uint64(11400714819323198485)) >> shift)
        while True:
            stored = table_key[slot]
            if stored == key:
                group_of[r] = table_group[slot]
                break
            if stored == -1:
                table_key[slot] = key
                table_group[slot] = num_groups
                group_of[r] = num_groups
                num_groups += 1
                break
            slot = (slot + 1) & (size - 1)
    # Extremes are taken in angle around the sensor: each ray's direction as two angular coordinates in a
    # plane across the group's first ray, projected on each of the lateral ``directions`` (cos, sin).
    num_extremes = 2 * directions.shape[0]
    counts = np.zeros(num_groups, dtype=np.int64)
    extreme_ray = np.empty((num_groups, num_extremes), dtype=np.int64)
    extreme_value = np.empty((num_groups, num_extremes), dtype=np.float64)
    basis = np.empty((num_groups, 9), dtype=np.float64)
    for r in range(n):
        g = group_of[r]
        if g < 0:
            continue
        rx, ry, rz = ends[r, 0] - origin[0], ends[r, 1] - origin[1], ends[r, 2] - origin[2]
        first = counts[g] == 0
        if first:
            norm = _length(rx, ry, rz)
            if norm == 0.0:
                norm = 1.0
                rz = 1.0
            wx, wy, wz = rx / norm, ry / norm, rz / norm
            # a = w x (the grid axis least along w), b = w x a
            if abs(wx) <= abs(wy) and abs(wx) <= abs(wz):
                ax, ay, az = 0.0, wz, -wy
            elif abs(wy) <= abs(wz):
                ax, ay, az = -wz, 0.0, wx
            else:
                ax, ay, az = wy, -wx, 0.0
            norm = math.sqrt(ax * ax + ay * ay + az * az)
            ax, ay, az = ax / norm, ay / norm, az / norm
            bx, by, bz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
            basis[g, 0], basis[g, 1], basis[g, 2] = wx, wy, wz
            basis[g, 3], basis[g, 4], basis[g, 5] = ax, ay, az
            basis[g, 6], basis[g, 7], basis[g, 8] = bx, by, bz
        along = rx * basis[g, 0] + ry * basis[g, 1] + rz * basis[g, 2]
        if along <= 0.0:
            along = 1.0
        alpha = (rx * basis[g, 3] + ry * basis[g, 4] + rz * basis[g, 5]) / along
        beta = (rx * basis[g, 6] + ry * basis[g, 7] + rz * basis[g, 8]) / along
        for e in range(directions.shape[0]):
            value = directions[e, 0] * alpha + directions[e, 1] * beta
            if first or value < extreme_value[g, 2 * e]:
                extreme_value[g, 2 * e] = value
                extreme_ray[g, 2 * e] = r
            if first or value > extreme_value[g, 2 * e + 1]:
                extreme_value[g, 2 * e + 1] = value
                extreme_ray[g, 2 * e + 1] = r
        counts[g] += 1
    edge = _boundary_rays(origin, ends, edge_bin_factor)
    selected = np.empty(n, dtype=np.int64)
    num_selected = 0
    for r in range(n):
        g = group_of[r]
        keep = g < 0 or edge[r] or counts[g] <= num_extremes
        if not keep:
            for e in range(num_extremes):
                if extreme_ray[g, e] == r:
                    keep = True
                    break
        if keep:
            selected[num_selected] = r
            num_selected += 1
    return selected[:num_selected]


@numba.njit(cache=True, inline="always")
def _cast_ray(ox, oy, oz, ex, ey, ez, nx, ny, nz, free):
    """Mark the free cells of one ray (OctoMap's ``computeRayKeys``, clipped to the grid).

    Coordinates are in grid units. The cells from the origin's up to, not
    including, the end point's are marked in ``free`` (a plain store, no load:
    the hot loop's memory traffic is write-only).    """
    # End cell; a sentinel outside the grid when the end is outside (the ray then
    # stops where it leaves the grid).
    if 0.0 <= ex < nx and 0.0 <= ey < ny and 0.0 <= ez < nz:
        kex = int(math.floor(ex))
        key = int(math.floor(ey))
        kez = int(math.floor(ez))
    else:
        kex = -2
        key = -2
        kez = -2
    dx = ex - ox
    dy = ey - oy
    dz = ez - oz
    origin_inside = 0.0 <= ox < nx and 0.0 <= oy < ny and 0.0 <= oz < nz
    if origin_inside:
        kx = int(math.floor(ox))
        ky = int(math.floor(oy))
        kz = int(math.floor(oz))
        if kx == kex and ky == key and kz == kez:
            return  # OctoMap: key_origin == key_end, no free cells
    else:
        # Clip the segment to the grid box [0, n]^3 (slab method) and start in the entry cell.
        t_enter = 0.0
        t_exit = 1.0
        for axis in range(3):
            if axis == 0:
                o, d, n = ox, dx, nx
            elif axis == 1:
                o, d, n = oy, dy, ny
            else:
                o, d, n = oz, dz, nz
            if d == 0.0:
                if o < 0.0 or o >= n:
                    return
            else:
                ta = (0.0 - o) / d
                tb = (n - o) / d
                if ta > tb:
                    ta, tb = tb, ta
                t_enter = max(t_enter, ta)
                t_exit = min(t_exit, tb)
        if t_enter >= t_exit:
            return
        kx = min(max(int(math.floor(ox + t_enter * dx)), 0), nx - 1)
        ky = min(max(int(math.floor(oy + t_enter * dy)), 0), ny - 1)
        kz = min(max(int(math.floor(oz + t_enter * dz)), 0), nz - 1)
        if kx == kex and ky == key and kz == kez:
            return
    # Initialisation (parameter t along the segment, 0 at the origin, 1 at the end).
    sx, tmx, tdx = _axis_start(kx, ox, dx)
    sy, tmy, tdy = _axis_start(ky, oy, dy)
    sz, tmz, tdz = _axis_start(kz, oz, dz)
    stride_x = ny * nz
    flat = (kx * ny + ky) * nz + kz
    free[flat] = 1
    # Incremental phase: OctoMap's loop, with its tie-breaking, plus the grid border.
    while True:
        if tmx < tmy:
            if tmx < tmz:
                kx += sx
                if kx < 0 or kx >= nx:
                    return
                tmx += tdx
                flat += sx * stride_x
            else:
                kz += sz
                if kz < 0 or kz >= nz:
                    return
                tmz += tdz
                flat += sz
        else:
            if tmy < tmz:
                ky += sy
                if ky < 0 or ky >= ny:
                    return
                tmy += tdy
                flat += sy * nz
            else:
                kz += sz
                if kz < 0 or kz >= nz:
                    return
                tmz += tdz
                flat += sz
        if kx == kex and ky == key and kz == kez:
            return
        # The ray ends inside the current cell (OctoMap: dist_from_origin > length).
        if min(tmx, min(tmy, tmz)) > 1.0:
            return
        free[flat] = 1


@numba.njit(cache=True)
def _mark_free(origin, ends, rays, shape, free):
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    for position in range(rays.shape[0]):
        r = rays[position]
        _cast_ray(ox, oy, oz, ends[r, 0], ends[r, 1], ends[r, 2], nx, ny, nz, free)


@numba.njit(cache=True)
def _apply_marks(occupied, free, box, shape, log_odds, observed, hit, miss, clamp_min, clamp_max):
    """OctoMap's ``updateNode`` on every marked cell in the box, occupied over free; returns (hit, freed)."""
    ny, nz = shape[1], shape[2]
    hits = 0
    frees = 0
    for i in range(box[0], box[3]):
        for j in range(box[1], box[4]):
            base = (i * ny + j) * nz
            for k in range(box[2], box[5]):
                flat = base + k
                is_hit = occupied[flat] != 0
                if not is_hit and free[flat] == 0:
                    continue
                value = log_odds[flat]
                if is_hit:
                    hits += 1
                    if not value >= clamp_max:  # OctoMap's early abort: no change at the threshold
                        value = value + hit
                        if value < clamp_min:
                            value = clamp_min
                        elif value > clamp_max:
                            value = clamp_max
                else:
                    frees += 1
                    if not value <= clamp_min:
                        value = value + miss
                        if value < clamp_min:
                            value = clamp_min
                        elif value > clamp_max:
                            value = clamp_max
                log_odds[flat] = value
                observed[flat] = True
    return hits, frees
