"""Point clouds and depth images into the occupancy grid (drake_belief.integration).

Geometric ground truth first (free along a ray, occupied at its end, unknown
beyond; max range; clipping; occupied wins; non-finite points), then the fast
kernel against the slow reference of ``integration_reference``, then depth
images and bad input. OctoMap itself is in ``test_octomap_agreement.py``.
"""

import math
import zlib

import numpy as np
import pytest
from integration_reference import octomap_update, reference_integrate_points

from drake_belief import (
    IntegrationStats,
    InvalidSensorDataError,
    OccupancyGrid,
    PinholeIntrinsics,
    SensorModel,
    VoxelGrid,
)

MODEL = SensorModel()
HIT = MODEL.hit_log_odds
MISS = MODEL.miss_log_odds


def line_world(prior=0.5):
    """Ten cells along x (0.1 m), three across; the sensor ray runs along the middle row."""
    return OccupancyGrid(VoxelGrid((10, 3, 3), 0.1), prior=prior)


def along(x):
    return np.array([[x, 0.15, 0.15]])


SENSOR = np.array([0.05, 0.15, 0.15])


def row(occupancy):
    return np.array(occupancy.log_odds[:, 1, 1]), np.array(occupancy.observed[:, 1, 1])


def assert_only_middle_row_touched(occupancy):
    observed = np.array(occupancy.observed)
    observed[:, 1, 1] = False
    assert not observed.any()


# -- geometric ground truth ------------------------------------------------------------------------


def test_free_along_the_ray_occupied_at_its_end_unknown_beyond():
    occupancy = line_world()
    stats = occupancy.integrate_points(along(0.55), SENSOR)
    log_odds, observed = row(occupancy)
    np.testing.assert_array_equal(observed, [True] * 6 + [False] * 4)
    np.testing.assert_array_equal(log_odds[:5], np.full(5, MISS, dtype=np.float32))
    assert log_odds[5] == HIT
    np.testing.assert_array_equal(log_odds[6:], np.zeros(4, dtype=np.float32))  # unknown: still the prior
    assert_only_middle_row_touched(occupancy)
    assert stats == IntegrationStats(points_total=1, points_integrated=1, cells_hit=1, cells_freed=5)
    assert occupancy.log_odds.dtype == np.float32 and occupancy.observed.dtype == np.bool_


def test_unknown_differs_from_prior_with_another_prior():
    occupancy = line_world(prior=0.3)
    occupancy.integrate_points(along(0.55), SENSOR)
    log_odds, observed = row(occupancy)
    prior = occupancy.prior_log_odds
    assert log_odds[5] == np.float32(prior + HIT)
    assert log_odds[0] == np.float32(prior + MISS)
    assert np.all(log_odds[6:] == prior) and not observed[6:].any()


def test_point_in_the_sensor_cell_is_a_hit_and_frees_nothing():
    occupancy = line_world()
    stats = occupancy.integrate_points(along(0.07), SENSOR)
    log_odds, observed = row(occupancy)
    assert observed.tolist() == [True] + [False] * 9 and log_odds[0] == HIT
    assert stats.cells_freed == 0 and stats.cells_hit == 1


def test_max_range_cuts_the_ray_and_updates_free_cells_only():
    occupancy = line_world()
    stats = occupancy.integrate_points(along(0.55), SENSOR, max_range=0.32)
    log_odds, observed = row(occupancy)
    # Cut at x = 0.37: cells 0-2 free; the cut cell 3 and everything beyond are left alone (OctoMap).
    np.testing.assert_array_equal(observed, [True] * 3 + [False] * 7)
    np.testing.assert_array_equal(log_odds[:3], np.full(3, MISS, dtype=np.float32))
    assert stats.points_cut_at_max_range == 1 and stats.cells_hit == 0 and stats.cells_freed == 3
    # Within max range nothing is cut.
    other = line_world()
    assert other.integrate_points(along(0.55), SENSOR, max_range=0.51).points_cut_at_max_range == 0
    assert row(other)[0][5] == HIT


def test_max_range_infinity_means_no_limit():
    limited, unlimited = line_world(), line_world()
    limited.integrate_points(along(0.55), SENSOR, max_range=math.inf)
    unlimited.integrate_points(along(0.55), SENSOR)
    np.testing.assert_array_equal(limited.log_odds, unlimited.log_odds)


