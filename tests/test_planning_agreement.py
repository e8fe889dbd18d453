"""The planning pieces agree: the checker's "free" against the risk's touched cells, the padding kept apart,
``stuff_cells`` on a motion's risk, the obstacle threshold against the prior, and the posterior accessor."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.framework import DiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import InvalidParameterError, ObjectBelief, OccupancyGrid, VoxelGrid, collision_probability, fuse
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems import (
    BeliefFusion,
    BuildBeliefPlanningModel,
    RobotCellQuery,
    ThresholdAtPriorWarning,
    belief_box_padding,
    belief_obstacle_mask,
    motion_collision_probability,
)
from drake_belief.systems.messages import OccupancyMessage
from drake_belief.systems.planning import AddBoxObstacles
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, AddPanda, AddTableCollision

HOME = PANDA_HOME_POSITIONS
WALL_GRID = VoxelGrid((15, 20, 20), 0.02, (0.35, -0.2, 0.2))


def add_panda(plant):
    return [AddPanda(plant, visuals="none")]


def wall_posterior(grid, lower, upper, p_wall=0.97, p_free=0.0):
    """No objects; a seen wall of occupied cells in seen free space."""
    occupancy = OccupancyGrid(grid, prior=0.5)
    centres = grid.cell_centers()
    wall = np.all((centres >= lower) & (centres <= upper), axis=-1)
    occupancy.set_probabilities(np.where(wall, p_wall, p_free), observed=np.ones(grid.shape, dtype=bool))
    nothing = ObjectBelief([np.zeros(0, dtype=np.int64)], [1.0], name="nothing")
    return fuse([nothing], occupancy), wall


def test_the_default_padding_is_the_touched_rules_reach_past_half_a_cell():
    # A cell's centre lies h/2 inside its box; the touched rule reaches (sqrt(3)/2)·h + max_step/2 from the robot.
    h = 0.02
    assert belief_box_padding(h) == pytest.approx((math.sqrt(3) / 2 - 0.25) * h)
    assert belief_box_padding(h, max_step=0.004) == pytest.approx((math.sqrt(3) / 2 - 0.5) * h + 0.002)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(InvalidParameterError, match="resolution must be"):
            belief_box_padding(bad)
    with pytest.raises(InvalidParameterError, match="max_step must be"):
        belief_box_padding(h, max_step=0.0)


@pytest.mark.parametrize("env_padding", [0.0, 0.05])
def test_a_configuration_the_checker_calls_free_touches_no_counted_cell(env_padding):
    """Along a line into a wall: every configuration the checker calls free touches no wall cell, and a path of
    such configurations has risk 0; without the padding some free configuration does touch one. The
    environment's padding (here padding nothing: no environment) changes none of that."""
    posterior, wall = wall_posterior(WALL_GRID, np.array([0.35, -0.05, 0.3]), np.array([0.65, 0.05, 0.6]))
    mask = belief_obstacle_mask(posterior, 0.5)
    np.testing.assert_array_equal(mask, wall)
    padded = BuildBeliefPlanningModel(add_panda, grid=WALL_GRID, mask=mask, env_collision_padding=env_padding)
    bare = BuildBeliefPlanningModel(
        add_panda, grid=WALL_GRID, mask=mask, belief_padding=0.0, env_collision_padding=env_padding
    )
    world = padded.plant.world_body()
    assert (padded.belief_body is world) == (env_padding == 0.0)  # on a body of their own only when needed
    assert padded.belief_padding == belief_box_padding(WALL_GRID.resolution) and bare.belief_padding == 0.0
    np.testing.assert_array_equal(padded.boxes, bare.boxes)  # the cells' boxes; the geometry is grown
    query = RobotCellQuery(padded.diagram, padded.robot_model_instances, WALL_GRID)
    start, goal = HOME.copy(), HOME.copy()
    start[0], goal[0] = -0.6, 0.6
    line = [start + s * (goal - start) for s in np.linspace(0.0, 1.0, 241)]
    padded_free = [padded.checker.CheckConfigCollisionFree(q) for q in line]
    bare_free = [bare.checker.CheckConfigCollisionFree(q) for q in line]
    touches = [bool((query.cells_at(q)[0] & mask).any()) for q in line]
    assert not any(free and touch for free, touch in zip(padded_free, touches))
    assert any(free and touch for free, touch in zip(bare_free, touches))  # the test has teeth
    assert not all(padded_free) and padded_free[0]
    # The path from the start to a few steps short of the wall: every sample of the risk is free in the checker.
    first_blocked = padded_free.index(False)
    path = line[: first_blocked - 2]
    cells = query.motion_cells(path)
    assert padded.checker.CheckConfigsCollisionFree(cells.configurations) == [True] * cells.configurations.shape[0]
    assert not (cells.touched & mask).any()
    assert motion_collision_probability(posterior, query, path) == 0.0
    assert motion_collision_probability(posterior, query, [start, goal]) > 0.9  # through the wall


