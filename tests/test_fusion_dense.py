"""Dense pose beliefs through ``fuse``: against the same belief as explicit hypotheses (the direct method)."""

from __future__ import annotations

import numpy as np
import pytest
from test_dense import random_occupancy, random_templates

from drake_belief import (
    DenseObjectPosterior,
    DensePoseBelief,
    InconsistentEvidenceError,
    InvalidParameterError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    collision_probability,
    expected_information_gain,
    fuse,
)
from drake_belief.dense import valid_anchors


def random_dense(rng, shape, name="dense", sparsity=0.2):
    count = int(rng.integers(1, 4))
    templates = random_templates(rng, count, tuple(int(n) for n in rng.integers(1, 4, size=3)))
    prior = valid_anchors(templates, shape) * rng.random((count, *shape))
    prior[rng.random(prior.shape) < sparsity] = 0.0
    return DensePoseBelief(templates, prior, name=name)


def random_explicit(rng, shape, hypotheses, name, region=None):
    """Boxes of 1-3 cells per side, anchored inside ``region`` (a (lower, upper) pair of cell corners)."""
    lower, upper = region if region is not None else ((0, 0, 0), shape)
    footprints = []
    for _ in range(hypotheses):
        size = rng.integers(1, 3, size=3)
        corner = [
            int(rng.integers(lo, max(lo + 1, min(up, n - s) + 1))) for lo, up, n, s in zip(lower, upper, shape, size)
        ]
        ijk = np.stack(
            np.meshgrid(*[np.arange(c, min(c + e, n)) for c, e, n in zip(corner, size, shape)], indexing="ij"), axis=-1
        ).reshape(-1, 3)
        footprints.append(np.ravel_multi_index(ijk.T, shape))
    return ObjectBelief(footprints, rng.random(hypotheses) + 0.05, name=name)


def compare(dense_posterior, direct_posterior, objects, rtol=1e-9):
    for i in objects:
        dense_object = dense_posterior.objects[i]
        if isinstance(dense_object, DenseObjectPosterior):
            support = dense_object.belief.support()
            probabilities = dense_object.probabilities.reshape(-1)
            np.testing.assert_allclose(
                probabilities[support], direct_posterior.objects[i].probabilities, rtol=rtol, atol=1e-300
            )
            outside = np.ones(probabilities.shape[0], dtype=bool)
            outside[support] = False
            assert np.all(probabilities[outside] == 0.0)
            assert dense_object.probabilities.shape == dense_object.belief.prior.shape
        else:
            np.testing.assert_allclose(
                dense_object.probabilities, direct_posterior.objects[i].probabilities, rtol=rtol, atol=1e-300
            )
        overlap = dense_posterior.overlap(i)
        assert overlap.shape == dense_posterior.grid.shape
        np.testing.assert_allclose(overlap, direct_posterior.overlap(i), rtol=rtol, atol=1e-13)
    np.testing.assert_allclose(dense_posterior.occupancy, direct_posterior.occupancy, rtol=rtol, atol=1e-13)
    np.testing.assert_allclose(
        dense_posterior.object_cell_probability(), direct_posterior.object_cell_probability(), rtol=rtol, atol=1e-13
    )


