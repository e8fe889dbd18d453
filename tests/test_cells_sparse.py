"""Sparse cell posteriors (drake_belief._cells, which Posterior.occupancy uses) against the dense formulas."""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief._cells import (
    grid_fusion_probabilities,
    occupancy_near_objects,
    sparse_object_cells,
    sparse_occupancy,
)


def dense_reference(posterior, occupancy):
    """s_j and P(m_j occupied) of every cell, as Posterior computed them before: per-object type sums, dense."""
    total = np.zeros(occupancy.grid.num_cells)
    for i in range(len(posterior.objects)):
        total += posterior.type_cell_sums(i).sum(axis=0)
    s = np.minimum(total, 1.0)
    p = occupancy.fusion_probabilities().reshape(-1)
    return s, (s + p * (1.0 - s)).reshape(occupancy.grid.shape)


def random_scene(seed, objects):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((14, 11, 9), 0.05)
    occupancy = OccupancyGrid(grid, prior=0.35, swept_occupancy=0.01)
    probabilities = rng.uniform(0.02, 0.98, grid.shape)
    probabilities[rng.random(grid.shape) < 0.3] = occupancy.effective_prior
    occupancy.set_probabilities(probabilities)
    occupancy.set_swept(rng.random(grid.shape) < 0.1)
    beliefs = []
    for i in range(objects):
        footprints = []
        for _ in range(int(rng.integers(2, 12))):
            if rng.random() < 0.1:
                footprints.append([])  # "not in this region"
                continue
            corner = rng.integers(0, [10, 8, 6]) if i == 0 else rng.integers([0, 0, 0], [12, 9, 7])
            extent = rng.integers(1, 4, size=3)
            ijk = np.stack(
                np.meshgrid(
                    *[np.arange(c, min(c + e, n)) for c, e, n in zip(corner, extent, grid.shape)], indexing="ij"
                ),
                axis=-1,
            ).reshape(-1, 3)
            footprints.append(grid.flat_index(ijk))
        beliefs.append(ObjectBelief(footprints, rng.random(len(footprints)) + 0.01, name=f"o{i}"))
    return occupancy, beliefs


@pytest.mark.parametrize(("seed", "objects"), [(0, 1), (1, 1), (2, 2), (3, 3), (4, 2)])
def test_sparse_occupancy_is_the_dense_formula(seed, objects):
    occupancy, beliefs = random_scene(seed, objects)
    posterior = fuse(beliefs, occupancy, rng=0)
    reference_s, reference = dense_reference(posterior, occupancy)
    np.testing.assert_allclose(posterior.object_cell_probability().reshape(-1), reference_s, rtol=1e-12, atol=0)
    np.testing.assert_allclose(posterior.occupancy, reference, rtol=1e-12, atol=0)
    near_cells, near_values = posterior.occupancy_near_objects()
    assert not near_values.flags.writeable
    cells, s = sparse_object_cells(posterior.objects)
    assert np.all(np.diff(cells) > 0)
    expected_cells = np.unique(np.concatenate([b.footprint_indices for b in beliefs]))
    assert np.array_equal(cells, expected_cells)
    dense_s = posterior.object_cell_probability().reshape(-1)
    assert np.array_equal(s, dense_s[cells])
    elsewhere = np.ones(dense_s.shape[0], dtype=bool)
    elsewhere[cells] = False
    assert np.all(dense_s[elsewhere] == 0.0)
    values = sparse_occupancy(occupancy, cells, s)
    assert values.shape == occupancy.grid.shape
    assert np.array_equal(values, posterior.occupancy)
    assert np.array_equal(occupancy_near_objects(occupancy, cells, s), posterior.occupancy.reshape(-1)[cells])
    assert np.array_equal(near_cells, cells)
    assert np.array_equal(near_values, posterior.occupancy.reshape(-1)[cells])
    assert np.array_equal(
        posterior.occupancy.reshape(-1)[elsewhere], posterior.evidence_probabilities().reshape(-1)[elsewhere]
    )


def test_no_objects_gives_the_grid_itself():
    occupancy, _ = random_scene(7, 1)
    cells, s = sparse_object_cells([])
    assert cells.shape == (0,) and s.shape == (0,)
    assert np.array_equal(sparse_occupancy(occupancy, cells, s), occupancy.fusion_probabilities())


def test_grid_probabilities_are_shared_per_state_and_renewed_on_update():
    occupancy, _ = random_scene(8, 1)
    first = grid_fusion_probabilities(occupancy)
    assert not first.flags.writeable
    assert np.array_equal(first, occupancy.fusion_probabilities())
    assert grid_fusion_probabilities(occupancy) is first
    assert grid_fusion_probabilities(occupancy.copy()) is first  # a snapshot shares the state arrays
    snapshot = occupancy.copy()
    mask = np.zeros(occupancy.grid.shape, dtype=bool)
    mask[0, 0, 0] = True
    occupancy.mark_swept(mask)  # a new swept array: a new state
    swept = grid_fusion_probabilities(occupancy)
    assert swept is not first and swept[0, 0, 0] == occupancy.swept_occupancy
    assert np.array_equal(swept, occupancy.fusion_probabilities())
    occupancy.set_probabilities(np.full(occupancy.grid.shape, 0.25))
    assert np.array_equal(grid_fusion_probabilities(occupancy), occupancy.fusion_probabilities())
    assert grid_fusion_probabilities(snapshot) is not None
    assert np.array_equal(grid_fusion_probabilities(snapshot), snapshot.fusion_probabilities())


def test_objects_far_apart_on_a_large_grid():
    """Covered cells spread over a wide range of flat indices (the sorted-search branch)."""
    rng = np.random.default_rng(9)
    grid = VoxelGrid((400_000, 1, 1), 0.01)
    occupancy = OccupancyGrid(grid, prior=0.3)
    probabilities = rng.uniform(0.05, 0.95, grid.shape)
    occupancy.set_probabilities(probabilities)
    beliefs = [
        ObjectBelief([np.arange(s, s + 5) for s in (10, 12, 40)], [0.2, 0.5, 0.3], name="near"),
        ObjectBelief([np.arange(s, s + 3) for s in (399_000, 399_990)], [0.6, 0.4], name="far"),
    ]
    posterior = fuse(beliefs, occupancy)
    cells, s = sparse_object_cells(posterior.objects)
    assert cells[-1] - cells[0] > 4 * cells.shape[0]
    assert np.array_equal(s, posterior.object_cell_probability().reshape(-1)[cells])
    assert np.array_equal(sparse_occupancy(occupancy, cells, s), posterior.occupancy)


def test_an_in_place_update_is_a_new_state():
    """Copy-on-write updates keep the arrays' identity; the cached probabilities must not survive them."""
    occupancy = OccupancyGrid(VoxelGrid((6, 5, 4), 0.1), prior=0.3)
    before = grid_fusion_probabilities(occupancy)
    state = occupancy.state_id
    occupancy.integrate_points(np.array([[0.35, 0.25, 0.15]]), (0.05, 0.05, 0.05))
    assert occupancy.state_id != state
    after = grid_fusion_probabilities(occupancy)
    assert not np.array_equal(before, after)
    assert np.array_equal(after, occupancy.fusion_probabilities())
    snapshot = occupancy.copy()
    assert snapshot.state_id == occupancy.state_id  # copies that share the state share the id