def test_the_environment_padding_and_the_belief_padding_stay_apart():
    boxes = np.array([[[0.5, -0.1, 0.3], [0.6, 0.1, 0.5]]])
    model = BuildBeliefPlanningModel(
        add_panda, boxes=boxes, add_environment=AddTableCollision, env_collision_padding=0.07, belief_padding=0.03
    )
    plant, checker = model.plant, model.checker
    belief = model.belief_body
    world = plant.world_body()
    assert belief is not None and belief is not world
    for index in plant.GetBodyIndices(model.robot_model_instances[0]):
        assert checker.GetPaddingBetween(index, belief.index()) == 0.0  # the belief boxes: no environment padding
        assert checker.GetPaddingBetween(index, world.index()) == 0.07  # the table: the environment padding
    inspector = model.diagram.scene_graph().model_inspector()
    frame = plant.GetBodyFrameIdOrThrow(belief.index())
    (geometry,) = inspector.GetGeometries(frame, Role.kProximity)
    np.testing.assert_allclose(inspector.GetShape(geometry).size(), boxes[0, 1] - boxes[0, 0] + 0.06)
    (table,) = inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(world.index()), Role.kProximity)
    np.testing.assert_allclose(inspector.GetShape(table).size(), (0.9, 1.2, 0.05))  # the table is not grown
    # Without a grid, boxes given are taken as they are; with no environment padding they are on the world body.
    plain = BuildBeliefPlanningModel(add_panda, boxes=boxes)
    assert plain.belief_padding == 0.0 and plain.belief_body is plain.plant.world_body()
    with pytest.raises(InvalidParameterError, match="belief_padding -0.06 shrinks"):
        BuildBeliefPlanningModel(add_panda, boxes=boxes, belief_padding=-0.06)
    with pytest.raises(InvalidParameterError, match="belief_padding must be a finite number"):
        BuildBeliefPlanningModel(add_panda, boxes=boxes, belief_padding=math.inf)
    builder = RobotDiagramBuilder(0.0)
    AddBoxObstacles(builder.plant(), boxes, own_body=True)
    with pytest.raises(InvalidParameterError, match="already has a model instance named 'belief_box'"):
        AddBoxObstacles(builder.plant(), boxes, own_body=True)
    with pytest.raises(InvalidParameterError, match="own_body must be a bool"):
        AddBoxObstacles(builder.plant(), boxes, own_body="yes")  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidParameterError, match="padding -0.06 shrinks"):
        AddBoxObstacles(builder.plant(), boxes, padding=-0.06)


def hand_grid(resolution=0.04):
    return VoxelGrid(np.ceil(np.array([0.6, 0.8, 0.8]) / resolution).astype(int), resolution, (0.1, -0.4, 0.0))


