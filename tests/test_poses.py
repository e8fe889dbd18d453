"""drake_belief.poses: xyz-yaw <-> 4x4, wrapped angles, circular means (fast forms against slow references)."""

from __future__ import annotations

import math

import numpy as np

from drake_belief.poses import (
    circular_mean_pose,
    matrix_to_pose,
    mean_poses,
    pose_from_xyz_yaw,
    pose_to_matrix,
    type_mean_poses,
    type_sums,
    wrap_angle,
)


def test_pose_matrix_round_trip_and_batch_equals_one_by_one():
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-1, 1, (20, 3)), rng.uniform(-math.pi, math.pi, 20)])
    batch = pose_to_matrix(poses)
    for n in range(20):
        np.testing.assert_array_equal(batch[n], pose_from_xyz_yaw(*poses[n]))
        np.testing.assert_allclose(matrix_to_pose(batch[n]), poses[n], atol=1e-12)


def test_wrap_angle_range():
    np.testing.assert_allclose(
        wrap_angle([math.pi, -math.pi, 3 * math.pi + 0.1, -0.1]), [-math.pi, -math.pi, -math.pi + 0.1, -0.1], atol=1e-12
    )


def test_circular_mean_across_the_cut():
    # Yaws pi - 0.1 and -pi + 0.1 average to pi (= -pi), not 0.
    mean = circular_mean_pose([[0, 0, 0, math.pi - 0.1], [2, 0, 0, -math.pi + 0.1]], [0.5, 0.5])
    np.testing.assert_allclose(mean[:3], [1, 0, 0])
    assert abs(abs(mean[3]) - math.pi) < 1e-12


def test_mean_poses_equal_one_circular_mean_per_type():
    rng = np.random.default_rng(4)
    poses = np.column_stack([rng.uniform(-1, 1, (60, 3)), rng.uniform(-math.pi, math.pi, 60)])
    types = rng.integers(0, 3, 60)
    weights = rng.random(60)
    weights[types == 1] = 0.0  # type 1: every sample ruled out -> its unweighted mean
    weights /= weights.sum()
    fallback = np.array([[9.0, 9, 9, 0.5]] * 4)  # type 3 has no samples
    overall, per_type = mean_poses(poses, types, weights, fallback)
    np.testing.assert_allclose(overall, circular_mean_pose(poses, weights), atol=1e-12)
    for t, w in ((0, weights), (2, weights), (1, np.ones(60))):
        mask = types == t
        np.testing.assert_allclose(per_type[t], circular_mean_pose(poses[mask], w[mask] / w[mask].sum()), atol=1e-12)
    np.testing.assert_array_equal(per_type[3], fallback[3])
    np.testing.assert_array_equal(type_mean_poses(poses, types, weights, fallback), per_type)


def test_type_sums_equal_bincount_to_the_bit():
    """The compiled per-type sums: numpy's bincount of each weighted quantity, the same numbers exactly."""
    rng = np.random.default_rng(8)
    for n, count in ((0, 2), (1, 1), (57, 3), (4000, 2)):
        poses = rng.normal(size=(n, 4)) * 10.0 ** rng.uniform(-3, 3, size=(n, 1))
        types = rng.integers(0, count, n)
        weights = rng.random(n) * (rng.random(n) < 0.7)
        sin, cos = np.sin(poses[:, 3]), np.cos(poses[:, 3])
        sums, samples = type_sums(types, weights, poses, sin, cos, count)
        quantities = (np.ones(n), poses[:, 0], poses[:, 1], poses[:, 2], sin, cos)
        expected = np.stack([np.bincount(types, weights=weights * v, minlength=count) for v in quantities])
        np.testing.assert_array_equal(sums, expected)
        np.testing.assert_array_equal(samples, np.bincount(types, minlength=count))


def test_mean_poses_of_samples_of_no_listed_type_fall_back():
    fallback = np.array([[1.0, 2.0, 3.0, 0.0], [3.0, 2.0, 1.0, 0.0]])
    overall, per_type = mean_poses(np.ones((3, 4)), [2, 5, -1], [0.2, 0.3, 0.5], fallback)
    np.testing.assert_array_equal(per_type, fallback)
    np.testing.assert_array_equal(overall, fallback.mean(axis=0))
