"""Point clouds and depth images into an occupancy grid, with OctoMap's semantics.

This implements the grid semantics of docs/design.md ("Occupancy grid semantics") the way OctoMap's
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

Where it lives. :class:`~drake_belief.grid.OccupancyGrid` owns every update
(its ``integrate_points``, ``integrate_depth_image``, ``integrate_hits``,
``integrate_misses``, ``integrate_contacts``, ``mark_swept``), with one update
path and one clamp-and-update routine, as OctoMap's ``OccupancyOcTreeBase``
does; the functions here are the same calls in procedural form. Depth pixels are back-projected by
:func:`drake_belief.camera.back_project`. The compiled kernels take arrays and
return cell lists, and never touch a grid: ``drake_belief._raycast`` (units,
max range, the traversal) and ``drake_belief._ray_selection`` (which rays to
cast).

Speed. The traversal is Amanatides and Woo's ("A Fast Voxel Traversal Algorithm
for Ray Tracing", Eurographics 1987), the one in OctoMap's ``computeRayKeys``,
with OctoMap's tie-breaking and end test, compiled with numba. Instead of
OctoMap's hash sets, one scan marks the cells it touches in a per-cell byte
array and lists each once (occupied first, so occupied wins), then updates the
listed cells in place and clears their marks: a scan costs what it touches,
not the grid's size. Every traversal loop is bounded by the grid's size, and a
sensor origin more than 2**32 cells from the grid, where a ray cannot be cast
to a cell's precision, is an error.

Duplicate endpoints are collapsed before casting (OctoMap's ``discretize`` idea,
but without moving the points): rays are grouped by endpoint cell; a cell with
at most six rays casts them all, a crowded cell only its six angularly extreme
rays, and rays on the edge of the scan's coverage are always cast
(``drake_belief._ray_selection.select_rays``). Hits never change, and a sparse cloud is
cast exactly. A dense cloud is not quite exact, because rays to different
points of one cell cross different cells, and a cell that only a dropped ray
clips is missed. Casting every ray (``every_ray=True``) agrees with OctoMap in
every cell (on an aligned grid, for points OctoMap can hold, i.e. float32). A
ray that ends on a cell face, edge or corner (or within rounding of one) is
cast there in OctoMap's own arithmetic (float32 points, direction and length,
its float32 half cell, its double steps), since rounding decides its last free
cells (``drake_belief._raycast``); other rays need no such care. How closely
collapsing agrees, and how much faster it is, is measured by
``benchmarks/integrate_vs_octomap.py`` (the README's Performance section). A
wide scan (a rotating lidar) finds the edge of its coverage in azimuth and elevation, the azimuth
wrapping around (``drake_belief._ray_selection.boundary_rays``).

Threads. A scan's rays may be cast in several threads at once (the ``threads``
argument of ``integrate_points`` and ``integrate_depth_image``; by default 2
where two cores are available, ``drake_belief._workspace.DEFAULT_SCAN_THREADS``).
The rays are split into consecutive parts of about equal estimated work
(``drake_belief._raycast.plan_scan``, ``PARTS_PER_THREAD`` parts per thread),
which the threads share out as they go: each casts its own run of parts,
then takes the remaining parts of the others
(``drake_belief._threads.SharedParts``), so a thread slowed by the rest of
the machine holds up none of the others. Every part is cast into the scan's
shared mark array; the casting only ever stores the same value there, and
the hits and the collection of the marked cells run after every part has
finished, so the result is the same for every thread count. Scans of fewer
than ``2 * MIN_VISITS_PER_THREAD`` estimated cell visits use one thread.
With two threads or more, a scan of many rays also finds the edge of its
coverage in a worker thread while it groups its rays by endpoint cell
(``drake_belief._ray_selection.select_rays``), with the same result.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from drake_belief.camera import PinholeIntrinsics
from drake_belief.scan_rays import IntegrationStats

if TYPE_CHECKING:
    from drake_belief.grid import OccupancyGrid

ArrayLike = np.typing.ArrayLike


def integrate_points(
    occupancy: OccupancyGrid,
    points_W: ArrayLike,
    sensor_origin_W: ArrayLike,
    max_range: float | None = None,
    *,
    every_ray: bool = False,
    threads: int | None = None,
) -> IntegrationStats:
    """Integrate one point cloud scan into ``occupancy`` (:meth:`OccupancyGrid.integrate_points`).

    Raises:
        InvalidSensorDataError: bad points, origin or max range; InvalidParameterError:
            a bad thread count (the grid is left unchanged).
    """
    return occupancy.integrate_points(points_W, sensor_origin_W, max_range, every_ray=every_ray, threads=threads)


def integrate_depth_image(
    occupancy: OccupancyGrid,
    depth: ArrayLike,
    intrinsics: object,
    X_WC: ArrayLike,
    max_range: float | None = None,
    no_return_is_free: bool = True,
    *,
    threads: int | None = None,
) -> IntegrationStats:
    """Integrate one depth image into ``occupancy`` (:meth:`OccupancyGrid.integrate_depth_image`).

    Raises:
        InvalidSensorDataError: bad image, intrinsics, pose or max range; InvalidParameterError:
            a bad thread count (the grid is left unchanged).
    """
    return occupancy.integrate_depth_image(depth, intrinsics, X_WC, max_range, no_return_is_free, threads=threads)


__all__ = ["IntegrationStats", "PinholeIntrinsics", "integrate_depth_image", "integrate_points"]