def test_sensor_outside_the_grid_updates_the_cells_inside():
    occupancy = line_world()
    stats = occupancy.integrate_points(along(0.55), np.array([-0.45, 0.15, 0.15]))
    log_odds, observed = row(occupancy)
    np.testing.assert_array_equal(observed, [True] * 6 + [False] * 4)
    assert log_odds[5] == HIT and np.all(log_odds[:5] == MISS)
    assert stats.cells_freed == 5 and stats.cells_hit == 1


def test_ray_leaving_the_grid_frees_the_cells_inside_and_hits_nothing():
    occupancy = line_world()
    stats = occupancy.integrate_points(along(1.73), SENSOR)
    log_odds, observed = row(occupancy)
    assert observed.all() and np.all(log_odds == MISS)
    assert stats.cells_hit == 0 and stats.cells_freed == 10


def test_ray_that_misses_the_grid_changes_nothing():
    occupancy = line_world()
    stats = occupancy.integrate_points(np.array([[0.55, 0.9, 0.15]]), np.array([-0.5, 0.9, 0.15]))
    assert not occupancy.observed.any() and stats.cells_updated == 0
    assert stats.points_integrated == 1


def test_oblique_ray_through_sensor_outside_the_grid_matches_reference():
    occupancy = line_world()
    points = np.array([[0.93, 0.27, 0.03], [0.41, 0.05, 0.26]])
    sensor = np.array([-0.71, -0.33, 0.52])
    expected = reference_integrate_points(occupancy, points, sensor)
    occupancy.integrate_points(points, sensor)
    np.testing.assert_array_equal(occupancy.observed, expected["observed"])
    np.testing.assert_array_equal(occupancy.log_odds, expected["log_odds"])
    assert occupancy.observed.sum() > 2


def test_occupied_wins_over_free_within_one_scan():
    occupancy = line_world()
    occupancy.integrate_points(np.vstack([along(0.35), along(0.75)]), SENSOR)
    log_odds, observed = row(occupancy)
    assert observed[:8].all() and not observed[8:].any()
    assert log_odds[3] == HIT and log_odds[7] == HIT  # cell 3 is also on the ray to 0.75
    assert np.all(log_odds[[0, 1, 2, 4, 5, 6]] == MISS)


def test_each_cell_is_updated_once_per_scan():
    occupancy = line_world()
    points = np.vstack([along(0.51 + 0.008 * i) for i in range(10)] * 3)
    stats = occupancy.integrate_points(points, SENSOR)
    log_odds, _ = row(occupancy)
    assert log_odds[5] == HIT and np.all(log_odds[:5] == MISS)
    assert stats.cells_hit == 1 and stats.cells_freed == 5 and stats.points_integrated == 30


def test_repeated_scans_accumulate_in_float32_and_clamp_like_octomap():
    occupancy = line_world()
    hit_value, miss_value = np.float32(0.0), np.float32(0.0)
    for scan in range(12):
        occupancy.integrate_points(along(0.55), SENSOR)
        hit_value = octomap_update(hit_value, HIT, MODEL)
        miss_value = octomap_update(miss_value, MISS, MODEL)
        log_odds, _ = row(occupancy)
        assert log_odds[5] == hit_value and log_odds[0] == miss_value, scan
    assert hit_value == MODEL.clamping_max_log_odds and miss_value == MODEL.clamping_min_log_odds
    # A miss on a cell at the upper clamp starts from the clamp, not from an overshoot.
    occupancy.integrate_points(along(0.95), SENSOR)
    assert row(occupancy)[0][5] == np.float32(MODEL.clamping_max_log_odds + MISS)


