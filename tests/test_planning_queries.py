"""Planning queries against brute-force enumeration of the generative model."""

from __future__ import annotations

import numpy as np
import pytest
from fusion_reference import brute_force_posterior
from planning_reference import brute_force_sweep

from drake_belief import (
    CellOutOfGridError,
    InvalidParameterError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    cells_to_boxes,
    collision_probability,
    expected_information_gain,
    fuse,
    segment_footprint,
)
from drake_belief.planning import cell_probabilities, cells_to_index_boxes, footprints_meet


def type_key(label):
    return label[0]


def random_world(rng, cells, objects, swept=True):
    """A 1-D world: objects are segments of one or two lengths ("types") at every start, maybe absent."""
    grid = VoxelGrid((cells, 1, 1), 1.0)
    psi = float(rng.uniform(0.1, 0.6))
    occupancy = OccupancyGrid(grid, prior=psi, swept_occupancy=float(rng.uniform(0.001, 0.05)))
    p = np.full(cells, psi)
    observed = rng.random(cells) < 0.6
    p[observed] = rng.uniform(0.02, 0.98, size=int(observed.sum()))
    occupancy.set_probabilities(p.reshape(grid.shape))
    if swept and rng.random() < 0.7:
        occupancy.mark_swept((rng.random(cells) < 0.2).reshape(grid.shape))
    beliefs = []
    for index in range(objects):
        footprints, labels = [], []
        for length in rng.choice([1, 2, 3], size=int(rng.integers(1, 3)), replace=False):
            for start in range(0, cells - int(length) + 1):
                footprints.append(segment_footprint(grid, start, int(length)))
                labels.append((f"L={length}", start))
        if rng.random() < 0.3:
            footprints.append(np.zeros(0, dtype=np.int64))
            labels.append(("absent", -1))
        probabilities = rng.random(len(footprints)) + 0.05
        beliefs.append(ObjectBelief(footprints, probabilities, labels=labels, name=f"object{index}"))
    return grid, occupancy, beliefs


def reference(occupancy, beliefs, cells, key=None):
    p = occupancy.fusion_probabilities().reshape(-1)
    keys = None
    if key is not None:
        keys = []
        for belief in beliefs:
            values = [key(label) for label in belief.labels]
            classes = {v: n for n, v in enumerate(dict.fromkeys(values))}
            keys.append([classes[v] for v in values])
    return brute_force_sweep(
        [[set(f.tolist()) for f in b.footprints] for b in beliefs],
        [b.probabilities for b in beliefs],
        p,
        occupancy.effective_prior,
        set(cells),
        keys,
    )


def random_cells(rng, grid):
    count = int(rng.integers(1, 4))
    return np.sort(rng.choice(grid.num_cells, size=count, replace=False))


@pytest.mark.parametrize("objects", [1, 2])
@pytest.mark.parametrize("seed", range(10))
def test_queries_match_brute_force(seed, objects):
    rng = np.random.default_rng(500 * objects + seed)
    grid, occupancy, beliefs = random_world(rng, 6 if objects == 2 else 7, objects)
    posterior = fuse(beliefs, occupancy)
    for _ in range(3):
        cells = random_cells(rng, grid)
        expected = reference(occupancy, beliefs, cells)
        by_type = reference(occupancy, beliefs, cells, key=type_key)
        mask = np.zeros(grid.shape, dtype=bool)
        mask.reshape(-1)[cells] = True
        for given in (cells, mask, np.concatenate([cells, cells[:1]])):
            assert abs(collision_probability(posterior, given) - expected["contact"]) < 1e-9
        for i in range(objects):
            np.testing.assert_allclose(posterior.objects[i].probabilities, expected["marginals"][i], atol=1e-9)
            assert abs(expected_information_gain(posterior, cells, object=i) - expected["gains"][i]) < 1e-9
            assert abs(expected_information_gain(posterior, mask, object=i, key=type_key) - by_type["gains"][i]) < 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_collision_ignoring_an_object_matches_brute_force(seed):
    rng = np.random.default_rng(900 + seed)
    objects = 1 + seed % 2
    grid, occupancy, beliefs = random_world(rng, 6, objects)
    posterior = fuse(beliefs, occupancy)
    p = occupancy.fusion_probabilities().reshape(-1)
    footprints = [[set(f.tolist()) for f in b.footprints] for b in beliefs]
    for _ in range(3):
        cells = random_cells(rng, grid)
        for ignore in [(0,), tuple(range(objects))]:
            expected = brute_force_sweep(
                footprints,
                [b.probabilities for b in beliefs],
                p,
                occupancy.effective_prior,
                set(cells.tolist()),
                ignore=ignore,
            )
            assert abs(collision_probability(posterior, cells, ignore_objects=ignore) - expected["contact"]) < 1e-9
    with pytest.raises(InvalidParameterError, match="object index 5"):
        collision_probability(posterior, [0], ignore_objects=[5])


