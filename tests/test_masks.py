"""One rule for cell sets across the API: a bool array is a mask, an integer 1-D array is flat indices.

Every function that takes cells reads them through ``drake_belief.voxel_grid.cell_indices`` /
``cell_mask``. An integer array of the grid's shape (a 0/1 mask in uint8, say) used to be read as the
index list {0, 1}; now it is refused by name. A bool mask (of the grid's shape or flat) and the
equivalent flat indices give identical results everywhere.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import (
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    cells_to_boxes,
    collision_probability,
    expected_information_gain,
    fuse,
)
from drake_belief.errors import CellOutOfGridError, InvalidGeometryError, InvalidParameterError
from drake_belief.footprints import union_footprint
from drake_belief.planning import cells_to_index_boxes, flat_cells
from drake_belief.voxel_grid import cell_indices, cell_mask

GRID = VoxelGrid((4, 3, 5), 0.1)


def random_mask(rng, fraction=0.3):
    mask = rng.random(GRID.shape) < fraction
    mask.reshape(-1)[0] = False  # so that the misreading {0, 1} is never the right answer by chance
    mask.reshape(-1)[1] = False
    mask.reshape(-1)[7] = True
    return mask


def forms(mask):
    """The equivalent spellings of one cell set: grid-shaped mask, flat mask, flat indices, shuffled list."""
    flat = np.flatnonzero(mask)
    shuffled = np.concatenate([flat, flat[:2]])[::-1]  # duplicates and any order count once
    return {
        "mask": mask,
        "flat mask": mask.reshape(-1).copy(),
        "indices": flat,
        "int32 list": [int(v) for v in shuffled.astype(np.int32)],
        "uint64 indices": flat.astype(np.uint64),
    }


def uint8_masks(mask):
    """Grid-shaped integer 0/1 arrays: each must be refused, never read as flat indices."""
    return [mask.astype(np.uint8), mask.astype(np.int64), np.zeros(GRID.shape, dtype=np.uint8)]


@pytest.fixture(scope="module")
def world():
    rng = np.random.default_rng(3)
    occupancy = OccupancyGrid(GRID, prior=0.3)
    observed = rng.random(GRID.shape) < 0.6
    occupancy.set_probabilities(np.where(observed, rng.uniform(0.05, 0.95, GRID.shape), 0.3), observed)
    beliefs = []
    for name in ("a", "b"):
        footprints = [rng.choice(GRID.num_cells, size=int(rng.integers(1, 6)), replace=False) for _ in range(8)]
        beliefs.append(ObjectBelief(footprints, rng.random(8) + 0.1, name=name))
    return occupancy, beliefs, fuse(beliefs, occupancy)


# -- the rule itself --------------------------------------------------------------------------------------------


def test_every_form_of_one_set_is_the_same_set():
    mask = random_mask(np.random.default_rng(0))
    for label, cells in forms(mask).items():
        np.testing.assert_array_equal(cell_indices(GRID, cells), np.flatnonzero(mask), err_msg=label)
        np.testing.assert_array_equal(cell_mask(GRID, cells), mask, err_msg=label)
    assert cell_indices(GRID, []).shape == (0,)
    assert not cell_mask(GRID, []).any()
    assert cell_indices(GRID, np.int64(5)).tolist() == [5]


def test_the_mask_returned_is_a_new_array():
    mask = random_mask(np.random.default_rng(1))
    result = cell_mask(GRID, mask)
    assert result is not mask and not np.shares_memory(result, mask) and result.flags.c_contiguous


@pytest.mark.parametrize(
    "cells, match",
    [
        (np.zeros(GRID.shape, dtype=np.uint8), r"integer array \(dtype uint8\) of the grid's shape.*astype\(bool\)"),
        (np.ones(GRID.shape, dtype=np.int64), r"dtype int64.*np.flatnonzero"),
        (np.zeros((5, 3), dtype=np.int64), r"must be 1-D, got shape \(5, 3\)"),
        (np.zeros((4, 3), dtype=bool), r"grid's shape \(4, 3, 5\).*got shape \(4, 3\)"),
        (np.zeros(59, dtype=bool), r"got shape \(59,\)"),
        (np.array([0.0, 1.0]), "dtype float64"),
        (np.array(["a"]), "dtype <U1"),
        ([[1, 2], [3]], "cell set"),
        (np.True_, r"got shape \(\)"),
    ],
)
def test_what_the_rule_refuses(cells, match):
    with pytest.raises(InvalidParameterError, match=match):
        cell_indices(GRID, cells)
    with pytest.raises(InvalidParameterError, match=match):
        cell_mask(GRID, cells)


def test_indices_outside_the_grid_are_named_as_given():
    with pytest.raises(CellOutOfGridError, match="cells flat index 60 is outside"):
        cell_indices(GRID, [3, 60])
    with pytest.raises(CellOutOfGridError, match="18446744073709551615 is outside"):  # not wrapped to -1
        cell_indices(GRID, np.array([2**64 - 1], dtype=np.uint64))
    with pytest.raises(CellOutOfGridError, match="-1 is outside"):
        cell_mask(GRID, [-1])


# -- every function that takes cells follows it ----------------------------------------------------------------


def test_planning_queries(world):
    _, _, posterior = world
    rng = np.random.default_rng(4)
    for _ in range(4):
        mask, stuff = random_mask(rng), random_mask(rng, 0.5)
        expected = collision_probability(posterior, mask, stuff_cells=stuff)
        gain = expected_information_gain(posterior, mask, 1, stuff_cells=stuff)
        assert 0.0 < expected < 1.0
        for cells in forms(mask).values():
            for stuff_cells in forms(stuff).values():
                assert collision_probability(posterior, cells, stuff_cells=stuff_cells) == expected
                assert expected_information_gain(posterior, cells, 1, stuff_cells=stuff_cells) == gain
            assert collision_probability(posterior, cells, ignore_objects=[0]) == collision_probability(
                posterior, mask, ignore_objects=[0]
            )
        np.testing.assert_array_equal(flat_cells(GRID, mask), np.flatnonzero(mask))
        for bad in uint8_masks(mask):
            calls = [
                (collision_probability, (posterior, bad), {}),
                (collision_probability, (posterior, mask), {"stuff_cells": bad}),
                (expected_information_gain, (posterior, bad, 0), {}),
                (expected_information_gain, (posterior, mask, 0), {"stuff_cells": bad}),
                (flat_cells, (GRID, bad), {}),
            ]
            for function, args, kwargs in calls:
                with pytest.raises(InvalidParameterError, match="grid's shape"):
                    function(*args, **kwargs)


def test_boxes():
    rng = np.random.default_rng(5)
    mask = random_mask(rng, 0.5)
    expected = cells_to_boxes(GRID, mask)
    for cells in forms(mask).values():
        np.testing.assert_array_equal(cells_to_boxes(GRID, cells), expected)
        np.testing.assert_array_equal(cells_to_index_boxes(GRID, cells), cells_to_index_boxes(GRID, mask))
    for bad in uint8_masks(mask):
        with pytest.raises(InvalidParameterError, match="grid's shape"):
            cells_to_boxes(GRID, bad)


def grid_state(occupancy):
    return occupancy.log_odds.copy(), occupancy.observed.copy(), occupancy.swept.copy()


def assert_same_state(a, b):
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "method", ["integrate_hits", "integrate_misses", "integrate_contacts", "mark_swept", "set_swept"]
)
def test_grid_updates(world, method):
    occupancy, _, _ = world
    rng = np.random.default_rng(6)
    mask = random_mask(rng)
    start = occupancy.copy()
    start.mark_swept(random_mask(rng, 0.5))
    reference = start.copy()
    getattr(reference, method)(mask)
    for cells in forms(mask).values():
        other = start.copy()
        getattr(other, method)(cells)
        assert_same_state(grid_state(other), grid_state(reference))
    for bad in uint8_masks(mask):
        other = start.copy()
        state, before = other.state_id, grid_state(other)
        with pytest.raises(InvalidParameterError, match="grid's shape"):
            getattr(other, method)(bad)
        assert other.state_id == state
        assert_same_state(grid_state(other), before)


def test_observed_of_set_log_odds_and_set_probabilities():
    rng = np.random.default_rng(7)
    mask = random_mask(rng)
    values = rng.uniform(0.1, 0.9, GRID.shape)
    reference = OccupancyGrid(GRID, prior=0.4)
    reference.set_probabilities(values, observed=mask)
    for cells in forms(mask).values():
        other = OccupancyGrid(GRID, prior=0.4)
        other.set_probabilities(values, observed=cells)
        assert_same_state(grid_state(other), grid_state(reference))
        other.set_log_odds(reference.log_odds, observed=cells)
        assert_same_state(grid_state(other), grid_state(reference))
    for bad in uint8_masks(mask):
        with pytest.raises(InvalidParameterError, match="grid's shape"):
            reference.set_log_odds(reference.log_odds, observed=bad)


def test_fuse_robot_cells(world):
    occupancy, beliefs, _ = world
    mask = random_mask(np.random.default_rng(8), 0.1)
    expected = fuse(beliefs, occupancy, robot_cells=mask)
    for cells in forms(mask).values():
        posterior = fuse(beliefs, occupancy, robot_cells=cells)
        np.testing.assert_array_equal(posterior.robot_cells, mask)
        np.testing.assert_array_equal(posterior.occupancy, expected.occupancy)
    for bad in uint8_masks(mask):
        with pytest.raises(InvalidParameterError, match="robot_cells is an integer array"):
            fuse(beliefs, occupancy, robot_cells=bad)


def test_footprints_and_grid_indices_take_flat_indices_only():
    mask = random_mask(np.random.default_rng(9))
    assert union_footprint(np.flatnonzero(mask), [2, 3]).tolist() == sorted({*np.flatnonzero(mask), 2, 3})
    with pytest.raises(InvalidGeometryError, match=r"1-D flat cell indices, got an array of shape \(4, 3, 5\)"):
        union_footprint(mask.astype(np.uint8))
    with pytest.raises(CellOutOfGridError, match=r"1-D array of flat indices.*shape \(2, 1\)"):
        GRID.grid_index(np.array([[1], [2]]))
    with pytest.raises(CellOutOfGridError, match="1-D"):
        ObjectBelief([mask.astype(np.int64)], [1.0], grid=GRID)


def test_belief_planning_model_refuses_an_integer_mask_before_drake():
    """Its mask goes through cells_to_boxes (tested above with every form), before any Drake call."""
    from drake_belief.systems import BuildBeliefPlanningModel

    mask = random_mask(np.random.default_rng(10))
    with pytest.raises(InvalidParameterError, match="mask is an integer array"):  # before Drake sees anything
        BuildBeliefPlanningModel(lambda plant: [], grid=GRID, mask=mask.astype(np.uint8))
