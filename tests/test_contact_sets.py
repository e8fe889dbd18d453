"""fuse(..., contact_sets=...): exact against enumeration of every joint object and labelled-cell state."""

from __future__ import annotations

import numpy as np
import pytest
from contact_reference import assert_agrees_with_enumeration, brute_force_contact

from drake_belief import (
    CellOutOfGridError,
    ContactSetsTooLargeError,
    DensePoseBelief,
    InconsistentEvidenceError,
    InvalidParameterError,
    InvalidTypeError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    collision_probability,
    fuse,
)
from drake_belief.contact_sets import MAX_SETS_PER_COMPONENT, ContactComponent

PSI = 0.3
TOLERANCE = 1e-9


def world(probabilities, robot=None, psi=PSI):
    grid = VoxelGrid((len(probabilities), 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=psi)
    occupancy.set_probabilities(np.array(probabilities, dtype=np.float64).reshape(grid.shape))
    if robot is not None:
        mask = np.zeros(grid.num_cells, dtype=bool)
        mask[robot] = True
        occupancy.mark_swept(mask.reshape(grid.shape))
    return grid, occupancy


P7 = [0.3, 0.1, 0.6, 0.3, 0.05, 0.8, 0.3]

# (name, cell probabilities, footprints per object, priors per object, contact sets, swept cells)
CASES = [
    ("one object, one set", P7, [[[0, 1], [2, 3], [4, 5]]], [[0.5, 0.3, 0.2]], [[3, 4]], None),
    (
        "one object, overlapping sets, one beyond its reach",
        P7,
        [[[0, 1], [2, 3], [4, 5], [1, 2]]],
        [[0.4, 0.3, 0.2, 0.1]],
        [[2, 3, 6], [3, 6], [0]],
        None,
    ),
    (
        "two touching objects, overlapping sets",
        P7,
        [[[0, 1], [2, 3], [4, 5]], [[5], [6], [3]]],
        [[0.5, 0.3, 0.2], [0.4, 0.4, 0.2]],
        [[3, 4], [4, 5, 6], [0, 1]],
        None,
    ),
    (
        "two objects coupled by a set only",
        P7,
        [[[0], [1], [2]], [[4], [5], [6]]],
        [[0.5, 0.3, 0.2], [0.2, 0.5, 0.3]],
        [[2, 3, 4]],
        None,
    ),
    (
        "a set no object reaches, and swept cells",
        [0.3, 0.5, 0.2, 0.3, 0.7, 0.3, 0.4],
        [[[0, 1], [1, 2]]],
        [[0.6, 0.4]],
        [[4, 5, 6], [5, 6], [1, 3]],
        [3, 6],
    ),
    (
        "certainly free cells in a set",
        [0.3, 0.0, 0.0, 0.3, 0.5, 0.2, 0.3],
        [[[0, 1], [3, 4], [5, 6]], [[6], [0]]],
        [[0.3, 0.3, 0.4], [0.5, 0.5]],
        [[1, 2, 3], [2, 5]],
        None,
    ),
]


def fused(case, psi=PSI, **options):
    _, probabilities, footprints, priors, sets, robot = case
    grid, occupancy = world(probabilities, robot, psi)
    beliefs = [ObjectBelief(f, q, name=f"o{i}") for i, (f, q) in enumerate(zip(footprints, priors))]
    return grid, occupancy, beliefs, fuse(beliefs, occupancy, contact_sets=sets, **options)


MOTIONS = [[0], [3], [4, 5], [0, 6], [1, 2, 3], [2, 3, 4, 5, 6]]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_object_and_cell_posteriors_and_queries_match_enumeration(case):
    grid, occupancy, beliefs, posterior = fused(case)
    _, _, footprints, priors, sets, _ = case
    p = occupancy.fusion_probabilities().reshape(-1)
    queries = MOTIONS + [([2, 3, 4], (0,), None), ([1, 4, 5, 6], (), [4, 6]), ([0, 1, 2], (0,), [2])]
    reference = brute_force_contact(footprints, priors, p, PSI, sets, queries)
    assert_agrees_with_enumeration(posterior, reference, queries, TOLERANCE)
    cells, values = posterior.occupancy_near_objects()
    np.testing.assert_allclose(values, reference["occupancy"][cells], atol=TOLERANCE)
    outside = np.setdiff1d(np.arange(grid.num_cells), cells)
    np.testing.assert_allclose(posterior.evidence_probabilities().reshape(-1)[outside], reference["occupancy"][outside])


def test_a_set_coupling_two_objects_merges_their_groups():
    case = CASES[3]
    _, occupancy, beliefs, posterior = fused(case)
    assert posterior.groups == [(0, 1)]
    assert fuse(beliefs, occupancy).groups == [(0,), (1,)]
    # Explaining away: either object at the set satisfies it, so given one there the other is less likely there.
    joint = posterior.joint(0, 1)
    p_1_there_given_0_there = joint[2, 0] / joint[2].sum()
    p_1_there_given_0_elsewhere = joint[:2, 0].sum() / joint[:2].sum()
    assert p_1_there_given_0_there < p_1_there_given_0_elsewhere - 0.005


def test_masks_and_indices_give_the_same_posterior_and_the_sets_are_kept():
    case = CASES[2]
    grid, occupancy, beliefs, posterior = fused(case)
    masks = []
    for cells in case[4]:
        mask = np.zeros(grid.shape, dtype=bool)
        mask.reshape(-1)[cells] = True
        masks.append(mask)
    by_mask = fuse(beliefs, occupancy, contact_sets=masks)
    np.testing.assert_array_equal(by_mask.occupancy, posterior.occupancy)
    assert [list(s) for s in posterior.contact_sets] == [sorted(c) for c in case[4]]
    assert fuse(beliefs, occupancy, contact_sets=[]).contact is None


def test_sample_worlds_respect_the_contact_sets():
    _, _, beliefs, posterior = fused(CASES[2])
    n = 20000
    occupied, hypotheses = posterior.sample_worlds(n, seed=3)
    for cells in CASES[2][4]:
        assert occupied[:, cells].any(axis=1).all()  # every world satisfies every set
    for cells in MOTIONS:
        exact = collision_probability(posterior, np.array(cells))
        fraction = occupied[:, cells].any(axis=1).mean()
        assert abs(fraction - exact) <= 4.0 * np.sqrt(max(exact * (1 - exact), 1e-12) / n) + 1e-12, cells
    expected = posterior.occupancy.reshape(-1)
    standard_error = np.sqrt(np.maximum(expected * (1 - expected), 1e-12) / n)
    assert np.all(np.abs(occupied.mean(axis=0) - expected) <= 4.0 * standard_error + 1e-12)
    frequencies = np.bincount(hypotheses[:, 0], minlength=3) / n
    assert np.all(np.abs(frequencies - posterior.objects[0].probabilities) <= 0.02)


def test_a_dense_belief_reaching_a_set_equals_its_explicit_stand_in():
    grid = VoxelGrid((5, 3, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=PSI)
    occupancy.set_probabilities(np.linspace(0.05, 0.8, grid.num_cells).reshape(grid.shape))
    templates = np.zeros((1, 2, 1, 1), dtype=bool)
    templates[0, :, 0, 0] = True
    dense = DensePoseBelief(templates, np.ones((1, 5, 3, 1)) * (np.arange(5) < 4).reshape(1, 5, 1, 1), name="d")
    explicit = dense.to_object_belief(hypotheses=np.arange(dense.support().shape[0]))
    sets = [[0, 1, 4], [4, 7]]
    a = fuse([dense], occupancy, contact_sets=sets)
    b = fuse([explicit], occupancy, contact_sets=sets)
    np.testing.assert_allclose(a.hypothesis_probabilities(0), b.hypothesis_probabilities(0), atol=1e-12)
    np.testing.assert_allclose(a.occupancy, b.occupancy, atol=1e-12)
    for cells in ([1], [4, 7], [0, 2, 3]):
        assert abs(collision_probability(a, cells) - collision_probability(b, cells)) <= 1e-12


def test_a_set_of_certainly_free_cells_that_no_object_reaches_is_inconsistent():
    grid, occupancy = world([0.3, 0.0, 0.0, 0.3, 0.3])
    beliefs = [ObjectBelief([[3], [4]], [0.5, 0.5], name="a")]
    with pytest.raises(InconsistentEvidenceError, match=r"contact_sets \[0\]"):
        fuse(beliefs, occupancy, contact_sets=[[1, 2]])
    fallback = fuse(beliefs, occupancy, contact_sets=[[1, 2]], on_inconsistent="filter")
    assert not fallback.consistent and "contact_sets [0]" in fallback.message
    assert fallback.contact is None and fallback.contact_sets == ()
    np.testing.assert_array_equal(fallback.objects[0].probabilities, [0.5, 0.5])
    # An object that could meet the set only through those free cells is ruled out, and named.
    reaching = [ObjectBelief([[2, 3], [4]], [0.5, 0.5], name="b")]
    with pytest.raises(InconsistentEvidenceError, match="'b'"):
        fuse(reaching, occupancy, contact_sets=[[1, 2]])
    # A free cell beside a possible one: the set forces stuff (or the object) into the possible cell.
    posterior = fuse(beliefs, occupancy, contact_sets=[[1, 2, 3]])
    assert posterior.occupancy.reshape(-1)[3] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    "sets, error",
    [
        (np.zeros((5, 1, 1), dtype=bool), InvalidTypeError),  # a lone mask, not a list of sets
        ("cells", InvalidTypeError),
        ([[0, 9]], CellOutOfGridError),
        ([[-1]], CellOutOfGridError),
        ([np.zeros((4, 1, 1), dtype=bool)], InvalidParameterError),  # mask of the wrong shape
        ([np.ones((5, 1, 1), dtype=np.uint8)], InvalidParameterError),  # integer array of the grid's shape
        ([[1], []], InvalidParameterError),  # an empty set
        ([[1], np.zeros(5, dtype=bool)], InvalidParameterError),  # an empty mask
        ([[[0, 1]]], InvalidParameterError),  # a 2-D index array
        ([[0.5]], InvalidParameterError),
    ],
)
def test_bad_contact_sets_are_refused_and_change_nothing(sets, error):
    grid, occupancy = world([0.3, 0.4, 0.5, 0.3, 0.3])
    belief = ObjectBelief([[0], [1]], [0.5, 0.5])
    state, log_odds = occupancy.state_id, occupancy.log_odds.copy()
    with pytest.raises(error):
        fuse([belief], occupancy, contact_sets=sets)
    assert occupancy.state_id == state
    np.testing.assert_array_equal(occupancy.log_odds, log_odds)
    np.testing.assert_array_equal(belief.probabilities, [0.5, 0.5])


def test_an_empty_set_is_named_in_the_message():
    _, occupancy = world([0.3] * 5)
    with pytest.raises(InvalidParameterError, match=r"contact_sets\[1\] is empty"):
        fuse([ObjectBelief([[0]], [1.0])], occupancy, contact_sets=[[1], []])


def test_too_many_overlapping_sets_and_too_large_a_coupled_joint_are_refused():
    count = MAX_SETS_PER_COMPONENT + 1
    _, occupancy = world([0.3] * (count + 1))
    chain = [[k, k + 1] for k in range(count)]  # each set shares a cell with the next: one component
    belief = ObjectBelief([[0]], [1.0])
    with pytest.raises(ContactSetsTooLargeError, match=f"{count} sets"):
        fuse([belief], occupancy, contact_sets=chain)
    fuse([belief], occupancy, contact_sets=chain[:-1])  # at the bound: fine
    coupled = [ObjectBelief([[0], [1]], [0.5, 0.5]), ObjectBelief([[3], [4]], [0.5, 0.5])]
    with pytest.raises(ContactSetsTooLargeError, match="max_joint_hypotheses=3"):
        fuse(coupled, occupancy, contact_sets=[[1, 2, 3]], max_joint_hypotheses=3)


def test_the_dynamic_programme_equals_inclusion_exclusion():
    rng = np.random.default_rng(4)
    sets = [np.array([0, 1, 2]), np.array([2, 3]), np.array([3, 4, 5]), np.array([1, 5])]
    p = rng.uniform(0.05, 0.9, 6)
    component = ContactComponent(range(4), sets, dict(enumerate(p)))
    for unmet in range(16):
        chosen = [s for b, s in enumerate(sets) if unmet >> b & 1]
        expected = 0.0
        for subset in range(1 << len(chosen)):  # P(all hold stuff) = sum_T (-1)^|T| P(no stuff in the union of T)
            picked = [s for b, s in enumerate(chosen) if subset >> b & 1]
            union = np.unique(np.concatenate(picked)) if picked else np.zeros(0, dtype=int)
            expected += (-1) ** len(picked) * float(np.prod(1 - p[union]))
        assert component.satisfied[unmet] == pytest.approx(expected, abs=1e-12)


def test_robot_cells_in_a_set_count_as_swept_as_fusion_counts_them():
    case = CASES[2]
    _, probabilities, footprints, priors, sets, _ = case
    grid, occupancy = world(probabilities)
    _, swept = world(probabilities, robot=[4])
    beliefs = [ObjectBelief(f, q) for f, q in zip(footprints, priors)]
    with_robot = fuse(beliefs, occupancy, contact_sets=sets, robot_cells=[4])
    marked = fuse(beliefs, swept, contact_sets=sets)
    np.testing.assert_allclose(with_robot.occupancy, marked.occupancy, atol=1e-12)
    for cells in MOTIONS:
        expected = collision_probability(marked, cells)
        assert collision_probability(with_robot, cells) == pytest.approx(expected, abs=1e-12)
