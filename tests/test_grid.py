"""VoxelGrid index math and OccupancyGrid state."""

import numpy as np
import pytest

from drake_belief import CellOutOfGridError, InvalidGridError, OccupancyGrid, SensorModel, VoxelGrid, logit


def test_index_math_round_trips():
    grid = VoxelGrid((4, 5, 6), 0.1, origin=(-0.2, 0.0, 1.0))
    assert grid.num_cells == 120
    np.testing.assert_allclose(grid.upper, [0.2, 0.5, 1.6])
    ijk = np.array([[0, 0, 0], [3, 4, 5], [1, 2, 3]])
    flat = grid.flat_index(ijk)
    np.testing.assert_array_equal(flat, np.ravel_multi_index(ijk.T, grid.shape))
    np.testing.assert_array_equal(grid.grid_index(flat), ijk)
    centres = grid.cell_center(ijk)
    np.testing.assert_allclose(centres[0], [-0.15, 0.05, 1.05])
    np.testing.assert_array_equal(grid.point_to_index(centres), ijk)
    np.testing.assert_array_equal(grid.point_to_flat_index(centres), flat)
    np.testing.assert_allclose(grid.cell_centers()[3, 4, 5], centres[1])
    np.testing.assert_allclose(grid.flat_cell_center(flat), centres)


def test_points_outside_and_on_boundaries():
    grid = VoxelGrid((2, 2, 2), 1.0)
    points = np.array([[1.0, 0.5, 0.5], [2.0, 0.5, 0.5], [-1e-12, 0.5, 0.5], [np.nan, 0, 0], [0.0, 0.0, 0.0]])
    # A point on the boundary between cells belongs to the higher one (OctoMap's floor convention).
    np.testing.assert_array_equal(grid.point_to_flat_index(points), [4, -1, -1, -1, 0])
    np.testing.assert_array_equal(grid.contains_point(points), [True, False, False, False, True])


def test_bounds_are_checked():
    grid = VoxelGrid((2, 3, 4), 1.0)
    with pytest.raises(CellOutOfGridError, match=r"\(2, 0, 0\)"):
        grid.flat_index([[2, 0, 0]])
    with pytest.raises(CellOutOfGridError, match="24"):
        grid.grid_index([24])
    with pytest.raises(CellOutOfGridError, match="-1"):
        grid.grid_index([-1])


def test_grid_equality_and_dict_round_trip():
    grid = VoxelGrid((2, 3, 4), 0.02, origin=(0.1, 0.2, 0.3))
    assert VoxelGrid.from_dict(grid.to_dict()) == grid
    assert grid != VoxelGrid((2, 3, 4), 0.02)
    assert hash(VoxelGrid.from_dict(grid.to_dict())) == hash(grid)


def test_occupancy_starts_at_prior_and_tracks_observed():
    grid = VoxelGrid((5, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    assert occupancy.log_odds.dtype == np.float32
    np.testing.assert_allclose(occupancy.probabilities(), 0.3, rtol=1e-6)
    assert not occupancy.observed.any()
    p = np.full(grid.shape, 0.3)
    p[1] = 0.0
    p[3] = 1.0
    occupancy.set_probabilities(p)
    np.testing.assert_array_equal(occupancy.observed.reshape(-1), [False, True, False, True, False])
    probabilities = occupancy.probabilities().reshape(-1)
    assert probabilities[1] == 0.0 and probabilities[3] == 1.0
    occupancy.mark_swept(np.array([True, False, False, False, False]).reshape(grid.shape))
    assert occupancy.fusion_probabilities().reshape(-1)[0] == occupancy.swept_occupancy
    copy = occupancy.copy()
    occupancy.reset()
    assert not occupancy.observed.any() and not occupancy.swept.any()
    assert copy.swept.any() and copy.observed.sum() == 2


def test_sensor_model_defaults_are_octomaps():
    model = SensorModel()
    assert model.hit_log_odds == pytest.approx(0.847, abs=1e-3)
    assert model.miss_log_odds == pytest.approx(-0.405, abs=1e-3)
    assert model.clamping_min_log_odds == pytest.approx(-2.0, abs=1e-3)
    assert model.clamping_max_log_odds == pytest.approx(3.51, abs=1e-2)
    assert logit(0.5) == 0.0
    with pytest.raises(ValueError, match="prob_hit"):
        SensorModel(prob_hit=0.4)
    with pytest.raises(ValueError, match="clamping_min"):
        SensorModel(clamping_min=0.99)


@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (-0.3, 0.2, 1.1), (0.0123, -0.0377, 0.5)])
def test_point_cells_are_the_cells_the_sensor_updates(origin):
    """point_to_index and integrate_points agree on every cell boundary (OctoMap's key arithmetic)."""
    grid = VoxelGrid((40, 3, 3), 0.1, origin=origin)
    boundaries = grid.origin[0] + np.arange(1, 40) * 0.1
    for x in boundaries:
        occupancy = OccupancyGrid(grid)
        point = np.array([[x, grid.origin[1] + 0.15, grid.origin[2] + 0.15]])
        occupancy.integrate_points(point, point[0] + [0.0, 0.0, 0.1])
        hit = np.flatnonzero(occupancy.log_odds.reshape(-1) > 0)
        np.testing.assert_array_equal(hit, grid.point_to_flat_index(point), err_msg=f"x = {x!r}")


def test_grid_with_too_many_cells_is_rejected():
    with pytest.raises(InvalidGridError, match="too many cells"):
        VoxelGrid((3_000_000,) * 3, 1.0)


def test_copies_share_read_only_arrays_and_stay_independent():
    grid = VoxelGrid((10, 3, 3), 0.1)
    occupancy = OccupancyGrid(grid)
    copy = occupancy.copy()
    assert not occupancy.log_odds.flags.writeable and not occupancy.observed.flags.writeable
    assert np.shares_memory(copy.log_odds, occupancy.log_odds)  # no per-cell cost
    occupancy.integrate_points(np.array([[0.85, 0.15, 0.15]]), [0.05, 0.15, 0.15])
    occupancy.mark_swept(np.ones(grid.shape, dtype=bool))
    assert occupancy.observed.sum() == 9 and occupancy.swept.all()
    assert not copy.observed.any() and not copy.swept.any()
    np.testing.assert_array_equal(copy.log_odds, OccupancyGrid(grid).log_odds)