@pytest.mark.parametrize("seed", range(6))
def test_stuff_in_some_cells_only_matches_brute_force(seed):
    rng = np.random.default_rng(1300 + seed)
    objects = 1 + seed % 2
    grid, occupancy, beliefs = random_world(rng, 6, objects)
    posterior = fuse(beliefs, occupancy)
    p = occupancy.fusion_probabilities().reshape(-1)
    footprints = [[set(f.tolist()) for f in b.footprints] for b in beliefs]
    for _ in range(3):
        cells = random_cells(rng, grid)
        stuff = np.flatnonzero(rng.random(grid.num_cells) < 0.5)
        expected = brute_force_sweep(
            footprints,
            [b.probabilities for b in beliefs],
            p,
            occupancy.effective_prior,
            set(cells.tolist()),
            stuff_cells=stuff.tolist(),
        )
        assert abs(collision_probability(posterior, cells, stuff_cells=stuff) - expected["contact"]) < 1e-9
        for i in range(objects):
            assert abs(expected_information_gain(posterior, cells, i, stuff_cells=stuff) - expected["gains"][i]) < 1e-9
        ignored = brute_force_sweep(
            footprints,
            [b.probabilities for b in beliefs],
            p,
            occupancy.effective_prior,
            set(cells.tolist()),
            ignore=(0,),
            stuff_cells=stuff.tolist(),
        )
        assert (
            abs(collision_probability(posterior, cells, ignore_objects=[0], stuff_cells=stuff) - ignored["contact"])
            < 1e-9
        )


