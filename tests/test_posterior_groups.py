"""The Posterior's public view of its groups: what planning reads (exact, sampled and lone groups)."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import GroupDistribution, ObjectBelief, OccupancyGrid, VoxelGrid, fuse, segment_footprint
from drake_belief.errors import InvalidParameterError


def three_objects():
    """Objects 0 and 1 may share cells 2 and 3; object 2 lies apart (cells 8, 9)."""
    grid = VoxelGrid((10, 1, 1), 0.1)
    occupancy = OccupancyGrid(grid, prior=0.3)
    occupancy.set_log_odds(np.linspace(-1.0, 1.0, 10).reshape(grid.shape))
    beliefs = [
        ObjectBelief([[1, 2], [2, 3], [0]], [0.5, 0.3, 0.2], name="a"),
        ObjectBelief([[3], [4, 5], [2]], [0.4, 0.4, 0.2], name="b"),
        ObjectBelief([[8], [9]], [0.6, 0.4], name="c"),
    ]
    return grid, occupancy, beliefs


def test_exact_and_lone_groups():
    _, occupancy, beliefs = three_objects()
    posterior = fuse(beliefs, occupancy)
    distributions = posterior.group_distributions()
    assert [d.members for d in distributions] == posterior.groups == [(0, 1), (2,)]
    pair, lone = distributions
    assert isinstance(pair, GroupDistribution) and pair.samples is None and pair.probabilities is None
    np.testing.assert_allclose(pair.joint, posterior.joint(0, 1), rtol=1e-12)
    assert pair.joint[1, 0] == 0.0 and pair.joint[0, 2] == 0.0  # footprints sharing a cell
    assert lone.joint is None and lone.samples is None
    np.testing.assert_array_equal(lone.probabilities, posterior.hypothesis_probabilities(2))
    assert not any(posterior.is_dense(i) for i in range(3))


def test_sampled_group_has_normalised_weights():
    _, occupancy, beliefs = three_objects()
    posterior = fuse(beliefs, occupancy, max_joint_hypotheses=1, num_joint_samples=500, rng=3)
    (sampled,) = [d for d in posterior.group_distributions() if d.samples is not None]
    assert sampled.members == (0, 1) and sampled.joint is None
    assert sampled.samples.shape == (sampled.weights.shape[0], 2)
    assert sampled.weights.sum() == pytest.approx(1.0)


def test_evidence_grid_is_a_copy_with_the_robot_swept():
    grid, occupancy, beliefs = three_objects()
    robot = np.zeros(grid.shape, dtype=bool)
    robot[0, 0, 0] = True
    posterior = fuse(beliefs, occupancy, robot_cells=robot)
    evidence = posterior.evidence_grid()
    np.testing.assert_array_equal(evidence.fusion_probabilities(), posterior.evidence_probabilities())
    assert evidence.swept[0, 0, 0] and not occupancy.swept[0, 0, 0]
    evidence.mark_swept(np.ones(grid.shape, dtype=bool))  # changing the copy leaves the posterior as it was
    assert not posterior.evidence_grid().swept[5, 0, 0]


def test_type_cell_sums_are_the_unclipped_type_overlap():
    grid, occupancy, beliefs = three_objects()
    posterior = fuse(beliefs, occupancy)
    for i in range(3):
        sums = posterior.type_cell_sums(i)
        np.testing.assert_allclose(
            np.minimum(sums, 1.0).reshape(posterior.type_overlap(i).shape), posterior.type_overlap(i)
        )
    with pytest.raises(InvalidParameterError, match="out of range"):
        posterior.type_cell_sums(3)
    with pytest.raises(InvalidParameterError, match="out of range"):
        posterior.is_dense(-1)


def test_type_probabilities_sum_by_type_index_not_by_position():
    """Types with unequal hypothesis counts (a resampled set merges duplicates): sums follow belief.types."""
    grid = VoxelGrid((10, 1, 1), 1.0, (0.0, 0.0, 0.0))
    footprints = [segment_footprint(grid, start, 2) for start in (0, 2, 4, 6, 8)]
    belief = ObjectBelief(footprints, [1.0, 1.0, 1.0, 1.0, 1.0], types=[0, 0, 0, 1, 1], name="o")
    posterior = fuse([belief], OccupancyGrid(grid, prior=0.3))
    p = posterior.objects[0].probabilities
    np.testing.assert_allclose(posterior.objects[0].type_probabilities(), [p[:3].sum(), p[3:].sum()], rtol=1e-12)
    np.testing.assert_allclose(posterior.objects[0].type_probabilities(3), [p[:3].sum(), p[3:].sum(), 0.0])
    with pytest.raises(InvalidParameterError, match="num_types must be an integer of at least 2"):
        posterior.objects[0].type_probabilities(1)