def test_certain_cells_stay_sensible():
    """Cells at probability 0 or 1 (log-odds -+inf, set directly), seen again (OctoMap's rules)."""
    occupancy = line_world()
    probabilities = np.full(occupancy.grid.shape, 0.5)
    probabilities[5, 1, 1] = 1.0  # certain, seen occupied again: stays certain
    probabilities[2, 1, 1] = 1.0  # certain, seen free: drops to the upper clamp
    probabilities[1, 1, 1] = 0.0  # certain free, seen free again: stays certain
    occupancy.set_probabilities(probabilities)
    occupancy.integrate_points(along(0.55), SENSOR)
    log_odds, _ = row(occupancy)
    assert log_odds[5] == np.inf
    assert log_odds[2] == MODEL.clamping_max_log_odds
    assert log_odds[1] == -np.inf
    # Certain free, seen occupied: rises to the lower clamp.
    occupancy.integrate_points(along(0.15), SENSOR)
    assert row(occupancy)[0][1] == MODEL.clamping_min_log_odds
    assert not np.isnan(occupancy.log_odds).any()


def test_custom_sensor_model_is_used():
    model = SensorModel(prob_hit=0.9, prob_miss=0.2, clamping_min=0.05, clamping_max=0.99)
    occupancy = OccupancyGrid(VoxelGrid((10, 3, 3), 0.1), sensor_model=model)
    occupancy.integrate_points(along(0.55), SENSOR)
    log_odds, _ = row(occupancy)
    assert log_odds[5] == model.hit_log_odds and log_odds[0] == model.miss_log_odds


def test_non_finite_points_are_skipped_and_counted():
    occupancy = line_world()
    points = np.vstack([along(0.55), [[np.nan, 0.1, 0.1]], [[0.3, np.inf, 0.1]], [[-np.inf, 0.0, 0.0]]])
    stats = occupancy.integrate_points(points, SENSOR)
    reference = line_world()
    reference.integrate_points(along(0.55), SENSOR)
    np.testing.assert_array_equal(occupancy.log_odds, reference.log_odds)
    assert stats.points_total == 4 and stats.points_integrated == 1 and stats.points_skipped_nonfinite == 3


def test_all_nan_cloud_updates_nothing_and_says_so():
    occupancy = line_world()
    stats = occupancy.integrate_points(np.full((7, 3), np.nan), SENSOR)
    assert not occupancy.observed.any() and np.all(occupancy.log_odds == 0.0)
    assert stats == IntegrationStats(points_total=7, points_skipped_nonfinite=7)
    empty = occupancy.integrate_points(np.zeros((0, 3)), SENSOR)
    assert empty == IntegrationStats()


def test_cell_boundaries_follow_octomap_floor_convention():
    # A point exactly on a boundary belongs to the higher cell: floor(x / resolution).
    occupancy = OccupancyGrid(VoxelGrid((8, 1, 1), 0.25, origin=(-1.0, 0.0, 0.0)))
    occupancy.integrate_points(np.array([[0.5, 0.125, 0.125]]), np.array([-0.875, 0.125, 0.125]))
    log_odds = occupancy.log_odds[:, 0, 0]
    assert log_odds[6] == HIT and np.all(log_odds[:6] == MISS) and not occupancy.observed[7, 0, 0]


def test_integer_points_are_accepted():
    occupancy = OccupancyGrid(VoxelGrid((6, 1, 1), 1.0))
    stats = occupancy.integrate_points(np.array([[4, 0, 0]]), np.array([0.5, 0.5, 0.5]))
    assert stats.cells_hit == 1 and occupancy.log_odds[4, 0, 0] == HIT


# -- the fast kernel against the slow reference ----------------------------------------------------


def random_case(rng, aligned):
    shape = tuple(int(v) for v in rng.integers(6, 14, size=3))
    resolution = float(rng.choice([0.05, 0.1, 0.2]))
    origin = rng.integers(-5, 5, size=3) * resolution
    if not aligned:
        origin = origin + rng.uniform(-0.5, 0.5, size=3) * resolution
    occupancy = OccupancyGrid(VoxelGrid(shape, resolution, origin), prior=float(rng.uniform(0.2, 0.8)))
    lower, upper = occupancy.grid.origin, occupancy.grid.upper
    span = upper - lower
    if rng.random() < 0.6:
        sensor = rng.uniform(lower, upper)
    else:
        sensor = lower - rng.uniform(0.1, 1.0, size=3) * span  # outside the grid
    points = rng.uniform(lower - 0.3 * span, upper + 0.3 * span, size=(int(rng.integers(1, 60)), 3))
    if rng.random() < 0.3:
        points[rng.integers(len(points))] = np.nan
    max_range = None if rng.random() < 0.5 else float(rng.uniform(0.3, 1.0) * np.linalg.norm(span))
    if rng.random() < 0.5:  # some prior evidence, including clamped cells
        occupancy.set_log_odds(rng.choice([-2.5, -1.0, 0.0, 1.0, 3.5], size=shape).astype(np.float32))
    return occupancy, points, sensor, max_range


