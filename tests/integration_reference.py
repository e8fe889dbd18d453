"""A slow, obviously correct reference for ``drake_belief.integration`` (tests only).

Plain numpy, one ray at a time, no traversal algorithm: a ray is sampled at the
midpoint of every interval between two consecutive crossings of a cell boundary
plane (the finest sampling that can matter; any finer sample lands in a cell
already sampled), and the cells of those samples, before the end point's cell,
are the ray's free cells, with the origin's own cell (as OctoMap's
``computeRayKeys``). Then OctoMap's rules (``computeUpdate``): occupied
cells are the end cells of uncut rays, free cells the union of all free cells
minus the occupied ones, each updated once with clamping (``updateNode``).
"""

from __future__ import annotations

import numpy as np

from drake_belief import OccupancyGrid


def grid_units(grid, points_W: np.ndarray) -> np.ndarray:
    """Points in grid units (cell (i, j, k) is [i, i+1) x [j, j+1) x [k, k+1)), OctoMap's way: the grid's own map."""
    return grid.to_units(points_W)


def ray_free_cells(origin_units: np.ndarray, end_units: np.ndarray, shape) -> set[tuple[int, int, int]]:
    """Cells of the grid that the segment crosses before the end point's cell."""
    direction = end_units - origin_units
    crossings = [0.0, 1.0]
    for axis in range(3):
        if direction[axis] == 0.0:
            continue
        low, high = sorted((origin_units[axis], end_units[axis]))
        # Every boundary plane the segment crosses inside the grid, and the grid's own faces: samples
        # outside the grid are dropped anyway, so planes beyond its faces cannot matter (long rays stay cheap).
        planes = np.arange(max(np.floor(low) + 1.0, 0.0), min(np.floor(high), float(shape[axis])) + 1.0)
        crossings.extend(((planes - origin_units[axis]) / direction[axis]).tolist())
    parameters = np.unique(np.clip(np.array(crossings), 0.0, 1.0))
    midpoints = 0.5 * (parameters[:-1] + parameters[1:])
    samples = origin_units + midpoints[:, None] * direction
    # Cells as floats (a sample far outside the grid does not fit an int64), converted where inside the grid.
    cells = np.floor(samples)
    end_cell = tuple(float(v) for v in np.floor(end_units))
    origin_cell = tuple(float(v) for v in np.floor(origin_units))
    if origin_cell == end_cell:
        return set()

    def inside(cell) -> bool:
        return all(0 <= cell[a] < shape[a] for a in range(3))

    # OctoMap puts the origin's own cell on the ray even when the origin lies on its boundary.
    result = {tuple(int(v) for v in origin_cell)} if inside(origin_cell) else set()
    for cell in map(tuple, cells.tolist()):
        if cell == end_cell:
            break
        if inside(cell):
            result.add(tuple(int(v) for v in cell))
    return result


def reference_integrate_points(occupancy: OccupancyGrid, points_W, sensor_origin_W, max_range=None) -> dict:
    """What one scan should do; returns new (log_odds, observed) arrays and counts, leaving ``occupancy`` alone."""
    grid = occupancy.grid
    points = np.asarray(points_W, dtype=np.float64).reshape(-1, 3)
    origin = np.asarray(sensor_origin_W, dtype=np.float64)
    finite = np.isfinite(points).all(axis=1)
    origin_units = grid_units(grid, origin[None])[0]
    occupied: set[tuple[int, int, int]] = set()
    free: set[tuple[int, int, int]] = set()
    cut_count = 0
    for point in points[finite]:
        offset = point - origin
        scale = float(np.abs(offset).max()) or 1.0
        length = scale * float(np.linalg.norm(offset / scale))  # no overflow for huge offsets
        cut = max_range is not None and length > max_range
        end = origin + offset / length * max_range if cut else point
        cut_count += int(cut)
        end_units = grid_units(grid, end[None])[0]
        free |= ray_free_cells(origin_units, end_units, grid.shape)
        if not cut:
            cell = tuple(int(v) for v in np.floor(end_units))
            if all(0 <= cell[a] < grid.shape[a] for a in range(3)):
                occupied.add(cell)
    free -= occupied
    log_odds = np.array(occupancy.log_odds, dtype=np.float32)
    observed = np.array(occupancy.observed)
    model = occupancy.sensor_model
    for cells, update in ((occupied, model.hit_log_odds), (free, model.miss_log_odds)):
        for cell in cells:
            log_odds[cell] = octomap_update(log_odds[cell], update, model)
            observed[cell] = True
    return {
        "log_odds": log_odds,
        "observed": observed,
        "occupied": occupied,
        "free": free,
        "points_integrated": int(finite.sum()),
        "points_cut_at_max_range": cut_count,
    }


def octomap_update(value: np.float32, update: np.float32, model) -> np.float32:
    """OctoMap's updateNode + updateNodeLogOdds on one float32 value."""
    value = np.float32(value)
    if update >= 0 and value >= model.clamping_max_log_odds:
        return value
    if update <= 0 and value <= model.clamping_min_log_odds:
        return value
    value = np.float32(value + update)
    if value < model.clamping_min_log_odds:
        return model.clamping_min_log_odds
    if value > model.clamping_max_log_odds:
        return model.clamping_max_log_odds
    return value
