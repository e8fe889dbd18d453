"""The occupancy grid against OctoMap itself (the ``pyoctomap`` binding), side by side.

The same clouds go into both; the grid's prior is 0.5 (OctoMap's new nodes start
at log-odds 0) and its origin a multiple of the resolution (so its cells are
OctoMap's voxels); points are rounded to float32 first, as OctoMap stores them.
OctoMap's tree is read back leaf by leaf onto the grid (pruned nodes expanded);
cells outside the grid are not compared. A cell agrees when both say the same
observed / unobserved and, if observed, the same log-odds to 1e-5. The
agreement is printed over the cells that either map touched (the harder
measure) and over the whole grid.
"""

import numpy as np
import pyoctomap  # a test dependency: an import error, not a skip, when it is missing
import pytest

from drake_belief import OccupancyGrid, VoxelGrid
from drake_belief.testing import cloud_of, look_at, octomap_agreement, table_top_grid, table_top_scene


def float32(array):
    return np.asarray(array, dtype=np.float32).astype(np.float64)


def check_agreement(occupancy, tree, label, at_least=0.999):
    all_cells, touched, mismatches = octomap_agreement(occupancy, tree)
    print(
        f"{label}: {touched:.5%} of touched cells agree with OctoMap ({mismatches} differ), "
        f"{all_cells:.5%} of all {occupancy.grid.num_cells} cells"
    )
    assert touched >= at_least and all_cells >= at_least
    return touched


@pytest.fixture(scope="module")
def table_top():
    depth, intrinsics, X_WC = table_top_scene(320, 240)
    points_W, origin_W = cloud_of(depth, intrinsics, X_WC)
    return points_W, origin_W


@pytest.mark.parametrize("resolution", [0.04, 0.02])
def test_table_top_depth_cloud_agrees_with_octomap(table_top, resolution):
    points_W, origin_W = table_top
    grid = table_top_grid(resolution)
    tree = pyoctomap.OcTree(resolution)
    tree.insertPointCloud(points_W, origin_W)
    ours = OccupancyGrid(grid, prior=0.5)
    stats = ours.integrate_points(points_W, origin_W)
    assert stats.points_integrated == len(points_W) and stats.cells_hit > 100
    check_agreement(ours, tree, f"table top, {len(points_W)} points, {resolution * 100:.0f} cm")
    every_ray = OccupancyGrid(grid, prior=0.5)
    every_ray.integrate_points(points_W, origin_W, every_ray=True)
    check_agreement(every_ray, tree, "  the same, casting every ray", at_least=0.99999)