def test_stuff_cells_of_a_motions_risk_are_collision_probabilitys(panda_robot_diagram):
    """Unseen cells everywhere (at the prior 0.5) and an object that is on the path half the time."""
    diagram, instance = panda_robot_diagram
    grid = hand_grid()
    query = RobotCellQuery(diagram, [instance], grid)
    target = HOME.copy()
    target[[0, 1, 3]] += [0.3, 0.35, 0.4]
    motion = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.column_stack([HOME, target]))
    cells = query.motion_cells(motion)
    own, _ = query.cells_at(HOME)
    counted = cells.touched & ~own
    on_path = np.flatnonzero(counted)[:3]
    away = np.flatnonzero(~cells.touched)[:3]
    posterior = fuse([ObjectBelief([on_path, away], [0.5, 0.5])], OccupancyGrid(grid, prior=0.5))
    rng = np.random.default_rng(3)
    stuff = rng.random(grid.shape) < 0.01
    for stuff_cells in (stuff, np.flatnonzero(stuff), np.zeros(grid.shape, dtype=bool), None):
        expected = collision_probability(posterior, counted, stuff_cells=stuff_cells)
        assert motion_collision_probability(posterior, query, motion, stuff_cells=stuff_cells) == expected
    assert motion_collision_probability(posterior, query, motion, stuff_cells=[]) == pytest.approx(0.5)
    assert motion_collision_probability(posterior, query, motion) > 0.999  # every unseen cell counted
    with pytest.raises(InvalidParameterError, match="stuff_cells"):
        motion_collision_probability(posterior, query, motion, stuff_cells=stuff.astype(np.uint8))


def test_an_obstacle_threshold_at_the_prior_warns_naming_both():
    grid = VoxelGrid((4, 4, 4), 0.1)
    occupancy = OccupancyGrid(grid, prior=0.5)
    seen = np.zeros(grid.shape, dtype=bool)
    seen[:2] = True
    occupancy.set_probabilities(np.where(seen, 0.9, 0.5), observed=seen)
    posterior = fuse([ObjectBelief([np.zeros(0, dtype=np.int64)], [1.0])], occupancy)
    with pytest.warns(ThresholdAtPriorWarning, match=r"threshold 0\.5 is at or below the grid's prior 0\.5.*32 unob"):
        mask = belief_obstacle_mask(posterior, 0.5)
    assert mask.all()  # what it warned about: the 32 unseen cells are in
    with pytest.warns(ThresholdAtPriorWarning, match=r"threshold 0\.2 "):
        belief_obstacle_mask(posterior, 0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(belief_obstacle_mask(posterior, 0.6), seen)
        assert belief_obstacle_mask(posterior, 0.5, unobserved_occupied=True).all()  # on purpose: no warning
        everything = OccupancyGrid(grid, prior=0.5)
        everything.set_probabilities(np.full(grid.shape, 0.2), observed=np.ones(grid.shape, dtype=bool))
        seen_all = fuse([ObjectBelief([np.zeros(0, dtype=np.int64)], [1.0])], everything)
        assert not belief_obstacle_mask(seen_all, 0.5).any()  # nothing unobserved: nothing to warn about
    low = OccupancyGrid(grid, prior=0.3)
    with pytest.warns(ThresholdAtPriorWarning, match=r"prior 0\.3"):
        belief_obstacle_mask(fuse([ObjectBelief([np.zeros(0, dtype=np.int64)], [1.0])], low), 0.3)


def test_eval_posterior_is_the_fusions_posterior_from_its_context_or_the_root():
    grid = VoxelGrid((10, 10, 5), 0.02)
    spec = ObjectSpec("box", (ObjectType("box", (BoxPart((0.04, 0.04, 0.04)),)),), (1.0,))
    builder = DiagramBuilder()
    fusion = builder.AddSystem(BeliefFusion([spec], grid, num_samples=8))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    context = fusion.GetMyMutableContextFromRoot(root)
    fusion.get_occupancy_input_port().FixValue(
        context, OccupancyMessage(OccupancyGrid(grid, prior=0.3), np.zeros(grid.shape, dtype=bool))
    )
    posterior = fusion.EvalPosterior(context)
    assert posterior is fusion.EvalFusion(context).posterior
    assert fusion.EvalPosterior(root) is posterior
    with pytest.raises(InvalidParameterError, match="context must be BeliefFusion"):
        fusion.EvalPosterior(BeliefFusion([spec], grid, num_samples=8).CreateDefaultContext())
