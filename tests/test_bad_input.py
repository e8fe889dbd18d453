"""Every bad input raises a specific exception naming the value, and changes no state."""

import numpy as np
import pytest

from drake_belief import (
    DrakeBeliefError,
    FootprintOutOfGridError,
    InconsistentEvidenceError,
    InvalidGeometryError,
    InvalidGridError,
    InvalidHypothesesError,
    InvalidProbabilityError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    box_footprint,
    fuse,
    segment_footprint,
)


def state_of(occupancy):
    return occupancy.log_odds.copy(), occupancy.observed.copy(), occupancy.swept.copy()


def assert_unchanged(occupancy, before):
    for array, saved in zip(state_of(occupancy), before):
        np.testing.assert_array_equal(array, saved)


@pytest.fixture
def world():
    grid = VoxelGrid((10, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    p = np.full(grid.shape, 0.3)
    p[2] = 0.1
    occupancy.set_probabilities(p)
    return grid, occupancy


@pytest.mark.parametrize("bad, text", [(1.5, "1.5"), (-0.2, "-0.2"), (np.nan, "nan")])
def test_probabilities_outside_unit_interval_are_rejected_and_change_nothing(world, bad, text):
    grid, occupancy = world
    before = state_of(occupancy)
    p = np.full(grid.shape, 0.5)
    p[7] = bad
    with pytest.raises(InvalidProbabilityError, match=text) as info:
        occupancy.set_probabilities(p)
    assert isinstance(info.value, ValueError)
    assert "(7, 0, 0)" in str(info.value)
    assert_unchanged(occupancy, before)


def test_probabilities_of_wrong_shape_are_rejected(world):
    grid, occupancy = world
    before = state_of(occupancy)
    with pytest.raises(InvalidProbabilityError, match=r"\(10, 1, 1\).*\(10,\)"):
        occupancy.set_probabilities(np.full(10, 0.5))
    assert_unchanged(occupancy, before)


@pytest.mark.parametrize("prior", [0.0, 1.0, np.nan, -1.0, "half"])
def test_prior_of_zero_or_one_is_rejected(prior):
    with pytest.raises(InvalidProbabilityError, match=str(prior) if prior != "half" else "half"):
        OccupancyGrid(VoxelGrid((3, 1, 1), 1.0), prior=prior)


@pytest.mark.parametrize(
    "shape, resolution, origin, text",
    [
        ((0, 1, 1), 1.0, (0, 0, 0), "zero cells"),
        ((3, 1), 1.0, (0, 0, 0), "three entries"),
        ((3, 1, 1), 0.0, (0, 0, 0), "resolution"),
        ((3, 1, 1), -0.1, (0, 0, 0), "-0.1"),
        ((3, 1, 1), np.inf, (0, 0, 0), "inf"),
        ((3, 1, 1), 1.0, (0, np.nan, 0), "origin"),
        ((2.5, 1, 1), 1.0, (0, 0, 0), "2.5"),
    ],
)
def test_bad_grids_are_rejected(shape, resolution, origin, text):
    with pytest.raises(InvalidGridError, match=text) as info:
        VoxelGrid(shape, resolution, origin)
    assert isinstance(info.value, ValueError)


def test_footprint_outside_grid_is_rejected_by_fuse_and_constructor(world):
    grid, occupancy = world
    belief = ObjectBelief([np.array([8, 9, 10])], [1.0], name="mug")
    with pytest.raises(FootprintOutOfGridError, match=r"10 .*'mug'|'mug'.* 10 ") as info:
        fuse([belief], occupancy)
    assert isinstance(info.value, ValueError)
    with pytest.raises(FootprintOutOfGridError, match="10"):
        ObjectBelief([np.array([10])], [1.0], grid=grid)
    with pytest.raises(FootprintOutOfGridError, match="-1"):
        ObjectBelief([np.array([-1, 2])], [1.0])
    with pytest.raises(FootprintOutOfGridError, match="float"):
        ObjectBelief([np.array([1.0, 2.0])], [1.0])


@pytest.mark.parametrize(
    "probabilities, text",
    [
        ([0.5, -0.1], "-0.1"),
        ([0.5, np.nan], "NaN"),
        ([0.0, 0.0], "all zero"),
        ([1.0], "1 entries"),
        ([1, np.inf], "inf"),
    ],
)
def test_bad_hypothesis_probabilities_are_rejected(probabilities, text):
    with pytest.raises(InvalidHypothesesError, match=text) as info:
        ObjectBelief([np.array([1]), np.array([2])], probabilities)
    assert isinstance(info.value, ValueError)


def test_labels_of_wrong_length_are_rejected():
    with pytest.raises(InvalidHypothesesError, match="labels has 1 entries for 2"):
        ObjectBelief([np.array([1]), np.array([2])], [1, 1], labels=["a"])


def test_inconsistent_evidence_names_the_objects(world):
    grid, occupancy = world
    p = np.full(grid.shape, 0.3)
    p[4] = 0.0  # seen certainly free
    occupancy.set_probabilities(p)
    ruled_out = ObjectBelief([segment_footprint(grid, s, 3) for s in (2, 3, 4)], [1, 1, 1], name="train")
    with pytest.raises(InconsistentEvidenceError, match="'train'") as info:
        fuse([ruled_out], occupancy)
    assert info.value.object_indices == (0,)
    assert info.value.object_names == ("train",)
    # Two objects that fit only on top of each other: the group is named.
    a = ObjectBelief([segment_footprint(grid, 6, 2)], [1.0], name="a")
    b = ObjectBelief([segment_footprint(grid, 7, 2)], [1.0], name="b")
    with pytest.raises(InconsistentEvidenceError, match="'a'.*'b'") as info:
        fuse([a, b], occupancy)
    assert info.value.object_indices == (0, 1)
    with pytest.raises(InconsistentEvidenceError, match="'a'.*'b'"):
        fuse([a, b], occupancy, max_joint_hypotheses=1, num_joint_samples=10, rng=0)


def test_bad_state_masks_are_rejected_and_change_nothing(world):
    grid, occupancy = world
    occupancy.mark_swept(np.arange(10).reshape(grid.shape) == 3)
    before = state_of(occupancy)
    calls = [
        (lambda: occupancy.mark_swept(np.zeros(grid.shape, dtype=np.int8)), "bool"),
        (lambda: occupancy.mark_swept(np.zeros(3, dtype=bool)), r"\(3,\)"),
        (lambda: occupancy.set_swept(np.zeros(grid.shape, dtype=float)), "float64"),
        (lambda: occupancy.set_log_odds(np.full(grid.shape, np.nan)), "NaN"),
        (lambda: occupancy.set_probabilities(np.full(grid.shape, 0.5), observed=np.ones(4, dtype=bool)), r"\(4,\)"),
        (lambda: occupancy.set_log_odds(np.zeros(grid.shape), observed=np.ones(grid.shape)), "bool"),
    ]
    for call, text in calls:
        with pytest.raises(ValueError, match=text) as info:
            call()
        assert isinstance(info.value, DrakeBeliefError)
        assert_unchanged(occupancy, before)


def test_bad_shapes_raise_geometry_errors():
    grid = VoxelGrid((4, 4, 4), 0.1)
    with pytest.raises(InvalidGeometryError, match="-0.1"):
        box_footprint(grid, [0.1, -0.1, 0.1])
    with pytest.raises(InvalidGeometryError, match="4x4"):
        box_footprint(grid, [0.1, 0.1, 0.1], np.eye(3))


def test_state_views_are_read_only(world):
    _, occupancy = world
    with pytest.raises(ValueError):
        occupancy.log_odds[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        occupancy.observed[0, 0, 0] = True
