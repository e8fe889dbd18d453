"""Footprint helpers against a slow reference that tests every cell centre of the grid."""

import numpy as np
import pytest

from drake_belief import (
    InvalidGridError,
    VoxelGrid,
    box_footprint,
    boxes_footprint,
    cylinder_footprint,
    pose_from_xyz_yaw,
    segment_footprint,
    sphere_footprint,
    union_footprint,
)


def random_pose(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = rng.uniform(-0.3, 0.3, size=3)
    return pose


def all_centres_in_body(grid, X_WB):
    centres = grid.cell_centers().reshape(-1, 3)
    return (centres - X_WB[:3, 3]) @ X_WB[:3, :3]


@pytest.mark.parametrize("seed", range(8))
def test_shapes_match_reference_on_every_cell(seed):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((17, 15, 13), 0.05, origin=(-0.4, -0.37, -0.33))
    pose = random_pose(rng)
    body = all_centres_in_body(grid, pose)
    size = rng.uniform(0.05, 0.5, size=3)
    expected = np.flatnonzero(np.all(np.abs(body) <= size / 2 + 1e-9, axis=1))
    np.testing.assert_array_equal(box_footprint(grid, size, pose), expected)
    radius, length = rng.uniform(0.05, 0.3), rng.uniform(0.05, 0.6)
    expected = np.flatnonzero(
        (np.hypot(body[:, 0], body[:, 1]) <= radius + 1e-9) & (np.abs(body[:, 2]) <= length / 2 + 1e-9)
    )
    np.testing.assert_array_equal(cylinder_footprint(grid, radius, length, pose), expected)
    centres = grid.cell_centers().reshape(-1, 3)
    expected = np.flatnonzero(np.linalg.norm(centres - pose[:3, 3], axis=1) <= radius + 1e-9)
    np.testing.assert_array_equal(sphere_footprint(grid, radius, pose[:3, 3]), expected)


def test_axis_aligned_box_and_grid_border():
    grid = VoxelGrid((10, 10, 10), 0.1)
    assert box_footprint(grid, [0.2, 0.2, 0.2], pose_from_xyz_yaw(0.5, 0.5, 0.5, 0.0)).size == 8
    # Half of the box hangs outside the grid: those cells are dropped.
    assert box_footprint(grid, [0.2, 0.2, 0.2], pose_from_xyz_yaw(0.0, 0.5, 0.5, 0.0)).size == 4
    assert box_footprint(grid, [0.2, 0.2, 0.2], pose_from_xyz_yaw(-1.0, 0.5, 0.5, 0.0)).size == 0


def test_segments_and_unions():
    grid = VoxelGrid((10, 1, 1), 1.0)
    np.testing.assert_array_equal(segment_footprint(grid, 4, 3), [4, 5, 6])
    np.testing.assert_array_equal(segment_footprint(grid, 8, 3), [8, 9])
    assert segment_footprint(grid, 3, 0).size == 0
    np.testing.assert_array_equal(union_footprint([4, 5], [5, 6], []), [4, 5, 6])
    with pytest.raises(InvalidGridError, match=r"\(10, 2, 1\)"):
        segment_footprint(VoxelGrid((10, 2, 1), 1.0), 0, 2)


def test_compound_object_of_boxes():
    grid = VoxelGrid((20, 10, 10), 0.05, origin=(-0.5, -0.25, -0.25))
    X_WO = pose_from_xyz_yaw(0.0, 0.0, 0.0, np.pi / 2)
    car = np.array([0.2, 0.1, 0.1])
    second = np.eye(4)
    second[0, 3] = -0.25
    both = boxes_footprint(grid, [car, car], [np.eye(4), second], X_WO)
    np.testing.assert_array_equal(
        both, union_footprint(box_footprint(grid, car, X_WO), box_footprint(grid, car, X_WO @ second))
    )
    with pytest.raises(ValueError, match="2 box sizes for 1"):
        boxes_footprint(grid, [car, car], [np.eye(4)], X_WO)


@pytest.mark.parametrize(
    "call, text",
    [
        (lambda g: box_footprint(g, [0.1, -0.1, 0.1]), "box size"),
        (lambda g: box_footprint(g, [0.1, 0.1, 0.1], np.eye(3)), "4x4"),
        (lambda g: sphere_footprint(g, 0.1, [0, np.nan, 0]), "center"),
        (lambda g: cylinder_footprint(g, 0.0, 0.1), "radius"),
    ],
)
def test_bad_shapes_are_rejected(call, text):
    with pytest.raises(ValueError, match=text):
        call(VoxelGrid((4, 4, 4), 0.1))


def test_huge_shapes_cover_the_whole_grid():
    grid = VoxelGrid((4, 4, 4), 0.1)
    assert sphere_footprint(grid, 1e19, [0.2, 0.2, 0.2]).size == 64
    assert box_footprint(grid, [1e19] * 3).size == 64


def test_cells_within_the_boundary_tolerance_are_found():
    grid = VoxelGrid((10, 1, 1), 0.1)
    pose = np.eye(4)
    pose[:3, 3] = [0.1 - 5e-10, 0.05, 0.05]  # the box's face 5e-10 m short of cell 1's centre
    body = all_centres_in_body(grid, pose)
    expected = np.flatnonzero(np.all(np.abs(body) <= 0.05 + 1e-9, axis=1))
    np.testing.assert_array_equal(expected, [0, 1])
    np.testing.assert_array_equal(box_footprint(grid, [0.1, 0.1, 0.1], pose), expected)
