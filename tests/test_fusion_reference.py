"""``fuse`` against the brute-force enumeration of the generative model."""

import numpy as np
import pytest
from fusion_reference import brute_force_posterior

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse, segment_footprint


def random_world(rng, cells, objects):
    grid = VoxelGrid((cells, 1, 1), 1.0)
    psi = float(rng.uniform(0.1, 0.6))
    occupancy = OccupancyGrid(grid, prior=psi)
    p = np.full(cells, psi)
    observed = rng.random(cells) < 0.6
    p[observed] = rng.uniform(0.02, 0.98, size=int(observed.sum()))
    if rng.random() < 0.3:
        p[rng.integers(cells)] = 0.0  # a cell seen certainly free
    occupancy.set_probabilities(p.reshape(grid.shape))
    beliefs = []
    for index in range(objects):
        footprints, labels = [], []
        for length in rng.choice([1, 2, 3], size=int(rng.integers(1, 3)), replace=False):
            for start in range(0, cells - int(length) + 1):
                footprints.append(segment_footprint(grid, start, int(length)))
                labels.append((f"L={length}", start))
        if rng.random() < 0.3:
            footprints.append(np.zeros(0, dtype=np.int64))  # "not in this region"
            labels.append("absent")
        probabilities = rng.random(len(footprints)) + 0.05
        beliefs.append(ObjectBelief(footprints, probabilities, labels=labels, name=f"object{index}"))
    return grid, occupancy, beliefs


@pytest.mark.parametrize("objects", [1, 2])
@pytest.mark.parametrize("seed", range(12))
def test_fuse_matches_brute_force(seed, objects):
    rng = np.random.default_rng(1000 * objects + seed)
    cells = 6 if objects == 2 else 7
    grid, occupancy, beliefs = random_world(rng, cells, objects)
    # The reference takes the grid's stored values, so only fusion is compared.
    p = occupancy.fusion_probabilities().reshape(-1)
    psi = occupancy.effective_prior
    reference = brute_force_posterior(
        [[set(f.tolist()) for f in b.footprints] for b in beliefs], [b.probabilities for b in beliefs], p, psi
    )
    posterior = fuse(beliefs, occupancy)
    for i in range(objects):
        np.testing.assert_allclose(posterior.objects[i].probabilities, reference["marginals"][i], atol=1e-9, rtol=0)
        np.testing.assert_allclose(posterior.overlap(i).reshape(-1), reference["overlap"][i], atol=1e-9, rtol=0)
    np.testing.assert_allclose(posterior.occupancy.reshape(-1), reference["occupancy"], atol=1e-9, rtol=0)
    if objects == 2:
        np.testing.assert_allclose(posterior.joint(0, 1), reference["joint01"], atol=1e-9, rtol=0)
        np.testing.assert_allclose(posterior.joint(1, 0), reference["joint01"].T, atol=1e-9, rtol=0)


def test_sampled_group_approximates_exact_enumeration():
    rng = np.random.default_rng(7)
    grid, occupancy, beliefs = random_world(rng, 7, 2)
    exact = fuse(beliefs, occupancy)
    assert exact.sampled_groups == []
    sampled = fuse(beliefs, occupancy, max_joint_hypotheses=1, num_joint_samples=200_000, rng=3)
    assert sampled.sampled_groups == [(0, 1)]
    for i in range(2):
        np.testing.assert_allclose(sampled.objects[i].probabilities, exact.objects[i].probabilities, atol=0.01)
    np.testing.assert_allclose(sampled.joint(0, 1), exact.joint(0, 1), atol=0.01)
    np.testing.assert_allclose(sampled.occupancy, exact.occupancy, atol=0.01)
    again = fuse(beliefs, occupancy, max_joint_hypotheses=1, num_joint_samples=200_000, rng=3)
    np.testing.assert_array_equal(again.objects[0].probabilities, sampled.objects[0].probabilities)


