"""``fuse(..., robot_cells=...)`` folds the robot's cells in where footprints reach them: everything it returns
equals, bit for bit, the fusion of the same grid with those cells marked swept (the whole-grid form)."""

from __future__ import annotations

import numpy as np
import pytest
from test_fusion_sparse_maps import scene

from drake_belief import fuse


def same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


# (A contact set couples the objects it may meet into one enumerated group: only few objects with one.)
CASES = [(1, (16, 12, 9), False), (2, (16, 12, 9), False), (5, (7, 6, 5), False), (3, (9, 8, 6), False)]
CASES += [(1, (16, 12, 9), True), (2, (16, 12, 9), True)]


@pytest.mark.parametrize("objects, shape, contact", CASES)
@pytest.mark.parametrize("seed", range(3))
def test_robot_cells_folded_in_equal_the_grid_with_them_marked_swept(seed, objects, shape, contact):
    occupancy, beliefs, robot = scene(seed, objects, shape)
    marked = occupancy.copy()
    marked.mark_swept(robot)
    # A contact set (the evidence grid built whole) at cells the first object's hypotheses cover.
    sets = [np.unique(beliefs[0].footprint_indices)[:3]] if contact else None
    for cells in (robot, np.flatnonzero(robot)):
        ours = fuse(beliefs, occupancy, robot_cells=cells, contact_sets=sets, on_inconsistent="filter", rng=5)
        reference = fuse(beliefs, marked, contact_sets=sets, on_inconsistent="filter", rng=5)
        assert ours.consistent == reference.consistent and ours.groups == reference.groups
        for a, b in zip(ours.objects, reference.objects):
            assert same(a.probabilities, b.probabilities) and same(a.log_scores, b.log_scores)
        for members in ours.groups:
            if members not in ours.sampled_groups and ours.consistent:
                assert same(ours.group_array(members), reference.group_array(members))
        assert same(ours.robot_cells, robot)
        assert same(ours.evidence_probabilities(), reference.evidence_probabilities())
        assert same(ours.occupancy, reference.occupancy)
        for x, y in zip(ours.occupancy_near_objects(), reference.occupancy_near_objects()):
            assert same(x, y)
        for x, y in zip(ours.sample_worlds(4, seed=1), reference.sample_worlds(4, seed=1)):
            assert same(x, y)
        grid = ours.evidence_grid()
        assert same(grid.swept, marked.swept) and same(grid.log_odds, marked.log_odds)
        assert same(ours.grid_probabilities(), occupancy.fusion_probabilities())


def test_near_objects_read_before_the_dense_maps_or_after_agree():
    occupancy, beliefs, robot = scene(11, 2)
    first = fuse(beliefs, occupancy, robot_cells=robot)
    near = first.occupancy_near_objects()
    second = fuse(beliefs, occupancy, robot_cells=robot)
    second.evidence_grid()  # the evidence grid built first: the near-object values read from it
    for x, y in zip(near, second.occupancy_near_objects()):
        assert same(x, y)
