"""The Drake side of reliability: bad motions and planning-model numbers get named errors before Drake aborts,
misused planning arguments are named, and merged belief boxes give the checker the same answers.

A failed DRAKE_DEMAND reaches Python as ``SystemExit`` (and ends a script): each case here asserts that the
named error comes first, so on code that lets the value through the test fails with ``SystemExit``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import (
    InvalidParameterError,
    InvalidTypeError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    fuse,
)
from drake_belief.systems import hand_rotation
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.motion_risk import motion_collision_probability
from drake_belief.systems.planning import AddBoxObstacles, BuildBeliefPlanningModel, belief_obstacle_mask, merge_boxes
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, AddPanda
from drake_belief.systems.sweep import hand_ik
from drake_belief.systems.sweep_candidates import class_coverage

HOME = PANDA_HOME_POSITIONS


@pytest.fixture(scope="module")
def panda(panda_robot_diagram):
    return panda_robot_diagram


@pytest.fixture(scope="module")
def query(panda):
    diagram, instance = panda
    return RobotCellQuery(diagram, [instance], VoxelGrid((15, 20, 20), 0.04, (0.1, -0.4, 0.0)))


@pytest.fixture(scope="module")
def posterior(query):
    occupancy = OccupancyGrid(query.grid, prior=0.5)
    belief = ObjectBelief([np.array([0, 1]), np.array([5])], [0.5, 0.5], name="thing")
    return fuse([belief], occupancy)


def line(start, end):
    return PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.column_stack([start, end]))


# -- process exits: non-finite trajectories --------------------------------------------------------


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_trajectory_with_a_non_finite_knot_is_named_before_drake(query, posterior, bad):
    end = HOME.copy()
    end[2] = bad
    with pytest.raises(InvalidParameterError, match=r"the trajectory must be finite: joint 'panda_joint3' is"):
        query.motion_cells(line(HOME, end))
    with pytest.raises(InvalidParameterError, match="must be finite"):
        motion_collision_probability(posterior, query, line(HOME, end))
    # A bad knot in the middle of a longer trajectory too.
    knots = np.column_stack([HOME, HOME, end])
    with pytest.raises(InvalidParameterError, match=r"at t = 1\.0"):
        query.motion_cells(PiecewisePolynomial.FirstOrderHold([0.0, 1.0, 2.0], knots))


def test_an_empty_motion_is_named(query):
    with pytest.raises(InvalidParameterError, match=r"at least one configuration, got shape \(0, 9\)"):
        query.motion_cells(np.zeros((0, 9)))
    with pytest.raises(InvalidParameterError, match="at least one configuration"):
        query.cells_at(np.zeros((0, 9)))


def test_cells_at_takes_one_configuration(query):
    with pytest.raises(InvalidParameterError, match=r"q must be one configuration, got shape \(2, 9\)"):
        query.cells_at(np.stack([HOME, HOME]))


# -- joint limits and the sample count ------------------------------------------------------------


def test_a_configuration_outside_the_joint_limits_is_named(query, panda):
    plant = panda[0].plant()
    far = HOME.copy()
    far[0] = 1e6
    with pytest.raises(InvalidParameterError, match=r"joint 'panda_joint1' is 1000000\.0 in configuration 1, outside"):
        query.motion_cells([HOME, far])
    with pytest.raises(InvalidParameterError, match=r"joint 'panda_joint1' is 1000000\.0 at t = 1\.0, outside"):
        query.motion_cells(line(HOME, far))
    with pytest.raises(InvalidParameterError, match="panda_joint1"):
        query.cells_at(far)
    # Within the stated tolerance of a limit is accepted; beyond it is not.
    upper = plant.GetPositionUpperLimits()
    at_limit = HOME.copy()
    at_limit[0] = upper[0] + 0.5e-6
    query.cells_at(at_limit)
    at_limit[0] = upper[0] + 1e-5
    with pytest.raises(InvalidParameterError, match="outside its limits"):
        query.cells_at(at_limit)


def test_a_motion_needing_too_many_samples_is_named_before_allocating(panda):
    """With the limit check off, a configuration a million radians away asks for ~10^10 samples: named, at once."""
    diagram, instance = panda
    grid = VoxelGrid((15, 20, 20), 0.04, (0.1, -0.4, 0.0))
    unlimited = RobotCellQuery(diagram, [instance], grid, joint_limit_tolerance=math.inf)
    far = HOME.copy()
    far[0] = 1e6
    with pytest.raises(InvalidParameterError, match=r"would need [0-9.e+]+ samples .* max_samples = 50000"):
        unlimited.motion_cells([HOME, far])
    # An ordinary motion past a small bound, and the bound's own checks.
    small = RobotCellQuery(diagram, [instance], grid, max_samples=5)
    end = HOME.copy()
    end[[0, 1, 3]] += [0.3, 0.35, 0.4]
    with pytest.raises(InvalidParameterError, match="max_samples = 5"):
        small.motion_cells(line(HOME, end))
    for bad in (0, -1, 2.5, True, "10"):
        with pytest.raises(InvalidParameterError, match="max_samples must be a positive integer"):
            RobotCellQuery(diagram, [instance], grid, max_samples=bad)
    for bad in (-1e-3, float("nan"), "a"):
        with pytest.raises(InvalidParameterError, match="joint_limit_tolerance"):
            RobotCellQuery(diagram, [instance], grid, joint_limit_tolerance=bad)


# -- process exits: the planning model's numbers --------------------------------------------------


def add_panda(plant):
    return [AddPanda(plant, visuals="none")]


@pytest.mark.parametrize(
    "corner, value",
    [((0, 1, 0), np.inf), ((0, 0, 2), -np.inf), ((0, 1, 1), np.nan), ((0, 1, 2), 0.0)],
)
def test_a_bad_box_is_named_before_drakes_box(corner, value):
    boxes = np.array([[[0.5, 0.5, 0.5], [0.6, 0.6, 0.6]]])
    boxes[corner] = value
    with pytest.raises(InvalidParameterError, match=r"boxes\[0\] has a"):
        BuildBeliefPlanningModel(add_panda, boxes=boxes)
    builder = RobotDiagramBuilder(0.0)
    with pytest.raises(InvalidParameterError, match=r"boxes\[0\] has a"):
        AddBoxObstacles(builder.plant(), boxes)


@pytest.mark.parametrize(
    "name, value",
    [
        ("edge_step_size", 0.0),
        ("edge_step_size", -0.1),
        ("edge_step_size", np.nan),
        ("edge_step_size", np.inf),
        ("edge_step_size", True),
        ("edge_step_size", "0.05"),
        ("env_collision_padding", np.nan),
        ("env_collision_padding", np.inf),
        ("self_collision_padding", -np.inf),
        ("self_collision_padding", None),
    ],
)
def test_bad_checker_numbers_are_named_before_drake(name, value):
    boxes = np.array([[[0.5, 0.5, 0.5], [0.6, 0.6, 0.6]]])
    with pytest.raises(InvalidParameterError, match=f"{name} must be"):
        BuildBeliefPlanningModel(add_panda, boxes=boxes, **{name: value})


def test_bad_planning_model_arguments_are_named():
    boxes = np.array([[[0.5, 0.5, 0.5], [0.6, 0.6, 0.6]]])
    with pytest.raises(InvalidTypeError, match="add_robot must be a function"):
        BuildBeliefPlanningModel("panda", boxes=boxes)  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidParameterError, match="add_robot returned no model instance"):
        BuildBeliefPlanningModel(lambda plant: [], boxes=boxes)
    with pytest.raises(InvalidParameterError, match=r"shape \(N, 2, 3\)"):
        BuildBeliefPlanningModel(add_panda, boxes=np.zeros((2, 3)))
    with pytest.raises(InvalidParameterError, match="merge must be a bool"):
        BuildBeliefPlanningModel(add_panda, boxes=boxes, merge="no")  # pyright: ignore[reportArgumentType]
    builder = RobotDiagramBuilder(0.0)
    with pytest.raises(InvalidParameterError, match="color must be None or 4 numbers"):
        AddBoxObstacles(builder.plant(), boxes, color=(1.0, np.nan, 0.0, 1.0))
    builder.plant().Finalize()
    with pytest.raises(InvalidParameterError, match="register belief boxes before Finalize"):
        AddBoxObstacles(builder.plant(), boxes)


def test_hand_ik_refuses_non_finite_targets(panda):
    plant = panda[0].plant()
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName("panda_hand")
    with pytest.raises(InvalidParameterError, match="position must be 3 finite numbers"):
        hand_ik(plant, context, frame, hand_rotation(), (0.4, np.nan, 0.3), HOME)
    with pytest.raises(InvalidParameterError, match="q_guess must be 9 finite numbers"):
        hand_ik(plant, context, frame, hand_rotation(), (0.4, 0.0, 0.3), HOME[:7])
    with pytest.raises(InvalidParameterError, match="tolerance must be"):
        hand_ik(plant, context, frame, hand_rotation(), (0.4, 0.0, 0.3), HOME, tolerance=np.inf)


# -- messages: misused planning wrappers ----------------------------------------------------------


@pytest.mark.parametrize("ignore", [0, "0", None, [3], [True], [0.0]])
def test_bad_ignore_objects_are_named(query, posterior, ignore):
    with pytest.raises(InvalidParameterError, match="ignore_objects must be a sequence|object index"):
        motion_collision_probability(posterior, query, [HOME], ignore_objects=ignore)


def test_motion_collision_probability_names_bad_arguments(query, posterior):
    assert motion_collision_probability(posterior, query, [HOME], ignore_objects=[0]) >= 0.0
    with pytest.raises(InvalidTypeError, match="posterior must be a fused Posterior, got str"):
        motion_collision_probability("posterior", query, [HOME])  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidTypeError, match="query must be a RobotCellQuery"):
        motion_collision_probability(posterior, None, [HOME])  # pyright: ignore[reportArgumentType]
    other = fuse([ObjectBelief([np.array([0])], [1.0])], OccupancyGrid(VoxelGrid((4, 4, 4), 0.04), prior=0.5))
    with pytest.raises(InvalidParameterError, match=r"the posterior's grid \(shape \(4, 4, 4\)"):
        motion_collision_probability(other, query, [HOME])
    far = HOME.copy()
    far[1] = np.nan
    with pytest.raises(InvalidParameterError, match="current must be finite"):
        motion_collision_probability(posterior, query, [HOME], current=far)


def test_planning_wrappers_name_bad_arguments(posterior):
    with pytest.raises(InvalidTypeError, match="posterior must be a fused Posterior"):
        belief_obstacle_mask(np.zeros((2, 2, 2)))  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidParameterError, match="unobserved_occupied must be a bool"):
        belief_obstacle_mask(posterior, 0.5, unobserved_occupied="yes")  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidTypeError, match="posterior must be a fused Posterior"):
        class_coverage({}, 0, None)  # pyright: ignore[reportArgumentType]


# -- merged boxes: the same union, the same checker answers ---------------------------------------


def rasterise(boxes, step, lower, shape):
    """Bool lattice of sample points (cell centres of a fine lattice) inside some box: the reference union."""
    centres = lower + step * (np.indices(shape).reshape(3, -1).T + 0.5)
    inside = np.zeros(centres.shape[0], dtype=bool)
    for low, high in boxes:
        inside |= np.all((centres > low) & (centres < high), axis=1)
    return inside


def lattice_boxes(rng, count, cell=0.05):
    """Random unit-cell boxes and short rows of them on a lattice of ``cell``, many adjacent or overlapping."""
    lower = rng.integers(0, 8, (count, 3))
    length = np.ones((count, 3), dtype=np.int64)
    length[np.arange(count), rng.integers(0, 3, count)] = rng.integers(1, 4, count)
    return np.stack([lower * cell, (lower + length) * cell], axis=1)


def test_merge_boxes_keeps_the_union_with_fewer_boxes():
    rng = np.random.default_rng(4)
    for _ in range(5):
        boxes = lattice_boxes(rng, 150)
        merged = merge_boxes(boxes)
        assert merged.shape[0] < boxes.shape[0]
        expected = rasterise(boxes, 0.025, np.zeros(3), (44, 44, 44))
        np.testing.assert_array_equal(rasterise(merged, 0.025, np.zeros(3), (44, 44, 44)), expected)
    # A row of cells becomes one box; boxes that merge with nothing stay as they are.
    edges = np.arange(11) * 0.1  # touching exactly: the upper corner of one is the lower of the next
    row = np.array([[[edges[i], 0.0, 0.0], [edges[i + 1], 0.1, 0.1]] for i in range(10)])
    np.testing.assert_allclose(merge_boxes(row), [[[0.0, 0.0, 0.0], [edges[10], 0.1, 0.1]]])
    apart = np.array([[[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]], [[0.3, 0.0, 0.0], [0.4, 0.2, 0.1]]])
    np.testing.assert_array_equal(merge_boxes(apart), apart)


def reference_checker(boxes):
    """The plant built the old way: every box its own geometry, no merging."""
    builder = RobotDiagramBuilder(0.0)
    instances = add_panda(builder.plant())
    AddBoxObstacles(builder.plant(), boxes)
    builder.plant().Finalize()
    return SceneGraphCollisionChecker(model=builder.Build(), robot_model_instances=instances, edge_step_size=0.05)


def test_merged_boxes_give_the_checker_the_same_answers():
    rng = np.random.default_rng(7)
    # Boxes in front of the Panda, within its reach.
    boxes = lattice_boxes(rng, 60, cell=0.06) + np.array([0.15, -0.25, 0.05])
    model = BuildBeliefPlanningModel(add_panda, boxes=boxes)
    assert model.boxes.shape[0] < boxes.shape[0]
    reference = reference_checker(boxes)
    plant = model.plant
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    configurations = rng.uniform(lower, upper, (300, plant.num_positions()))
    ours = [model.checker.CheckConfigCollisionFree(q) for q in configurations]
    theirs = [reference.CheckConfigCollisionFree(q) for q in configurations]
    assert ours == theirs
    # The boxes decide some of these answers (they are not all self-collisions or all free).
    without = reference_checker(np.zeros((0, 2, 3)))
    free_without = [without.CheckConfigCollisionFree(q) for q in configurations]
    assert sum(a != b for a, b in zip(ours, free_without)) > 10
    assert sum(ours) > 10


def test_bad_query_numbers_and_types_are_named(panda, query):
    diagram, instance = panda
    with pytest.raises(InvalidParameterError, match="threshold must be finite, got 'a'"):
        query.cells_at(HOME, threshold="a")  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidParameterError, match="max_step must be positive and finite, got 'x'"):
        RobotCellQuery(diagram, [instance], query.grid, max_step="x")  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidTypeError, match="diagram must be a RobotDiagram"):
        RobotCellQuery(None, [instance], query.grid)
