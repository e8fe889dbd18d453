"""free_only rays (returns on known geometry): they carve free space up to their point and hit nothing.

The reference is built from single-ray scans, each obviously right: a scan's free cells are the union of
the cells each ray alone frees, less the cells its hitting rays end in, each updated once.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief.camera import PinholeIntrinsics, back_project
from drake_belief.errors import InvalidSensorDataError
from drake_belief.grid import OccupancyGrid
from drake_belief.voxel_grid import VoxelGrid

GRID = VoxelGrid((12, 12, 10), 0.05, (0.0, 0.0, 0.0))
ORIGIN = np.array([0.31, 0.27, 0.93])


def freed_alone(point: np.ndarray) -> np.ndarray:
    """Flat indices of the cells one ray frees on its own (before its end cell)."""
    grid = OccupancyGrid(GRID)
    grid.integrate_points(point[None], ORIGIN, every_ray=True)
    return np.flatnonzero((grid.observed & (grid.log_odds < 0)).reshape(-1))


def reference(points: np.ndarray, free_only: np.ndarray) -> OccupancyGrid:
    hits = np.unique(GRID.point_to_flat_index(points[~free_only])) if (~free_only).any() else np.zeros(0, int)
    freed = np.unique(np.concatenate([freed_alone(p) for p in points]))
    grid = OccupancyGrid(GRID)
    grid.integrate_hits(hits)
    grid.integrate_misses(np.setdiff1d(freed, hits))
    return grid


def test_free_only_points_equal_the_single_ray_reference():
    rng = np.random.default_rng(3)
    points = rng.uniform([0.02, 0.02, 0.02], [0.58, 0.58, 0.3], size=(60, 3))
    free_only = rng.random(60) < 0.5
    grid = OccupancyGrid(GRID)
    stats = grid.integrate_points(points, ORIGIN, every_ray=True, free_only=free_only)
    expected = reference(points, free_only)
    np.testing.assert_array_equal(grid.log_odds, expected.log_odds)
    np.testing.assert_array_equal(grid.observed, expected.observed)
    assert stats.points_cut_at_max_range == free_only.sum()
    everything_free = OccupancyGrid(GRID)
    everything_free.integrate_points(points, ORIGIN, free_only=np.ones(60, bool))
    assert not (everything_free.log_odds > 0).any() and everything_free.observed.any()


def test_a_depth_image_with_free_only_pixels_equals_its_points():
    intrinsics = PinholeIntrinsics(16, 12, 14.0, 14.0, 7.5, 5.5)
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking down
    X_WC[:3, 3] = ORIGIN
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.65, 0.9, size=(12, 16)).astype(np.float32)
    free_only = rng.random((12, 16)) < 0.4
    image_grid = OccupancyGrid(GRID)
    image_grid.integrate_depth_image(depth, intrinsics, X_WC, free_only=free_only)
    points = back_project(depth, intrinsics, X_WC)
    points_grid = OccupancyGrid(GRID)
    points_grid.integrate_points(points, ORIGIN, free_only=free_only.reshape(-1))
    np.testing.assert_array_equal(image_grid.log_odds, points_grid.log_odds)
    plain = OccupancyGrid(GRID)
    plain.integrate_depth_image(depth, intrinsics, X_WC)
    assert (plain.log_odds > 0).sum() > (image_grid.log_odds > 0).sum()  # fewer hits, as it should


@pytest.mark.parametrize("mask", [np.ones(3, dtype=np.int64), np.ones(4, dtype=bool)])
def test_a_bad_free_only_mask_is_refused_and_the_grid_is_unchanged(mask):
    grid = OccupancyGrid(GRID)
    with pytest.raises(InvalidSensorDataError, match="free_only must be a bool mask of shape"):
        grid.integrate_points(np.full((3, 3), 0.2), ORIGIN, free_only=mask)
    assert not grid.observed.any()