def test_independent_groups_match_joint_enumeration():
    """Objects that can never touch are fused apart; the result equals fusing them jointly."""
    grid = VoxelGrid((12, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    p = np.full(12, 0.3)
    p[[1, 8]] = 0.05
    p[[3, 10]] = 0.9
    occupancy.set_probabilities(p.reshape(grid.shape))
    left = ObjectBelief([segment_footprint(grid, s, 2) for s in range(0, 5)], np.ones(5), name="left")
    right = ObjectBelief([segment_footprint(grid, s, 2) for s in range(7, 11)], np.ones(4), name="right")
    posterior = fuse([left, right], occupancy)
    assert sorted(posterior.groups) == [(0,), (1,)]
    reference = brute_force_posterior(
        [[set(f.tolist()) for f in b.footprints] for b in (left, right)],
        [left.probabilities, right.probabilities],
        occupancy.fusion_probabilities().reshape(-1),
        occupancy.effective_prior,
    )
    np.testing.assert_allclose(posterior.joint(0, 1), reference["joint01"], atol=1e-9, rtol=0)
    np.testing.assert_allclose(posterior.occupancy.reshape(-1), reference["occupancy"], atol=1e-9, rtol=0)


def test_three_objects_in_one_group_exclude_each_other():
    grid = VoxelGrid((5, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.4)
    beliefs = [
        ObjectBelief([segment_footprint(grid, s, 2) for s in range(4)], np.ones(4), name=f"o{k}") for k in range(2)
    ]
    beliefs.append(ObjectBelief([segment_footprint(grid, s, 1) for s in range(5)], np.ones(5), name="o2"))
    posterior = fuse(beliefs, occupancy)
    assert posterior.groups == [(0, 1, 2)]
    # Brute force over the three objects' joint states (cells at the prior: only the constraint matters).
    weights = np.zeros((4, 4, 5))
    for a in range(4):
        for b in range(4):
            for c in range(5):
                cells = [set(range(a, a + 2)), set(range(b, b + 2)), {c}]
                if not (cells[0] & cells[1] or cells[0] & cells[2] or cells[1] & cells[2]):
                    weights[a, b, c] = 1.0
    weights /= weights.sum()
    np.testing.assert_allclose(posterior.objects[2].probabilities, weights.sum(axis=(0, 1)), atol=1e-12)
    np.testing.assert_allclose(posterior.joint(0, 2), weights.sum(axis=1), atol=1e-12)
    np.testing.assert_allclose(posterior.joint(2, 1), weights.sum(axis=0).T, atol=1e-12)


def test_several_sampled_groups_get_independent_streams():
    grid = VoxelGrid((20, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    left = [
        ObjectBelief([segment_footprint(grid, s, 2) for s in range(0, 7)], np.ones(7), name=f"l{k}") for k in range(2)
    ]
    right = [
        ObjectBelief([segment_footprint(grid, s, 2) for s in range(11, 18)], np.ones(7), name=f"r{k}") for k in range(2)
    ]
    posterior = fuse(left + right, occupancy, max_joint_hypotheses=1, num_joint_samples=5_000, rng=11)
    assert posterior.sampled_groups == [(0, 1), (2, 3)]
    # The two groups are the same problem; with one shared generator their samples differ.
    assert not np.array_equal(posterior.objects[0].probabilities, posterior.objects[2].probabilities)
    acceptance = posterior.sampling_acceptance()
    assert set(acceptance) == {(0, 1), (2, 3)}
    assert all(0 < accepted <= proposed == 5_000 for accepted, proposed in acceptance.values())


def test_no_objects_and_empty_footprints():
    grid = VoxelGrid((4, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    p = np.array([0.3, 0.9, 0.05, 0.3]).reshape(grid.shape)
    occupancy.set_probabilities(p)
    nothing = fuse([], occupancy)
    np.testing.assert_allclose(nothing.occupancy, occupancy.probabilities())
    absent = ObjectBelief([np.zeros(0, dtype=np.int64)] * 2, [0.25, 0.75])
    posterior = fuse([absent, absent], occupancy)
    np.testing.assert_allclose(posterior.objects[1].probabilities, [0.25, 0.75])
    np.testing.assert_allclose(posterior.occupancy, occupancy.probabilities())


def test_posterior_is_a_snapshot_of_the_grid():
    grid = VoxelGrid((4, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    posterior = fuse([ObjectBelief([np.array([0])], [1.0])], occupancy)
    occupancy.set_probabilities(np.full(grid.shape, 0.9))  # after fusing
    np.testing.assert_allclose(posterior.occupancy.reshape(-1)[1:], 0.3, rtol=1e-6)


@pytest.mark.parametrize(
    "name, value",
    [
        ("max_joint_hypotheses", 0),
        ("max_joint_hypotheses", np.inf),
        ("num_joint_samples", "many"),
        ("num_joint_samples", True),
    ],
)
def test_bad_fusion_parameters_are_named(name, value):
    from drake_belief import InvalidParameterError

    grid = VoxelGrid((4, 1, 1), 1.0)
    with pytest.raises(InvalidParameterError, match=f"{name}.*{value!r}"):
        fuse([ObjectBelief([np.array([0])], [1.0])], OccupancyGrid(grid), **{name: value})


def test_sampled_three_object_group_matches_enumeration_within_tolerance():
    """A triple sampled (20,000 proposals, seed 5) against its exact enumeration: within 0.02 per probability.

    The tolerance is about 4 standard errors sqrt(P (1 - P) / ESS) at P = 0.5
    for the effective sample size reached here (it is asserted too).
    """
    grid = VoxelGrid((9, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.35)
    rng = np.random.default_rng(4)
    occupancy.set_probabilities(rng.uniform(0.1, 0.9, grid.shape))
    beliefs = [
        ObjectBelief([segment_footprint(grid, s, 2) for s in range(8)], rng.random(8) + 0.1, name=f"o{k}")
        for k in range(3)
    ]
    exact = fuse(beliefs, occupancy)
    assert exact.groups == [(0, 1, 2)] and exact.sampled_groups == []
    sampled = fuse(beliefs, occupancy, max_joint_hypotheses=100, num_joint_samples=20_000, rng=5)
    assert sampled.sampled_groups == [(0, 1, 2)]
    ess = sampled.effective_sample_size()[(0, 1, 2)]
    accepted, proposed = sampled.sampling_acceptance()[(0, 1, 2)]
    assert proposed == 20_000 and ess == pytest.approx(accepted)  # equal weights: ESS = accepted samples
    assert ess > 2_500
    group = [g for g in sampled.group_distributions() if g.samples is not None][0]
    assert group.weights.shape == (accepted,) and group.weights.sum() == pytest.approx(1.0)
    for i in range(3):
        np.testing.assert_allclose(sampled.objects[i].probabilities, exact.objects[i].probabilities, atol=0.02)
    np.testing.assert_allclose(sampled.joint(0, 2), exact.joint(0, 2), atol=0.02)
    np.testing.assert_allclose(sampled.occupancy, exact.occupancy, atol=0.02)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pair_marginals_equal_the_log_space_enumeration(seed):
    """Two touching objects: the one-pass pair kernel against the general joint enumeration in log space."""
    from drake_belief import fusion
    from drake_belief.posterior import JointGroup

    rng = np.random.default_rng(seed)
    grid, occupancy, beliefs = random_world(rng, 12, 2)
    posterior = fuse(beliefs, occupancy)
    if posterior.groups != [(0, 1)]:
        pytest.skip("the objects do not touch in this world")
    scores = [fusion.hypothesis_log_scores(b, occupancy) for b in beliefs]
    with np.errstate(divide="ignore"):
        log_weights = [np.log(b.probabilities) + s for b, s in zip(beliefs, scores)]
    group, marginals = JointGroup((0, 1)), [None, None]
    overlaps = {(0, 1): fusion.footprint_overlaps(*beliefs)}
    fusion._enumerate_group(
        group, (0, 1), [b.num_hypotheses for b in beliefs], log_weights, overlaps, ["a", "b"], marginals
    )
    for i in range(2):
        np.testing.assert_allclose(posterior.objects[i].probabilities, marginals[i], rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(posterior.joint(0, 1), group.joint, rtol=1e-12, atol=1e-300)


def test_scores_from_every_cells_ratio_are_the_per_belief_scores():
    """fuse's shared per-cell ratios (many entries per cell) give hypothesis_log_scores' numbers exactly."""
    from drake_belief import fusion

    rng = np.random.default_rng(12)
    grid, occupancy, beliefs = random_world(rng, 6, 2)
    assert sum(b.footprint_indices.shape[0] for b in beliefs) >= grid.num_cells  # the shared-ratio branch
    posterior = fuse(beliefs, occupancy)
    for i, belief in enumerate(beliefs):
        assert np.array_equal(posterior.objects[i].log_scores, fusion.hypothesis_log_scores(belief, occupancy))