@pytest.mark.parametrize("aligned", [True, False])
def test_fast_kernel_equals_reference_on_random_clouds(aligned):
    rng = np.random.default_rng(1234 + aligned)
    for trial in range(40):
        occupancy, points, sensor, max_range = random_case(rng, aligned)
        expected = reference_integrate_points(occupancy, points, sensor, max_range)
        stats = occupancy.integrate_points(points, sensor, max_range=max_range)
        np.testing.assert_array_equal(occupancy.observed, expected["observed"], err_msg=f"trial {trial}")
        np.testing.assert_array_equal(occupancy.log_odds, expected["log_odds"], err_msg=f"trial {trial}")
        assert stats.cells_hit == len(expected["occupied"]) and stats.cells_freed == len(expected["free"])
        assert stats.points_cut_at_max_range == expected["points_cut_at_max_range"]
        assert stats.points_integrated == expected["points_integrated"]


@pytest.mark.parametrize("case", ["far sensor", "long rays", "far sensor, long rays", "sensor inside, huge rays"])
def test_far_sensors_and_long_rays_equal_reference(case):
    """A sensor far outside the grid (1e4 to 1e6 m) and rays far beyond it are cast and clipped exactly."""
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    for trial in range(12):
        resolution = float(rng.choice([0.05, 0.1]))
        shape = tuple(int(v) for v in rng.integers(3, 12, size=3))
        occupancy = OccupancyGrid(VoxelGrid(shape, resolution, rng.integers(-4, 4, size=3) * resolution), prior=0.4)
        lower, upper = occupancy.grid.origin, occupancy.grid.upper
        centre = 0.5 * (lower + upper)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        distance = float(10.0 ** rng.uniform(4, 6))
        sensor = centre + direction * distance if "far sensor" in case else rng.uniform(lower, upper)
        points = rng.uniform(lower, upper, size=(int(rng.integers(1, 30)), 3))
        if "long rays" in case or "huge" in case:
            # The points, pushed on along their rays far beyond the grid: 1e4 .. 1e8 m, or 0.8e308 cells,
            # where 1 / (ray length in cells) is subnormal.
            reach = 0.8e308 * resolution if "huge" in case else 10.0 ** rng.uniform(4, 8, size=(len(points), 1))
            offsets = points - sensor
            points = sensor + offsets / np.linalg.norm(offsets, axis=1, keepdims=True) * reach
        max_range = None if rng.random() < 0.7 or "huge" in case else float(distance * rng.uniform(0.5, 2.0))
        expected = reference_integrate_points(occupancy, points, sensor, max_range)
        stats = occupancy.integrate_points(points, sensor, max_range=max_range, every_ray=True)
        message = f"{case}, trial {trial}"
        np.testing.assert_array_equal(occupancy.observed, expected["observed"], err_msg=message)
        np.testing.assert_array_equal(occupancy.log_odds, expected["log_odds"], err_msg=message)
        assert stats.cells_hit == len(expected["occupied"]) and stats.cells_freed == len(expected["free"]), message


