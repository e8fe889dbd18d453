"""Posterior.sample_worlds: joint worlds from the fused model, calibrated against collision_probability."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import (
    DensePoseBelief,
    InvalidParameterError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    collision_probability,
    fuse,
)
from drake_belief.dense import valid_anchors


def posteriors():
    """Fused posteriors with one object, two touching objects (exact joint) and two objects fused by sampling."""
    grid = VoxelGrid((12, 1, 1), 0.1)
    occupancy = OccupancyGrid(grid, prior=0.3)
    occupancy.set_log_odds(np.linspace(-1.5, 1.0, 12).reshape(grid.shape))
    one = [ObjectBelief([[1, 2], [2, 3], [5, 6, 7]], [0.5, 0.3, 0.2], name="a")]
    two = [
        ObjectBelief([[1, 2], [2, 3], [0]], [0.5, 0.3, 0.2], name="a"),
        ObjectBelief([[3], [4, 5], [2], [9, 10]], [0.3, 0.3, 0.2, 0.2], name="b"),
    ]
    yield fuse(one, occupancy)
    yield fuse(two, occupancy)
    yield fuse(two, occupancy, max_joint_hypotheses=1, num_joint_samples=400, rng=5)


MOTIONS = [[0], [2], [3, 4], [1, 5, 9], [6, 7, 8], list(range(12)), [10, 11]]


@pytest.mark.parametrize("index", [0, 1, 2])
def test_fraction_of_worlds_meeting_a_motion_matches_collision_probability(index):
    posterior = list(posteriors())[index]
    assert bool(posterior.sampled_groups) == (index == 2)
    n = 20000
    occupied, hypotheses = posterior.sample_worlds(n, seed=index)
    assert occupied.shape == (n, posterior.grid.num_cells) and occupied.dtype == np.bool_
    assert hypotheses.shape == (n, len(posterior.objects))
    for cells in MOTIONS:
        exact = collision_probability(posterior, np.array(cells))
        fraction = occupied[:, cells].any(axis=1).mean()
        standard_error = np.sqrt(max(exact * (1.0 - exact), 1e-12) / n)
        assert abs(fraction - exact) <= 3.0 * standard_error + 1e-12, (cells, fraction, exact)


def test_a_dense_object_and_an_explicit_one_are_calibrated():
    """A dense pose belief (every anchor, two orientations) touching an explicit object."""
    grid = VoxelGrid((6, 4, 1), 0.1)
    occupancy = OccupancyGrid(grid, prior=0.3)
    occupancy.set_log_odds(np.linspace(-1.5, 1.0, grid.num_cells).reshape(grid.shape))
    templates = np.zeros((2, 2, 2, 1), dtype=bool)
    templates[0, :, 0, 0] = True  # along x
    templates[1, 0, :, 0] = True  # along y
    prior = valid_anchors(templates, grid.shape) * np.linspace(0.5, 1.5, 2 * grid.num_cells).reshape(2, *grid.shape)
    dense = DensePoseBelief(templates, prior, name="dense")
    explicit = ObjectBelief([[0, 1], [9], [17, 18]], [0.4, 0.4, 0.2], name="b")
    posterior = fuse([dense, explicit], occupancy)
    assert posterior.is_dense(0)
    n = 20000
    occupied, hypotheses = posterior.sample_worlds(n, seed=7)
    for cells in ([0], [5, 6], [9, 13], list(range(0, 24, 5)), [20, 21, 22, 23]):
        exact = collision_probability(posterior, np.array(cells))
        fraction = occupied[:, cells].any(axis=1).mean()
        assert abs(fraction - exact) <= 3.0 * np.sqrt(max(exact * (1.0 - exact), 1e-12) / n) + 1e-12, (cells, exact)


def test_hypotheses_follow_the_group_joint_and_occupy_their_footprints():
    posterior = list(posteriors())[1]
    occupied, hypotheses = posterior.sample_worlds(20000, seed=1)
    joint = posterior.joint(0, 1)
    counts = np.zeros_like(joint)
    np.add.at(counts, (hypotheses[:, 0], hypotheses[:, 1]), 1.0)
    counts /= counts.sum()
    assert np.all(counts[joint == 0.0] == 0.0)  # footprints sharing a cell never drawn together
    np.testing.assert_allclose(counts, joint, atol=3.0 * np.sqrt(0.25 / 20000))
    for i in range(2):
        belief = posterior.objects[i].belief
        for w in range(50):
            h = hypotheses[w, i]
            assert occupied[
                w, belief.footprint_indices[belief.footprint_offsets[h] : belief.footprint_offsets[h + 1]]
            ].all()


def test_same_seed_same_worlds_and_bad_counts_are_refused():
    posterior = list(posteriors())[0]
    first, second = posterior.sample_worlds(10, seed=3), posterior.sample_worlds(10, seed=3)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    assert posterior.sample_worlds(0, seed=0)[0].shape == (0, posterior.grid.num_cells)
    for bad in (-1, 2.5, True, "3"):
        with pytest.raises(InvalidParameterError, match="n must be"):
            posterior.sample_worlds(bad, seed=0)
