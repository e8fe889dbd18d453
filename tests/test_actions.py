"""The library's action-choice rule, key coverage, hand orientation, hand capsule cells and sight lines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_reference import segment_crosses_box
from pydrake.math import RotationMatrix

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief.errors import InvalidParameterError
from drake_belief.systems import (
    ActionChoice,
    capsule_swept_cells,
    choose_action,
    class_coverage,
    hand_rotation,
    key_coverage,
)
from drake_belief.systems.scenes.panda import PANDA_HAND_HALF_SEGMENT, PANDA_HAND_RADIUS
from drake_belief.systems.scenes.train_actions import blocked_sight_lines


# -- choose_action -------------------------------------------------------------------------------------------------
def test_choose_action_takes_the_most_bits_per_second():
    choice = choose_action({"look": 0.0, "board": 0.9, "sweep": 0.8}, {"look": 2.0, "board": 3.0, "sweep": 2.0})
    assert isinstance(choice, ActionChoice)
    assert choice.action == "sweep"
    assert choice.rates == pytest.approx({"look": 0.0, "board": 0.3, "sweep": 0.4})
    assert choice.reason.startswith("look: 0.000 bit in 2.0 s = 0.000 bit/s, board: 0.900 bit in 3.0 s")
    assert choice.as_dict()["bits_per_second"] == choice.rates


def test_choose_action_ties_go_past_the_fallback_and_nothing_gained_is_the_fallback():
    assert choose_action({"look": 1.0, "board": 1.0}, {"look": 1.0, "board": 1.0}, fallback="look").action == "board"
    assert choose_action({"board": 1.0, "sweep": 2.0}, {"board": 1.0, "sweep": 2.0}).action == "sweep"  # first best
    nothing = choose_action({"board": 0.0, "look": 0.0}, {"board": 3.0, "look": 2.0}, fallback="look")
    assert nothing.action == "look"
    noted = choose_action({"a": 1.0}, {"a": 2.0}, notes={"a": " (note)"})
    assert noted.reason == "a: 1.000 bit in 2.0 s = 0.500 bit/s (note)"


@pytest.mark.parametrize(
    "gains, durations, fallback, match",
    [
        ({}, {}, None, "at least one"),
        ({"a": 1.0}, {"b": 1.0}, None, "same actions"),
        ({"a": 1.0}, {"a": 1.0}, "c", "'c'"),
        ({"a": -0.5}, {"a": 1.0}, None, "-0.5"),
        ({"a": float("nan")}, {"a": 1.0}, None, "nan"),
        ({"a": 1.0}, {"a": 0.0}, None, "0.0"),
        ({"a": 1.0}, {"a": float("inf")}, None, "inf"),
    ],
)
def test_choose_action_bad_input(gains, durations, fallback, match):
    with pytest.raises(InvalidParameterError, match=match):
        choose_action(gains, durations, fallback=fallback)


# -- key_coverage ----------------------------------------------------------------------------------------------------
def test_key_coverage_is_class_coverage_indexed_by_the_keys_value():
    grid = VoxelGrid((10, 1, 1), 1.0, (0.0, 0.0, 0.0))
    footprints = [np.array([5, 6]), np.array([0, 1]), np.array([1, 2, 3]), np.array([6])]
    labels = [(1, 0), (0, 1), (0, 2), (1, 3)]  # type 1 occurs first
    belief = ObjectBelief(footprints, [0.1, 0.2, 0.3, 0.4], labels=labels, name="thing")
    posterior = fuse([belief], OccupancyGrid(grid, 0.5))
    _, coverage = class_coverage(posterior, 0, lambda label: label[0])
    by_value = key_coverage(posterior, 0, lambda label: label[0], [0, 1, 2])
    np.testing.assert_allclose(by_value[0], coverage[1])
    np.testing.assert_allclose(by_value[1], coverage[0])
    np.testing.assert_array_equal(by_value[2], 0.0)  # no hypothesis has key 2
    np.testing.assert_allclose(by_value[0][[0, 1, 2, 3]], [0.4, 1.0, 0.6, 0.6])


# -- the hand ----------------------------------------------------------------------------------------------------
def test_hand_rotation_points_down_and_turns_about_the_worlds_z():
    down = np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    np.testing.assert_array_equal(hand_rotation().matrix(), down)
    along_x = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(hand_rotation(-0.5 * math.pi).matrix(), along_x, atol=1e-15)
    for yaw in (0.3, -1.2, 2.5):
        R = hand_rotation(yaw).matrix()
        expected = RotationMatrix.MakeZRotation(yaw).multiply(RotationMatrix(down)).matrix()
        np.testing.assert_allclose(R, expected, atol=1e-15)
        np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-15)  # the hand's z axis points down
        np.testing.assert_allclose(R[:, 1], [-math.sin(yaw), math.cos(yaw), 0.0], atol=1e-15)


@pytest.mark.parametrize("yaw", [float("nan"), float("inf"), "1", True, None])
def test_hand_rotation_bad_yaw(yaw):
    with pytest.raises(InvalidParameterError, match="yaw"):
        hand_rotation(yaw)


def test_capsule_cells_against_brute_force_distances():
    grid = VoxelGrid((20, 20, 10), 0.02, (0.0, 0.0, 0.0))
    rng = np.random.default_rng(3)
    centres = rng.uniform([0.1, 0.1, 0.05], [0.3, 0.3, 0.15], (3, 3))
    axis = np.array([math.cos(0.4), math.sin(0.4), 0.0])
    capsule = {"radius": PANDA_HAND_RADIUS, "half_segment": PANDA_HAND_HALF_SEGMENT}
    inside = capsule_swept_cells(grid, centres, axis, **capsule)
    touched = capsule_swept_cells(grid, centres, axis, touched=True, **capsule)
    assert inside.size > 0 and set(inside.tolist()) < set(touched.tolist())
    points = grid.cell_centers().reshape(-1, 3)
    half_diagonal = 0.5 * math.sqrt(3.0) * grid.resolution
    for cells, radius in ((inside, PANDA_HAND_RADIUS - half_diagonal), (touched, PANDA_HAND_RADIUS + half_diagonal)):
        distance = np.full(grid.num_cells, np.inf)
        for centre in centres:  # distance to the segment, by sampling it every 1.5 mm
            segment = centre + np.linspace(-PANDA_HAND_HALF_SEGMENT, PANDA_HAND_HALF_SEGMENT, 101)[:, None] * axis
            distance = np.minimum(distance, np.linalg.norm(points[:, None, :] - segment[None], axis=2).min(axis=1))
        expected = np.flatnonzero(distance <= radius)
        # Sampling the segment every 1.5 mm over-estimates a distance by at most 0.75 mm: compare off the margin.
        margin = np.abs(distance - radius) > 1e-3
        assert set(cells.tolist()) & set(np.flatnonzero(margin)) == set(expected.tolist()) & set(np.flatnonzero(margin))


def test_capsule_cells_bad_input():
    grid = VoxelGrid((4, 4, 4), 0.02, (0.0, 0.0, 0.0))
    with pytest.raises(InvalidParameterError, match="centres"):
        capsule_swept_cells(grid, np.zeros((2, 2)), np.array([1.0, 0.0, 0.0]), radius=0.05, half_segment=0.07)
    with pytest.raises(InvalidParameterError, match="axis"):
        capsule_swept_cells(grid, np.zeros((1, 3)), np.array([2.0, 0.0, 0.0]), radius=0.05, half_segment=0.07)
    for radius, half_segment, name in ((0.0, 0.07, "radius"), (np.nan, 0.07, "radius"), (0.05, -0.01, "half_segment")):
        with pytest.raises(InvalidParameterError, match=f"{name} must be"):
            capsule_swept_cells(
                grid, np.zeros((1, 3)), np.array([1.0, 0.0, 0.0]), radius=radius, half_segment=half_segment
            )


# -- sight lines ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_blocked_sight_lines_against_exact_segment_box_intersection(seed):
    """The traversal against a brute-force reference: every blocking cell's box against every segment."""
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((8, 7, 5), 0.1, (0.0, 0.0, 0.0))
    eye = rng.uniform([-0.5, -0.5, -0.2], [1.3, 1.2, 0.7])
    blocking = rng.random(grid.num_cells) < 0.15
    cells = rng.choice(grid.num_cells, size=60, replace=False)
    blocked = blocked_sight_lines(grid, eye, cells, blocking)
    centres = grid.flat_cell_center(np.arange(grid.num_cells))
    resolution = grid.resolution
    compared = 0
    for k, cell in enumerate(cells):
        target = centres[cell]
        lengths = [
            segment_crosses_box(eye, target, centres[j] - resolution / 2, centres[j] + resolution / 2)
            for j in np.flatnonzero(blocking)
            if j != cell
        ]
        if any(0.0 < length < 1e-9 for length in lengths):
            continue  # grazes a corner: the reference cannot say
        compared += 1
        assert blocked[k] == any(length > 0.0 for length in lengths), (seed, cell)
    assert compared > 50
    assert blocked.any() and not blocked.all()


def test_blocked_sight_lines_with_no_cells_and_the_target_never_blocks_itself():
    grid = VoxelGrid((5, 1, 1), 1.0, (0.0, 0.0, 0.0))
    assert blocked_sight_lines(grid, (-1.0, 0.5, 0.5), np.zeros(0, dtype=np.int64), np.ones(5, bool)).size == 0
    blocking = np.zeros(5, bool)
    blocking[[2, 3]] = True
    np.testing.assert_array_equal(
        blocked_sight_lines(grid, (-1.0, 0.5, 0.5), np.arange(5), blocking), [False, False, False, True, True]
    )