def test_dense_surface_every_ray_equals_reference_and_collapsed_nearly():
    """Many points per endpoint cell: exact when every ray is cast; the collapsed default stays close."""
    rng = np.random.default_rng(7)
    occupancy = OccupancyGrid(VoxelGrid((24, 24, 12), 0.05, origin=(-0.6, -0.6, 0.0)))
    sensor = np.array([0.013, -0.021, 0.5513])
    x, y = np.meshgrid(np.linspace(-0.5, 0.5, 70), np.linspace(-0.45, 0.5, 70))
    x, y = x + rng.normal(scale=0.002, size=x.shape), y + rng.normal(scale=0.002, size=y.shape)
    z = 0.05 + 0.1 * x + 0.04 * np.sin(6.0 * y)
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    points = points[np.hypot(x.ravel() - 0.1, y.ravel() + 0.1) > 0.12]  # with a hole
    expected = reference_integrate_points(occupancy, points, sensor)
    exact = occupancy.copy()
    exact.integrate_points(points, sensor, every_ray=True)
    np.testing.assert_array_equal(exact.observed, expected["observed"])
    np.testing.assert_array_equal(exact.log_odds, expected["log_odds"])
    collapsed = occupancy.copy()
    collapsed.integrate_points(points, sensor)
    touched = collapsed.observed | exact.observed
    same = (collapsed.observed == exact.observed) & (collapsed.log_odds == exact.log_odds)
    agreement = 1.0 - np.count_nonzero(~same) / np.count_nonzero(touched)
    print(f"collapsed vs every ray on a dense surface: {agreement:.4%} of {np.count_nonzero(touched)} touched cells")
    assert agreement >= 0.995
    # Hits never depend on collapsing.
    np.testing.assert_array_equal(collapsed.log_odds == HIT, exact.log_odds == HIT)


# -- depth images ----------------------------------------------------------------------------------


def camera_along_x():
    """A camera at (0.05, 0.5, 0.5) looking along +x (C's z = W's x, C's x = W's -y, C's y = W's -z)."""
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    X_WC[:3, 3] = [0.05, 0.5, 0.5]
    return X_WC


def back_project(depth, intrinsics, X_WC):
    """The points of the pixels with a return, computed as integrate_depth_image computes them."""
    rows, columns = np.nonzero(np.isfinite(depth) & (depth > 0))
    d = depth[rows, columns].astype(np.float64)
    x = (columns - intrinsics.cx) / intrinsics.fx * d
    y = (rows - intrinsics.cy) / intrinsics.fy * d
    R, p = X_WC[:3, :3], X_WC[:3, 3]
    return np.stack([R[i, 0] * x + R[i, 1] * y + R[i, 2] * d + p[i] for i in range(3)], axis=1)


def test_depth_image_equals_its_point_cloud():
    rng = np.random.default_rng(3)
    intrinsics = PinholeIntrinsics(width=16, height=12, fx=14.0, fy=15.0, cx=7.3, cy=5.6)
    X_WC = camera_along_x()
    depth = rng.uniform(0.2, 0.9, size=(12, 16)).astype(np.float32)
    grid = VoxelGrid((20, 20, 20), 0.05)
    from_image, from_points = OccupancyGrid(grid), OccupancyGrid(grid)
    image_stats = from_image.integrate_depth_image(depth, intrinsics, X_WC)
    point_stats = from_points.integrate_points(back_project(depth, intrinsics, X_WC), X_WC[:3, 3])
    np.testing.assert_array_equal(from_image.log_odds, from_points.log_odds)
    np.testing.assert_array_equal(from_image.observed, from_points.observed)
    assert image_stats.cells_hit == point_stats.cells_hit > 0
    assert image_stats.points_total == 192 and image_stats.points_integrated == 192


def test_depth_image_pixel_conventions_and_no_return_carving():
    intrinsics = PinholeIntrinsics(width=3, height=3, fx=10.0, fy=10.0, cx=1.0, cy=1.0)
    X_WC = camera_along_x()
    grid = VoxelGrid((20, 10, 10), 0.1)  # camera in cell (0, 5, 5), optical axis along the cells (·, 5, 5)
    depth = np.full((3, 3), np.nan, dtype=np.float32)
    depth[0, 0] = 0.0  # too close
    depth[1, 1] = np.inf  # no return, on the optical axis
    depth[2, 2] = 0.62  # a return
    depth[0, 2] = 1.2  # a return beyond max range
    occupancy = OccupancyGrid(grid)
    stats = occupancy.integrate_depth_image(depth, intrinsics, X_WC, max_range=0.9, no_return_is_free=True)
    assert stats.points_total == 9 and stats.points_too_close == 1 and stats.no_return_rays_carved == 1
    assert stats.points_integrated == 2 and stats.points_cut_at_max_range == 1
    assert stats.points_skipped_nonfinite == 5  # the NaN pixels
    axis = np.array(occupancy.observed[:, 5, 5])
    # The optical axis is free from the camera cell up to max range (x = 0.95), exclusive of that cell.
    assert axis[:9].all() and not axis[10:].any()
    assert np.all(occupancy.log_odds[:9, 5, 5] == MISS)
    # Pixel (row 2, column 2) looks down-left in C, i.e. towards -y, -z in W; its end cell is hit.
    end = back_project(np.where(np.arange(9).reshape(3, 3) == 8, depth, np.nan), intrinsics, X_WC)[0]
    assert occupancy.log_odds[tuple(grid.point_to_index(end)[0])] == HIT
    # Without carving, or without a max range, the no-return pixel does nothing and is counted as skipped.
    for kwargs in ({"max_range": 0.9, "no_return_is_free": False}, {"no_return_is_free": True}):
        other = OccupancyGrid(grid)
        other_stats = other.integrate_depth_image(depth, intrinsics, X_WC, **kwargs)
        assert other_stats.no_return_rays_carved == 0 and other_stats.points_skipped_nonfinite == 6
        assert not other.observed[12:, 5, 5].any()