@pytest.mark.parametrize("seed", range(6))
def test_dense_alone_in_its_group_is_the_direct_sum(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(6, 10, size=3))
    occupancy = random_occupancy(
        rng, shape, prior=float(rng.uniform(0.1, 0.6)), impossible_fraction=[0.0, 0.01][seed % 2]
    )
    # The dense object lives in the lower x half, the explicit one beyond it: separate groups.
    half = shape[0] // 2
    count = int(rng.integers(1, 3))
    templates = random_templates(rng, count, (2, 2, 2))
    prior = valid_anchors(templates, shape) * rng.random((count, *shape))
    prior[:, half - 2 :] = 0.0
    dense = DensePoseBelief(templates, prior, name="dense")
    explicit = random_explicit(rng, shape, 7, "box", region=((half + 1, 0, 0), shape))
    posterior = fuse([dense, explicit], occupancy)
    assert sorted(posterior.groups) == [(0,), (1,)]
    assert isinstance(posterior.objects[0], DenseObjectPosterior)
    direct = fuse([dense.to_object_belief(), explicit], occupancy)
    compare(posterior, direct, [0, 1])
    np.testing.assert_allclose(posterior.type_overlap(0, 2)[0], direct.overlap(0), rtol=1e-9, atol=1e-13)
    assert np.all(posterior.type_overlap(0, 2)[1] == 0.0)
    cells, values = posterior.occupancy_near_objects()
    np.testing.assert_allclose(values, direct.occupancy.reshape(-1)[cells], rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("seed", range(5))
def test_dense_with_a_touching_explicit_object_is_exact_for_a_pair(seed):
    rng = np.random.default_rng(10 + seed)
    shape = tuple(int(n) for n in rng.integers(5, 8, size=3))
    occupancy = random_occupancy(rng, shape, prior=float(rng.uniform(0.1, 0.6)), impossible_fraction=0.0)
    dense = random_dense(rng, shape)
    explicit = random_explicit(rng, shape, 9, "box")
    posterior = fuse([explicit, dense], occupancy)
    assert posterior.groups == [(0, 1)] and posterior.sampled_groups == []
    direct = fuse([explicit, dense.to_object_belief()], occupancy)
    compare(posterior, direct, [0, 1])
    np.testing.assert_allclose(posterior.joint(0, 1), direct.joint(0, 1), rtol=1e-9, atol=1e-300)
    # The dense object's lone evidence, and its group marginal: different when the pair interacts.
    assert np.isfinite(posterior.objects[1].log_evidence)


def test_dense_in_a_large_group_is_sampled_within_tolerance():
    """Sampled (20,000 proposals, seed 2) against the exact pair: within 0.02 per probability (about 4 standard
    errors at the effective sample size reached, asserted)."""
    rng = np.random.default_rng(21)
    shape = (6, 5, 4)
    occupancy = random_occupancy(rng, shape, prior=0.3, impossible_fraction=0.0)
    templates = np.zeros((2, 2, 2, 2), dtype=bool)
    templates[0, :, :1, :1] = True
    templates[1, :1, :, :1] = True
    prior = valid_anchors(templates, shape) * 1.0
    dense = DensePoseBelief(templates, prior, name="dense", labels=("x", "y"))
    explicit = random_explicit(rng, shape, 6, "box")
    exact = fuse([dense, explicit], occupancy)
    sampled = fuse([dense, explicit], occupancy, max_joint_hypotheses=10, num_joint_samples=20_000, rng=2)
    assert exact.sampled_groups == [] and sampled.sampled_groups == [(0, 1)]
    ess = sampled.effective_sample_size()[(0, 1)]
    assert ess > 5_000
    np.testing.assert_allclose(sampled.objects[0].probabilities, exact.objects[0].probabilities, atol=0.02)
    np.testing.assert_allclose(sampled.objects[1].probabilities, exact.objects[1].probabilities, atol=0.02)
    np.testing.assert_allclose(sampled.overlap(0), exact.overlap(0), atol=0.02)
    np.testing.assert_allclose(sampled.occupancy, exact.occupancy, atol=0.02)
    # Every kept sample is a joint state free of overlap (checked here by explicit footprints).
    group = [g for g in sampled.group_distributions() if g.samples is not None][0]
    stand_in = dense.to_object_belief()
    for h_dense, h_box in group.samples[:200]:
        assert not set(stand_in.footprints[h_dense].tolist()) & set(explicit.footprints[h_box].tolist())
    cells = np.flatnonzero(rng.random(occupancy.grid.num_cells) < 0.15)
    np.testing.assert_allclose(collision_probability(sampled, cells), collision_probability(exact, cells), atol=0.02)


@pytest.mark.parametrize("seed", range(4))
def test_planning_queries_on_dense_objects_match_the_explicit_form(seed):
    rng = np.random.default_rng(30 + seed)
    shape = tuple(int(n) for n in rng.integers(5, 8, size=3))
    occupancy = random_occupancy(rng, shape, prior=float(rng.uniform(0.1, 0.5)), impossible_fraction=0.0)
    dense = random_dense(rng, shape)
    explicit = random_explicit(rng, shape, 6, "box")
    beliefs = [dense] if seed % 2 == 0 else [dense, explicit]
    direct_beliefs = [dense.to_object_belief()] + beliefs[1:]
    posterior, direct = fuse(beliefs, occupancy), fuse(direct_beliefs, occupancy)
    for _ in range(3):
        cells = np.flatnonzero(rng.random(occupancy.grid.num_cells) < 0.08)
        np.testing.assert_allclose(
            collision_probability(posterior, cells), collision_probability(direct, cells), rtol=1e-9, atol=1e-12
        )
        np.testing.assert_allclose(
            collision_probability(posterior, cells, ignore_objects=[0]),
            collision_probability(direct, cells, ignore_objects=[0]),
            rtol=1e-9,
            atol=1e-12,
        )
        np.testing.assert_allclose(
            expected_information_gain(posterior, cells, 0),
            expected_information_gain(direct, cells, 0),
            rtol=1e-9,
            atol=1e-12,
        )
        # key: a dense object's key sees the bin label; the explicit form's labels are (k, i, j, l).
        np.testing.assert_allclose(
            expected_information_gain(posterior, cells, 0, key=lambda label: label),
            expected_information_gain(direct, cells, 0, key=lambda label: label[0]),
            rtol=1e-9,
            atol=1e-12,
        )


def test_poses_meeting_is_the_footprint_test():
    rng = np.random.default_rng(40)
    shape = (6, 7, 5)
    dense = random_dense(rng, shape)
    stand_in = dense.to_object_belief()
    cells = np.flatnonzero(rng.random(int(np.prod(shape))) < 0.05)
    values = rng.random(cells.shape[0])
    meets = dense.poses_meeting(cells).reshape(-1)[dense.support()]
    sums = dense.poses_meeting(cells, values).reshape(-1)[dense.support()]
    lookup = dict(zip(cells.tolist(), values.tolist()))
    for h, footprint in enumerate(stand_in.footprints):
        shared = set(footprint.tolist()) & set(lookup)
        assert meets[h] == bool(shared)
        assert sums[h] == pytest.approx(sum(lookup[c] for c in shared), rel=1e-12, abs=1e-15)
    covered = np.unique(stand_in.footprint_indices)
    assert np.array_equal(dense.covered_cells(), covered)
    subset = dense.to_object_belief(hypotheses=np.array([3, 0, 5]))
    for row, h in enumerate((3, 0, 5)):
        assert np.array_equal(subset.footprints[row], stand_in.footprints[h])
        assert subset.labels[row] == stand_in.labels[h]


def test_bad_beliefs_in_fuse():
    rng = np.random.default_rng(50)
    occupancy = random_occupancy(rng, (5, 5, 5), prior=0.3, impossible_fraction=0.0)
    with pytest.raises(TypeError, match=r"beliefs\[1\] must be an ObjectBelief or a DensePoseBelief"):
        fuse([random_dense(rng, (5, 5, 5)), "box"], occupancy)
    with pytest.raises(InvalidParameterError, match=r"grid of shape \(4, 5, 5\)"):
        fuse([random_dense(rng, (4, 5, 5))], occupancy)


def test_two_touching_dense_objects_are_exact():
    rng = np.random.default_rng(60)
    shape = (5, 4, 4)
    occupancy = random_occupancy(rng, shape, prior=0.3, impossible_fraction=0.0)
    first, second = random_dense(rng, shape, "first", sparsity=0.7), random_dense(rng, shape, "second", sparsity=0.7)
    posterior = fuse([first, second], occupancy)
    assert posterior.groups == [(0, 1)] and posterior.sampled_groups == []
    direct = fuse([first.to_object_belief(), second.to_object_belief()], occupancy)
    compare(posterior, direct, [0, 1])
    np.testing.assert_allclose(posterior.joint(1, 0), direct.joint(1, 0), rtol=1e-9, atol=1e-300)


def test_a_dense_object_ruled_out_by_the_grid_is_inconsistent():
    shape = (4, 4, 4)
    occupancy = OccupancyGrid(VoxelGrid(shape, 0.05), prior=0.3)
    probabilities = np.random.default_rng(61).uniform(0.1, 0.9, shape)
    probabilities[:, :, 0] = 0.0  # every pose of a full-height column covers a free cell
    occupancy.set_probabilities(probabilities)
    templates = np.ones((1, 1, 1, 4), dtype=bool)
    belief = DensePoseBelief(templates, valid_anchors(templates, shape) * 1.0, name="column")
    with pytest.raises(InconsistentEvidenceError, match="column"):
        fuse([belief], occupancy)
    posterior = fuse([belief], occupancy, on_inconsistent="filter")
    assert not posterior.consistent and "column" in posterior.message
    np.testing.assert_array_equal(posterior.objects[0].probabilities, belief.prior)
    np.testing.assert_allclose(posterior.overlap(0).sum(), 4.0, rtol=1e-9)
