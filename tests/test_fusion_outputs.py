"""fuse as the one producer of what the systems publish: robot cells, the filter-only fallback,
per-type cell maps, and its fast paths checked against slow references."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief._log_odds import cell_log_ratios
from drake_belief.belief import ObjectBelief as BeliefClass
from drake_belief.errors import InconsistentEvidenceError, InvalidParameterError
from drake_belief.fusion import hypothesis_log_scores

GRID = VoxelGrid((6, 5, 4), 0.1)


def random_world(seed, hypotheses=30, types=3):
    rng = np.random.default_rng(seed)
    occupancy = OccupancyGrid(GRID, prior=0.3)
    probabilities = rng.uniform(0.05, 0.95, GRID.shape)
    observed = rng.random(GRID.shape) < 0.6
    occupancy.set_probabilities(np.where(observed, probabilities, 0.3), observed)
    occupancy.mark_swept(rng.random(GRID.shape) < 0.05)
    footprints = [rng.choice(GRID.num_cells, size=rng.integers(0, 12), replace=False) for _ in range(hypotheses)]
    belief = ObjectBelief(footprints, rng.random(hypotheses) + 0.01, name="o", types=rng.integers(0, types, hypotheses))
    return occupancy, belief


@pytest.mark.parametrize("seed", range(5))
def test_each_cell_scored_once_equals_the_per_entry_sum(seed):
    occupancy, belief = random_world(seed)
    ratios = cell_log_ratios(occupancy, belief.footprint_indices)
    expected = np.array(
        [
            ratios[belief.footprint_offsets[h] : belief.footprint_offsets[h + 1]].sum()
            for h in range(belief.num_hypotheses)
        ]
    )
    np.testing.assert_allclose(hypothesis_log_scores(belief, occupancy), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_every_cell_ratios_are_the_per_cell_ratios(seed):
    """The grid-wide log ratios (dense fusion's input) are the per-cell ones (explicit fusion's), bit for bit."""
    occupancy, _ = random_world(seed)
    every = cell_log_ratios(occupancy)
    assert every.shape == GRID.shape
    cells = np.arange(GRID.num_cells)
    assert np.array_equal(every.reshape(-1), cell_log_ratios(occupancy, cells))
    assert np.all(every[~occupancy.observed & ~occupancy.swept] == 0.0)


def test_certain_cells_give_minus_infinity_and_untouched_cells_exactly_zero():
    occupancy = OccupancyGrid(GRID, prior=0.3)
    free = np.zeros(GRID.shape)
    occupancy.set_probabilities(
        np.where(np.arange(GRID.num_cells).reshape(GRID.shape) == 0, free, 0.3),
        np.arange(GRID.num_cells).reshape(GRID.shape) == 0,
    )
    scores = hypothesis_log_scores(ObjectBelief([[0, 1], [5, 6], []], [1, 1, 1]), occupancy)
    assert scores[0] == -np.inf and scores[1] == 0.0 and scores[2] == 0.0


@pytest.mark.parametrize("seed", range(3))
def test_type_overlap_is_the_sum_over_each_types_hypotheses(seed):
    occupancy, belief = random_world(seed)
    posterior = fuse([belief], occupancy)
    p = posterior.objects[0].probabilities
    expected = np.zeros((4, GRID.num_cells))  # one padding type
    for h in range(belief.num_hypotheses):
        expected[belief.types[h], belief.footprint(h)] += p[h]
    by_type = posterior.type_overlap(0, 4)
    np.testing.assert_allclose(by_type.reshape(4, -1), np.minimum(expected, 1.0), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        posterior.overlap(0).reshape(-1), np.minimum(expected.sum(axis=0), 1.0), rtol=1e-12, atol=1e-15
    )
    s = posterior.object_cell_probability()
    np.testing.assert_array_equal(posterior.occupancy, s + occupancy.fusion_probabilities() * (1.0 - s))
    with pytest.raises(InvalidParameterError, match="num_types"):
        posterior.type_overlap(0, 1)


def test_robot_cells_count_as_swept_for_the_objects_and_stay_the_robots():
    occupancy, belief = random_world(11)
    robot = np.zeros(GRID.shape, dtype=bool)
    robot[:2] = True
    posterior = fuse([belief], occupancy, robot_cells=robot)
    swept = occupancy.copy()
    swept.mark_swept(robot)
    reference = fuse([belief], swept)
    np.testing.assert_array_equal(posterior.objects[0].probabilities, reference.objects[0].probabilities)
    np.testing.assert_array_equal(posterior.robot_cells, robot)
    np.testing.assert_array_equal(posterior.grid_probabilities(), occupancy.fusion_probabilities())  # the grid's own
    np.testing.assert_array_equal(posterior.evidence_probabilities(), swept.fusion_probabilities())
    np.testing.assert_array_equal(posterior.occupancy, reference.occupancy)
    np.testing.assert_array_equal(posterior.swept, occupancy.swept)  # what the robot swept, not where it is
    assert not fuse([belief], occupancy).robot_cells.any()
    with pytest.raises(InvalidParameterError, match="robot_cells"):
        fuse([belief], occupancy, robot_cells=np.zeros(3, dtype=bool))


def test_inconsistent_evidence_raises_or_falls_back_to_the_filter():
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.set_probabilities(np.zeros(GRID.shape))
    belief = ObjectBelief([[0, 1], [2]], [0.25, 0.75], name="mug")
    other = ObjectBelief([[]], [1.0], name="elsewhere")
    with pytest.raises(InconsistentEvidenceError, match="mug"):
        fuse([belief, other], occupancy)
    posterior = fuse([belief, other], occupancy, on_inconsistent="filter")
    assert not posterior.consistent and "mug" in posterior.message
    np.testing.assert_array_equal(posterior.objects[0].probabilities, [0.25, 0.75])
    assert posterior.groups == [(0,), (1,)]
    expected = np.zeros(GRID.num_cells)
    expected[[0, 1]], expected[2] = 0.25, 0.75
    np.testing.assert_allclose(posterior.overlap(0).reshape(-1), expected)
    assert fuse([other], occupancy).consistent
    with pytest.raises(InvalidParameterError, match="on_inconsistent"):
        fuse([belief], occupancy, on_inconsistent="ignore")


def test_a_lone_object_needs_no_cell_union(monkeypatch):
    occupancy, belief = random_world(2)

    def forbidden(self):
        raise AssertionError("cells() called for a lone object")

    monkeypatch.setattr(BeliefClass, "cells", forbidden)
    fuse([belief], occupancy)
