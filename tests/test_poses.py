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
