"""boxes_footprints (a batch of poses at once) against boxes_footprint, pose by pose."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import VoxelGrid, footprints
from drake_belief.errors import InvalidGeometryError
from drake_belief.footprints import boxes_footprint, boxes_footprints
from drake_belief.poses import pose_from_xyz_yaw


def random_pose(rng, lower, upper):
    """A random rigid transform: a uniform position and a random rotation (QR of a Gaussian matrix)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    X = np.eye(4)
    X[:3, :3] = q
    X[:3, 3] = rng.uniform(lower, upper)
    return X


def assert_same_as_one_by_one(grid, sizes, X_OBs, X_WOs):
    indices, offsets = boxes_footprints(grid, sizes, X_OBs, X_WOs)
    assert indices.dtype == np.int64 and offsets.dtype == np.int64
    assert offsets.shape == (len(X_WOs) + 1,) and offsets[0] == 0 and offsets[-1] == indices.shape[0]
    for n, X_WO in enumerate(X_WOs):
        np.testing.assert_array_equal(indices[offsets[n] : offsets[n + 1]], boxes_footprint(grid, sizes, X_OBs, X_WO))
    return indices, offsets


@pytest.mark.parametrize("seed", range(4))
def test_random_poses_agree_with_boxes_footprint(seed):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((24, 20, 16), 0.02, (-0.2, -0.2, 0.0))
    sizes = [(0.086, 0.106, 0.085), (0.05, 0.03, 0.12)]
    X_OBs = [np.eye(4), pose_from_xyz_yaw(0.0, 0.09, 0.02, 0.3)]
    # Spread over and past the grid's edges, so some footprints are cut and some empty.
    X_WOs = np.array([random_pose(rng, [-0.3, -0.3, -0.1], [0.4, 0.3, 0.4]) for _ in range(40)])
    indices, offsets = assert_same_as_one_by_one(grid, sizes, X_OBs, X_WOs)
    assert indices.size > 0 and np.any(np.diff(offsets) == 0)


def test_poses_in_several_chunks_agree(monkeypatch):
    monkeypatch.setattr(footprints, "_BATCH_CELLS", 2000)  # a few poses per chunk
    rng = np.random.default_rng(11)
    grid = VoxelGrid((30, 30, 25), 0.02)
    X_WOs = np.array([random_pose(rng, [0.05, 0.05, 0.05], [0.55, 0.55, 0.45]) for _ in range(12)])
    assert_same_as_one_by_one(grid, [(0.04, 0.05, 0.03), (0.02, 0.02, 0.06)], [np.eye(4), np.eye(4)], X_WOs)


def test_sampled_yaw_poses_with_overlapping_boxes_agree():
    rng = np.random.default_rng(7)
    grid = VoxelGrid((20, 30, 14), 0.02, (0.3, -0.3, 0.022))
    sizes = [(0.086, 0.106, 0.085), (0.086, 0.106, 0.085), (0.05, 0.05, 0.05)]
    X_OBs = [np.eye(4), pose_from_xyz_yaw(0.0, 0.126, 0.0, 0.0), pose_from_xyz_yaw(0.0, 0.05, 0.0, 0.0)]
    samples = rng.normal([0.5, -0.07, 0.0425, 0.0], [0.03, 0.03, 0.005, 0.1], size=(64, 4))
    X_WOs = np.array([pose_from_xyz_yaw(*sample) for sample in samples])
    assert_same_as_one_by_one(grid, sizes, X_OBs, X_WOs)
    # Axis-aligned poses exactly on cell boundaries (the tolerance decides).
    X_WOs = np.array([pose_from_xyz_yaw(0.3 + 0.01 * k, -0.3 + 0.02 * k, 0.022 + 0.043, 0.0) for k in range(10)])
    assert_same_as_one_by_one(grid, sizes, X_OBs, X_WOs)


def test_no_poses_and_no_overlap_with_the_grid():
    grid = VoxelGrid((5, 5, 5), 0.1)
    indices, offsets = boxes_footprints(grid, [(0.1, 0.1, 0.1)], [np.eye(4)], np.zeros((0, 4, 4)))
    assert indices.shape == (0,) and offsets.tolist() == [0]
    far = np.array([pose_from_xyz_yaw(5.0, 5.0, 5.0, 0.0)] * 3)
    indices, offsets = boxes_footprints(grid, [(0.1, 0.1, 0.1)], [np.eye(4)], far)
    assert indices.shape == (0,) and offsets.tolist() == [0, 0, 0, 0]
    # Two boxes whose candidate ranges meet the grid but whose cells' centres they do not hold.
    thin = [(0.01, 0.01, 0.01), (0.01, 0.01, 0.01)]
    between = np.array([pose_from_xyz_yaw(0.1, 0.1, 0.1, 0.0)] * 2)
    indices, offsets = assert_same_as_one_by_one(grid, thin, [np.eye(4), np.eye(4)], between)
    assert indices.shape == (0,) and offsets.tolist() == [0, 0, 0]


def test_bad_arguments():
    grid = VoxelGrid((5, 5, 5), 0.1)
    with pytest.raises(InvalidGeometryError, match="X_WOs"):
        boxes_footprints(grid, [(0.1, 0.1, 0.1)], [np.eye(4)], np.eye(4))
    sheared = np.array([np.eye(4), np.eye(4)])
    sheared[1, 0, 1] = 0.5
    with pytest.raises(InvalidGeometryError, match=r"X_WOs\[1\] must be a rigid transform"):
        boxes_footprints(grid, [(0.1, 0.1, 0.1)], [np.eye(4)], sheared)
    with pytest.raises(ValueError, match="box sizes"):
        boxes_footprints(grid, [(0.1, 0.1, 0.1)], [], np.eye(4)[None])
    with pytest.raises(InvalidGeometryError, match="box size"):
        boxes_footprints(grid, [(0.1, -0.1, 0.1)], [np.eye(4)], np.eye(4)[None])
