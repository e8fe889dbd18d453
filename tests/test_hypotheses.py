"""The Gaussian-to-hypotheses step (drake_belief.hypotheses) and its numba voxeliser."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import BoxPart, ObjectSpec, ObjectType, VoxelGrid
from drake_belief.errors import InvalidHypothesesError
from drake_belief.footprints import box_footprint, boxes_footprint
from drake_belief.hypotheses import sample_object, sample_objects, sample_poses, voxelise_boxes
from drake_belief.poses import pose_to_matrix

GRID = VoxelGrid((20, 15, 8), 0.02, (-0.1, 0.05, 0.0))


def assert_same_cells_as_box_footprint(grid, parts, X_WOs):
    indices, offsets = voxelise_boxes(grid, parts, X_WOs)
    assert offsets.shape == (X_WOs.shape[0] + 1,) and offsets[0] == 0 and offsets[-1] == indices.shape[0]
    for n, X_WO in enumerate(X_WOs):
        expected = boxes_footprint(grid, [p.size for p in parts], [p.X_OB for p in parts], X_WO)
        np.testing.assert_array_equal(indices[offsets[n] : offsets[n + 1]], expected, err_msg=f"pose {n}")


def test_random_yawed_boxes_match_box_footprint_cell_for_cell():
    rng = np.random.default_rng(7)
    lower, upper = GRID.origin, GRID.upper
    for _ in range(20):
        size = tuple(rng.uniform(0.01, 0.15, 3))
        count = 50
        # Centres inside and up to 0.1 m beyond the grid: many boxes are partly outside.
        xyz = rng.uniform(lower - 0.1, upper + 0.1, (count, 3))
        yaw = rng.uniform(-np.pi, np.pi, count)
        assert_same_cells_as_box_footprint(GRID, [BoxPart(size)], pose_to_matrix(np.column_stack([xyz, yaw])))


def test_boxes_on_cell_boundaries_match():
    # Faces through cell centres (size an even number of cells, centred on a cell centre) and
    # through cell faces (centred on a cell corner): the tolerance decides, the same way in both.
    r = GRID.resolution
    centre = GRID.cell_center([[5, 5, 3]])[0]
    poses = []
    for offset in (np.zeros(3), np.full(3, r / 2), np.array([r / 2, 0, 0])):
        for yaw in (0.0, np.pi / 2, -np.pi / 2, np.pi, np.pi / 4):
            poses.append([*(centre + offset), yaw])
    X_WOs = pose_to_matrix(np.array(poses))
    for size in ((2 * r, 2 * r, 2 * r), (r, r, r), (3 * r, 4 * r, 2 * r), (r / 2, r / 2, r / 2)):
        assert_same_cells_as_box_footprint(GRID, [BoxPart(size)], X_WOs)
        indices, _ = voxelise_boxes(GRID, [BoxPart(size)], X_WOs)
        assert indices.size > 0 or size[0] < r


def test_boxes_at_the_grid_corner_and_wholly_outside_match():
    X_WOs = pose_to_matrix(
        np.array(
            [
                [GRID.origin[0], GRID.origin[1], GRID.origin[2], 0.3],
                [GRID.upper[0], GRID.upper[1], GRID.upper[2], -1.0],
                [GRID.upper[0] + 1.0, 0.0, 0.0, 0.0],
            ]
        )
    )
    assert_same_cells_as_box_footprint(GRID, [BoxPart((0.1, 0.08, 0.06))], X_WOs)
    indices, offsets = voxelise_boxes(GRID, [BoxPart((0.1, 0.08, 0.06))], X_WOs)
    assert offsets[3] == offsets[2]  # wholly outside: empty footprint


def test_several_overlapping_boxes_are_one_sorted_duplicate_free_union():
    rng = np.random.default_rng(3)
    parts = [
        BoxPart((0.1, 0.06, 0.06)),
        BoxPart((0.1, 0.06, 0.06), pose_to_matrix([-0.06, 0.0, 0.0, 0.3])),
        BoxPart((0.03, 0.03, 0.08), pose_to_matrix([0.02, 0.01, 0.02, 1.0])),
    ]
    poses = np.column_stack([rng.uniform(GRID.origin, GRID.upper, (40, 3)), rng.uniform(-np.pi, np.pi, 40)])
    assert_same_cells_as_box_footprint(GRID, parts, pose_to_matrix(poses))


def test_a_single_box_is_box_footprint():
    X = pose_to_matrix([0.05, 0.2, 0.08, 0.7])
    indices, offsets = voxelise_boxes(GRID, [BoxPart((0.08, 0.05, 0.04))], X[None])
    np.testing.assert_array_equal(indices, box_footprint(GRID, (0.08, 0.05, 0.04), X))


def spec():
    one = ObjectType("one", (BoxPart((0.06, 0.04, 0.04)),))
    two = ObjectType(
        "two", (BoxPart((0.06, 0.04, 0.04)), BoxPart((0.06, 0.04, 0.04), pose_to_matrix([-0.07, 0, 0, 0])))
    )
    return ObjectSpec("train", (one, two), (0.5, 0.5))


def test_sample_object_weights_labels_types_and_shared_draws():
    means = np.array([[0.1, 0.2, 0.05, 0.0], [0.1, 0.2, 0.05, 0.0]])
    covariances = np.tile(np.diag([1e-4, 1e-4, 1e-6, 1e-2]), (2, 1, 1))
    sampled = sample_object(spec(), [0.25, 0.75], means, covariances, GRID, 10, np.random.default_rng(1))
    belief = sampled.belief
    assert belief.num_hypotheses == 20 and belief.name == "train"
    np.testing.assert_allclose(belief.probabilities, [0.025] * 10 + [0.075] * 10)
    assert belief.labels[:2] == ((0, 0), (0, 1)) and belief.labels[10] == (1, 0)
    np.testing.assert_array_equal(belief.types, [0] * 10 + [1] * 10)
    # Common random numbers: both types' samples are the same poses (equal Gaussians).
    np.testing.assert_array_equal(sampled.poses[:10], sampled.poses[10:])
    draws = np.random.default_rng(1).standard_normal((10, 4))
    np.testing.assert_allclose(sampled.poses[:10], sample_poses(means[0], covariances[0], 10, standard_normal=draws))
    np.testing.assert_allclose(belief.poses, pose_to_matrix(sampled.poses))
    for h in range(20):
        t = h // 10
        expected = boxes_footprint(
            GRID, [p.size for p in spec().types[t].parts], [p.X_OB for p in spec().types[t].parts], belief.poses[h]
        )
        np.testing.assert_array_equal(belief.footprint(h), expected)


def test_sample_poses_is_mean_plus_cholesky_factor_times_the_draws():
    covariance = np.array([[4.0, 2.0, 0, 0], [2.0, 5.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 9.0]])
    # Cholesky factor by hand: L = [[2, 0], [1, 2]] on (x, y), 1 on z, 3 on yaw.
    draws = np.array([[1.0, 1.0, 1.0, 1.0], [0.5, -1.0, 0.0, 2.0]])
    samples = sample_poses([1.0, 0.0, 0.0, 3.0], covariance, 2, standard_normal=draws)
    expected = np.array([[3.0, 3.0, 1.0, 6.0 - 2 * np.pi], [2.0, -1.5, 0.0, 9.0 - 2 * np.pi]])
    np.testing.assert_allclose(samples, expected, atol=1e-12)


def test_zero_probability_types_get_no_samples_and_bad_gaussians_are_named():
    means = np.zeros((2, 4)) + [0.1, 0.2, 0.05, 0.0]
    covariances = np.tile(np.eye(4) * 1e-4, (2, 1, 1))
    sampled = sample_objects([spec()], [[1.0, 0.0]], [means], [covariances], GRID, 5, 0)[0]
    assert sampled.belief.num_hypotheses == 5 and set(sampled.belief.types.tolist()) == {0}
    with pytest.raises(InvalidHypothesesError, match=r"type probabilities of object 'train'.*\[0.0, 0.0\]"):
        sample_objects([spec()], [[0.0, 0.0]], [means], [covariances], GRID, 5, 0)
    bad = covariances.copy()
    bad[1] = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(InvalidHypothesesError, match="covariance of type 'two' of object 'train'"):
        sample_objects([spec()], [[0.5, 0.5]], [means], [bad], GRID, 5, 0)
    with pytest.raises(InvalidHypothesesError, match="has 2 types"):
        sample_objects([spec()], [[0.5, 0.5]], [means[:1]], [covariances], GRID, 5, 0)