def test_the_two_references_agree():
    """The sweep reference enumerates the same model as fusion's reference."""
    rng = np.random.default_rng(3)
    _, occupancy, beliefs = random_world(rng, 6, 2)
    sweep = reference(occupancy, beliefs, [1, 2])
    fusion = brute_force_posterior(
        [[set(f.tolist()) for f in b.footprints] for b in beliefs],
        [b.probabilities for b in beliefs],
        occupancy.fusion_probabilities().reshape(-1),
        occupancy.effective_prior,
    )
    for i in range(2):
        np.testing.assert_allclose(sweep["marginals"][i], fusion["marginals"][i], atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_independent_groups_match_brute_force(seed):
    """Two objects that can never touch are fused apart; the queries multiply their groups exactly."""
    rng = np.random.default_rng(70 + seed)
    grid = VoxelGrid((8, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    occupancy.set_probabilities(rng.uniform(0.05, 0.9, size=8).reshape(grid.shape))
    left = ObjectBelief(
        [segment_footprint(grid, s, 2) for s in range(0, 3)], rng.random(3) + 0.1, labels=[("a", s) for s in range(3)]
    )
    right = ObjectBelief(
        [segment_footprint(grid, s, 1) for s in range(5, 8)] + [np.zeros(0, dtype=np.int64)],
        rng.random(4) + 0.1,
        labels=[("b", 5), ("b", 6), ("c", 7), ("d", 0)],
    )
    posterior = fuse([left, right], occupancy)
    assert sorted(posterior.groups) == [(0,), (1,)]
    for cells in ([1], [3, 6], [0, 4, 7], [2, 5]):
        expected = reference(occupancy, [left, right], cells)
        by_type = reference(occupancy, [left, right], cells, key=type_key)
        assert abs(collision_probability(posterior, cells) - expected["contact"]) < 1e-9
        for i in range(2):
            assert abs(expected_information_gain(posterior, cells, i) - expected["gains"][i]) < 1e-9
            assert abs(expected_information_gain(posterior, cells, i, key=type_key) - by_type["gains"][i]) < 1e-9


def slow_sampled_reference(posterior, cells, index, weights=None):
    """Collision probability and gain from a posterior's sampled group, one sample at a time."""
    (group,) = [g for g in posterior.group_distributions() if g.samples is not None]
    samples = group.samples
    weights = np.full(samples.shape[0], 1.0 / samples.shape[0]) if weights is None else weights / weights.sum()
    cells = set(int(c) for c in cells)
    p = posterior.evidence_grid().fusion_probabilities().reshape(-1)
    cells_free = float(np.prod([1 - p[j] for j in cells]))
    objects = posterior.objects
    sizes = objects[index].probabilities.shape[0]
    table = np.zeros((sizes, 2))
    for sample, weight in zip(samples, weights):
        meets = any(cells & set(objects[i].belief.footprint(int(h)).tolist()) for i, h in zip(group.members, sample))
        free = 0.0 if meets else cells_free
        h = int(sample[group.members.index(index)])
        table[h, 0] += weight * free
        table[h, 1] += weight * (1 - free)
    outer = table.sum(axis=1, keepdims=True) * table.sum(axis=0, keepdims=True)
    positive = table > 0
    return table[:, 1].sum(), float((table[positive] * np.log2(table[positive] / outer[positive])).sum())


def test_sampled_group_uses_its_samples():
    rng = np.random.default_rng(11)
    grid, occupancy, beliefs = random_world(rng, 7, 2, swept=False)
    exact = fuse(beliefs, occupancy)
    sampled = fuse(beliefs, occupancy, max_joint_hypotheses=1, num_joint_samples=300, rng=5)
    assert sampled.sampled_groups == [(0, 1)]
    for cells in ([2], [0, 5], [3, 4, 6]):
        for index in range(2):
            contact, gain = slow_sampled_reference(sampled, cells, index)
            assert abs(collision_probability(sampled, cells) - contact) < 1e-12
            assert abs(expected_information_gain(sampled, cells, index) - gain) < 1e-12
    many = fuse(beliefs, occupancy, max_joint_hypotheses=1, num_joint_samples=400_000, rng=5)
    for cells in ([2], [0, 5]):
        assert abs(collision_probability(many, cells) - collision_probability(exact, cells)) < 0.01
        assert (
            abs(
                expected_information_gain(many, cells, 1, key=type_key)
                - expected_information_gain(exact, cells, 1, key=type_key)
            )
            < 0.01
        )


def test_weighted_samples_are_weighted():
    """A group whose samples carry weights (``sample_weights``) is summed with those weights."""
    rng = np.random.default_rng(12)
    _, occupancy, beliefs = random_world(rng, 7, 2, swept=False)
    sampled = fuse(beliefs, occupancy, max_joint_hypotheses=1, num_joint_samples=200, rng=1)
    (group,) = [g for g in sampled._groups if g.samples is not None]
    weights = rng.random(group.samples.shape[0]) + 0.01
    group.sample_weights = weights
    for cells in ([1], [2, 6]):
        for index in range(2):
            contact, gain = slow_sampled_reference(sampled, cells, index, weights)
            assert abs(collision_probability(sampled, cells) - contact) < 1e-12
            assert abs(expected_information_gain(sampled, cells, index) - gain) < 1e-12
    distributions = sampled.group_distributions()
    assert abs(distributions[0].weights.sum() - 1.0) < 1e-12


def test_cell_probabilities_are_the_fusion_probabilities():
    rng = np.random.default_rng(2)
    grid = VoxelGrid((5, 4, 3), 0.1)
    occupancy = OccupancyGrid(grid, prior=0.4, swept_occupancy=0.01)
    occupancy.set_probabilities(rng.random(grid.shape))
    occupancy.mark_swept(rng.random(grid.shape) < 0.3)
    flat = np.arange(grid.num_cells)
    np.testing.assert_array_equal(cell_probabilities(occupancy, flat), occupancy.fusion_probabilities().reshape(-1))


def test_footprints_meet_matches_set_intersection():
    rng = np.random.default_rng(4)
    footprints = [rng.choice(100, size=int(rng.integers(0, 6)), replace=False) for _ in range(50)]
    belief = ObjectBelief(footprints, np.ones(50))
    for _ in range(5):
        mask = rng.random(100) < 0.1
        expected = [bool(np.any(mask[np.asarray(f, dtype=np.int64)])) for f in belief.footprints]
        np.testing.assert_array_equal(footprints_meet(belief, mask), expected)


def test_empty_cell_set_gives_zero():
    rng = np.random.default_rng(0)
    grid, occupancy, beliefs = random_world(rng, 6, 1)
    posterior = fuse(beliefs, occupancy)
    assert collision_probability(posterior, np.zeros(0, dtype=np.int64)) == 0.0
    assert collision_probability(posterior, np.zeros(grid.shape, dtype=bool)) == 0.0
    assert expected_information_gain(posterior, [], key=type_key) == 0.0


def test_certain_facts_give_certain_answers():
    grid = VoxelGrid((4, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.5)
    occupancy.set_probabilities(np.array([0.5, 0.5, 0.0, 1.0]).reshape(grid.shape))
    belief = ObjectBelief([[0], [1]], [0.5, 0.5], labels=[("a", 0), ("b", 1)])
    posterior = fuse([belief], occupancy)
    assert collision_probability(posterior, [3]) == 1.0
    assert collision_probability(posterior, [2]) == 0.0
    # Contact at cell 0: the object is there (1/2), or it is not and stuff is (1/2 · 1/2).
    assert abs(collision_probability(posterior, [0]) - 0.75) < 1e-12
    # I(type; contact) = H(type) + H(contact) - H(type, contact) = 1 + H(3/4) - H(1/2, 1/4, 1/4).
    h_075 = -(0.75 * np.log2(0.75) + 0.25 * np.log2(0.25))
    assert abs(expected_information_gain(posterior, [0], key=type_key) - (1 + h_075 - 1.5)) < 1e-12
    assert expected_information_gain(posterior, [2]) == 0.0
    assert expected_information_gain(posterior, [3]) == 0.0  # contact is certain: nothing learnt


class TestBadInput:
    @pytest.fixture
    def posterior(self):
        grid, occupancy, beliefs = random_world(np.random.default_rng(1), 6, 2)
        return fuse(beliefs, occupancy)

    def test_mask_of_wrong_shape(self, posterior):
        with pytest.raises(InvalidParameterError, match=r"shape \(6, 1, 1\).*got shape \(5,\)"):
            collision_probability(posterior, np.zeros(5, dtype=bool))

    def test_mask_of_wrong_dtype(self, posterior):
        with pytest.raises(InvalidParameterError, match="float64"):
            collision_probability(posterior, np.zeros((6, 1, 1)))
        with pytest.raises(InvalidParameterError, match="float64"):
            expected_information_gain(posterior, [0.5])

    def test_index_outside_the_grid(self, posterior):
        with pytest.raises(CellOutOfGridError, match="6 is outside the grid"):
            collision_probability(posterior, [1, 6])
        with pytest.raises(CellOutOfGridError, match="-1 is outside the grid"):
            expected_information_gain(posterior, [-1])

    def test_object_index_out_of_range(self, posterior):
        for bad in (2, -1, True, 0.0):
            with pytest.raises(InvalidParameterError, match=f"object index {bad!r}"):
                expected_information_gain(posterior, [1], object=bad)

    def test_ignore_objects_must_be_a_sequence(self, posterior):
        for bad in (0, "0", 1.0):
            with pytest.raises(InvalidParameterError, match="ignore_objects must be a sequence"):
                collision_probability(posterior, [1], ignore_objects=bad)
        with pytest.raises(InvalidParameterError, match="object index True"):
            collision_probability(posterior, [1], ignore_objects=[True])

    def test_key_that_fails_on_a_label(self, posterior):
        def bad_key(label):
            return label[5]

        with pytest.raises(InvalidParameterError, match=r"key failed on label \('L=.*IndexError"):
            expected_information_gain(posterior, [1], key=bad_key)

    def test_unhashable_key_value(self, posterior):
        with pytest.raises(InvalidParameterError, match="key failed on label.*unhashable"):
            expected_information_gain(posterior, [1], key=list)

    def test_boxes_bad_mask(self):
        grid = VoxelGrid((2, 3, 4), 0.5)
        with pytest.raises(InvalidParameterError, match=r"shape \(2, 3, 4\).*got shape \(23,\)"):
            cells_to_boxes(grid, np.zeros(23, dtype=bool))
        with pytest.raises(InvalidParameterError, match="dtype int64"):
            cells_to_boxes(grid, np.zeros((2, 3, 4), dtype=np.int64))
        with pytest.raises(TypeError, match="VoxelGrid"):
            cells_to_boxes("grid", np.zeros((2, 3, 4), dtype=bool))


def rasterise(grid, index_boxes):
    count = np.zeros(grid.shape, dtype=np.int64)
    for (i0, j0, k0), (i1, j1, k1) in index_boxes:
        assert i0 < i1 and j0 < j1 and k0 < k1
        count[i0:i1, j0:j1, k0:k1] += 1
    return count


@pytest.mark.parametrize("seed", range(8))
def test_boxes_are_disjoint_and_cover_the_mask_exactly(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(1, 12, size=3))
    grid = VoxelGrid(shape, 0.05, origin=rng.uniform(-1, 1, size=3))
    density = [0.05, 0.5, 0.95][seed % 3]
    mask = rng.random(shape) < density
    if seed == 7:  # a solid block with a hole becomes few boxes
        mask = np.ones(shape, dtype=bool)
        mask[tuple(n // 2 for n in shape)] = False
    index_boxes = cells_to_index_boxes(grid, mask)
    count = rasterise(grid, index_boxes)
    assert count.max() <= 1  # disjoint
    np.testing.assert_array_equal(count == 1, mask)  # union is exactly the mask
    boxes = cells_to_boxes(grid, mask)
    assert boxes.shape == (index_boxes.shape[0], 2, 3)
    np.testing.assert_allclose(boxes, grid.origin + index_boxes * grid.resolution)
    # Every masked cell's centre lies in exactly one box, and no free cell's centre in any.
    centres = grid.cell_centers().reshape(-1, 3)
    inside = (centres[:, None, :] > boxes[None, :, 0]) & (centres[:, None, :] < boxes[None, :, 1])
    np.testing.assert_array_equal(inside.all(axis=2).sum(axis=1), mask.reshape(-1).astype(int))


def test_boxes_of_a_solid_block_and_of_nothing():
    grid = VoxelGrid((4, 5, 6), 0.1)
    assert cells_to_boxes(grid, np.zeros(grid.shape, dtype=bool)).shape == (0, 2, 3)
    boxes = cells_to_boxes(grid, np.ones(grid.shape, dtype=bool))
    np.testing.assert_allclose(boxes, [[grid.origin, grid.upper]])