def test_depth_image_accepts_float64_drake_shape_and_duck_intrinsics():
    class CameraInfoLike:  # pydrake's CameraInfo has methods, and center_x / center_y
        def width(self):
            return 4

        def height(self):
            return 2

        def fx(self):
            return 5.0

        def fy(self):
            return 5.0

        def center_x(self):
            return 1.5

        def center_y(self):
            return 0.5

    grid = VoxelGrid((20, 20, 20), 0.05)
    depth = np.full((2, 4, 1), 0.4)  # ImageDepth32F.data layout, here float64
    first, second = OccupancyGrid(grid), OccupancyGrid(grid)
    first.integrate_depth_image(depth, CameraInfoLike(), camera_along_x())
    second.integrate_depth_image(
        depth[:, :, 0].astype(np.float32), PinholeIntrinsics(4, 2, 5.0, 5.0, 1.5, 0.5), camera_along_x()
    )
    assert first.observed.any()
    np.testing.assert_array_equal(first.log_odds, second.log_odds)
    assert PinholeIntrinsics.from_any(CameraInfoLike()) == PinholeIntrinsics(4, 2, 5.0, 5.0, 1.5, 0.5)


def test_drake_camera_info_is_accepted_as_intrinsics():
    sensors = pytest.importorskip("pydrake.systems.sensors")
    info = sensors.CameraInfo(width=8, height=6, fov_y=0.9)
    intrinsics = PinholeIntrinsics.from_any(info)
    assert (intrinsics.width, intrinsics.height) == (8, 6)
    assert (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy) == (
        info.focal_x(),
        info.focal_y(),
        info.center_x(),
        info.center_y(),
    )
    occupancy = OccupancyGrid(VoxelGrid((20, 20, 20), 0.05))
    assert occupancy.integrate_depth_image(np.full((6, 8), 0.5), info, camera_along_x()).cells_hit > 0


# -- bad input -------------------------------------------------------------------------------------


@pytest.fixture
def seen_world():
    occupancy = line_world()
    occupancy.integrate_points(along(0.55), SENSOR)
    return occupancy


def assert_unchanged(occupancy, call, match):
    log_odds, observed = np.array(occupancy.log_odds), np.array(occupancy.observed)
    with pytest.raises(InvalidSensorDataError, match=match) as error:
        call()
    assert isinstance(error.value, ValueError)
    np.testing.assert_array_equal(occupancy.log_odds, log_odds)
    np.testing.assert_array_equal(occupancy.observed, observed)


@pytest.mark.parametrize(
    "points, match",
    [
        (np.zeros((4, 2)), r"shape \(N, 3\).*\(4, 2\)"),
        (np.zeros(3), r"shape \(N, 3\).*\(3,\)"),
        (np.zeros((2, 3, 1)), r"shape \(N, 3\)"),
        (np.zeros((2, 3), dtype=complex), "dtype complex128"),
        (np.array([["a", "b", "c"]]), "dtype <U1"),
        (np.zeros((2, 3), dtype=bool), "dtype bool"),
        (np.array([[0.1, 0.2, None]], dtype=object), "dtype object"),
    ],
)
def test_bad_points(seen_world, points, match):
    assert_unchanged(seen_world, lambda: seen_world.integrate_points(points, SENSOR), match)