def test_random_clouds_with_max_range_agree_with_octomap():
    rng = np.random.default_rng(11)
    resolution = 0.05
    grid = VoxelGrid((40, 40, 30), resolution, origin=(-1.0, -1.0, -0.5))
    for trial in range(3):
        origin_W = float32(rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.5]))
        directions = rng.normal(size=(3000, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        points_W = float32(origin_W + directions * rng.uniform(0.05, 1.6, size=(3000, 1)))
        max_range = float(rng.uniform(0.6, 1.2))
        tree = pyoctomap.OcTree(resolution)
        tree.insertPointCloud(points_W, origin_W, max_range=max_range)
        ours = OccupancyGrid(grid, prior=0.5)
        stats = ours.integrate_points(points_W, origin_W, max_range=max_range)
        assert stats.points_cut_at_max_range > 0
        check_agreement(ours, tree, f"random cloud {trial}, max range {max_range:.2f} m")


def test_sensor_outside_the_grid_and_rays_beyond_it_agree_with_octomap():
    """A sensor metres outside the grid, rays that cross it and end far beyond it (OctoMap's tree is unbounded)."""
    rng = np.random.default_rng(12)
    resolution = 0.05
    grid = VoxelGrid((40, 40, 30), resolution, origin=(-1.0, -1.0, -0.5))
    for trial in range(2):
        origin_W = float32(rng.uniform([2.0, 1.5, 1.0], [6.0, 4.0, 3.0]))
        targets = rng.uniform([-1.0, -1.0, -0.5], [1.0, 1.0, 1.0], size=(2000, 3))
        offsets = targets - origin_W
        reach = rng.uniform(0.5, 3.0, size=(2000, 1))  # up to 3 times as far: many rays end beyond the grid
        points_W = float32(origin_W + offsets * reach)
        tree = pyoctomap.OcTree(resolution)
        tree.insertPointCloud(points_W, origin_W)
        every_ray = OccupancyGrid(grid, prior=0.5)
        stats = every_ray.integrate_points(points_W, origin_W, every_ray=True)
        assert stats.cells_freed > 1000
        check_agreement(every_ray, tree, f"sensor outside {trial}, every ray", at_least=0.9999)
        ours = OccupancyGrid(grid, prior=0.5)
        ours.integrate_points(points_W, origin_W)
        check_agreement(ours, tree, f"sensor outside {trial}")


def test_several_scans_accumulate_and_clamp_like_octomap(table_top):
    """Three scans from different poses, then the first again and again: log-odds sums and clamping agree."""
    resolution = 0.04
    grid = table_top_grid(resolution)
    tree = pyoctomap.OcTree(resolution)
    ours = OccupancyGrid(grid, prior=0.5)
    scans = []
    for eye in [(0.05, -0.62, 1.5), (0.7, -0.4, 1.3), (-0.6, -0.5, 1.4)]:
        depth, intrinsics, X_WC = table_top_scene(160, 120, look_at(eye, (0.0, 0.1, 0.75)))
        scans.append(cloud_of(depth, intrinsics, X_WC))
    for points_W, origin_W in scans + [scans[0]] * 4:
        tree.insertPointCloud(points_W, origin_W)
        ours.integrate_points(points_W, origin_W)
    assert np.any(ours.log_odds == ours.sensor_model.clamping_max_log_odds)
    assert np.any(ours.log_odds == ours.sensor_model.clamping_min_log_odds)
    check_agreement(ours, tree, "seven scans from three poses")


@pytest.mark.parametrize("boundary", ["face", "edge", "corner", "mixed"])
@pytest.mark.parametrize("sensor", ["inside", "outside"])
def test_rays_ending_on_cell_boundaries_agree_with_octomap_in_every_cell(boundary, sensor):
    """Rays whose end lies exactly on a cell face, edge or corner: there rounding decides the last free cells.

    The every-ray path casts such rays in OctoMap's own arithmetic, so not one cell differs (before, about a
    fifth to a half of such rays left a cell differing, most often the last cell before the end)."""
    rng = np.random.default_rng({"face": 1, "edge": 2, "corner": 3, "mixed": 4}[boundary] + 10 * (sensor == "outside"))
    resolution = 0.05
    grid = VoxelGrid((40, 40, 30), resolution, origin=(-1.0, -1.0, -0.5))
    origin_W = rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.5]) + np.array([2.5, 0.4, 0.2]) * (sensor == "outside")
    origin_W = float32(origin_W)
    count = 1500
    keys = rng.integers(-22, 22, size=(count, 3))
    points_W = (keys + rng.uniform(0.02, 0.98, (count, 3))) * resolution
    on = {"face": 1, "edge": 2, "corner": 3}
    for i in range(count):
        axes = rng.permutation(3)[: on.get(boundary, int(rng.integers(1, 4)))]
        points_W[i, axes] = keys[i, axes] * resolution
    points_W = float32(points_W)
    for max_range in (None, 0.9):
        tree = pyoctomap.OcTree(resolution)
        if max_range is None:
            tree.insertPointCloud(points_W, origin_W)
        else:
            tree.insertPointCloud(points_W, origin_W, max_range=max_range)
        ours = OccupancyGrid(grid, prior=0.5)
        ours.integrate_points(points_W, origin_W, max_range=max_range, every_ray=True)
        _, _, mismatches = octomap_agreement(ours, tree)
        assert mismatches == 0, f"{boundary}, sensor {sensor}, max range {max_range}: {mismatches} cells differ"