@pytest.mark.parametrize(
    "origin, match",
    [
        ([0.0, np.nan, 0.0], "sensor_origin_W"),
        ([0.0, 0.0, np.inf], "sensor_origin_W"),
        ([0.0, 0.0], "sensor_origin_W"),
        ("here", "sensor_origin_W"),
    ],
)
def test_bad_sensor_origin(seen_world, origin, match):
    assert_unchanged(seen_world, lambda: seen_world.integrate_points(along(0.3), origin), match)


@pytest.mark.parametrize("max_range", [0.0, -1.0, np.nan, -np.inf, "1.0", True])
def test_bad_max_range(seen_world, max_range):
    assert_unchanged(
        seen_world, lambda: seen_world.integrate_points(along(0.3), SENSOR, max_range=max_range), "max_range"
    )
    intrinsics = PinholeIntrinsics(2, 2, 2.0, 2.0, 0.5, 0.5)
    assert_unchanged(
        seen_world,
        lambda: seen_world.integrate_depth_image(np.ones((2, 2)), intrinsics, camera_along_x(), max_range=max_range),
        "max_range",
    )


def bad_poses():
    nan_pose = camera_along_x()
    nan_pose[0, 3] = np.nan
    scaled = camera_along_x()
    scaled[:3, :3] *= 2.0
    mirrored = camera_along_x()
    mirrored[:3, 0] *= -1.0
    bottom = camera_along_x()
    bottom[3, 0] = 1.0
    return [
        (nan_pose, "finite"),
        (scaled, "rigid"),
        (mirrored, "rigid"),
        (bottom, "rigid"),
        (np.eye(3), r"4x4.*\(3, 3\)"),
    ]


@pytest.mark.parametrize("pose, match", bad_poses())
def test_bad_camera_pose(seen_world, pose, match):
    intrinsics = PinholeIntrinsics(2, 2, 2.0, 2.0, 0.5, 0.5)
    assert_unchanged(
        seen_world,
        lambda: seen_world.integrate_depth_image(np.ones((2, 2)), intrinsics, pose),
        f"X_WC.*{match}|{match}",
    )


@pytest.mark.parametrize(
    "depth, match",
    [
        (np.ones((3, 2)), r"\(3, 2\) disagrees with the intrinsics' \(height, width\) = \(2, 3\)"),
        (np.ones(6), r"shape \(height, width\)"),
        (np.ones((2, 3), dtype=np.int32), "float32 or float64.*int32"),
        (np.array([[1.0, -0.5, 1.0], [1.0, 1.0, 1.0]]), r"negative value -0.5 at pixel \(row 0, column 1\)"),
        (np.array([[1.0, 1.0, 1.0], [1.0, 1.0, -np.inf]]), "negative value -inf"),
    ],
)
def test_bad_depth_image(seen_world, depth, match):
    intrinsics = PinholeIntrinsics(3, 2, 2.0, 2.0, 1.0, 0.5)
    assert_unchanged(seen_world, lambda: seen_world.integrate_depth_image(depth, intrinsics, camera_along_x()), match)


def test_bad_no_return_flag(seen_world):
    intrinsics = PinholeIntrinsics(3, 2, 2.0, 2.0, 1.0, 0.5)
    assert_unchanged(
        seen_world,
        lambda: seen_world.integrate_depth_image(
            np.ones((2, 3)), intrinsics, camera_along_x(), max_range=1.0, no_return_is_free="yes"
        ),
        "no_return_is_free",
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"width": 0}, "width must be a positive integer"),
        ({"height": 2.5}, "height must be a positive integer"),
        ({"fx": -1.0}, "fx must be positive"),
        ({"fy": np.nan}, "fy must be positive"),
        ({"cx": np.inf}, "cx must be finite"),
    ],
)
def test_bad_intrinsics(kwargs, match):
    values = {"width": 3, "height": 2, "fx": 2.0, "fy": 2.0, "cx": 1.0, "cy": 0.5, **kwargs}
    with pytest.raises(InvalidSensorDataError, match=match):
        PinholeIntrinsics(**values)


def test_intrinsics_object_without_attributes(seen_world):
    assert_unchanged(
        seen_world, lambda: seen_world.integrate_depth_image(np.ones((2, 2)), object(), camera_along_x()), "no 'width'"
    )
