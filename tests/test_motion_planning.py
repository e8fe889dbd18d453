"""Motion cells, the risk of a motion, belief obstacles for Drake's planners, and the disagreement map."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import (
    DensePoseBelief,
    InvalidParameterError,
    InvalidProbabilityError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    cells_to_boxes,
    collision_probability,
    fuse,
    segment_footprint,
)
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.motion_risk import motion_collision_probability
from drake_belief.systems.options import SweepOptions
from drake_belief.systems.planning import BuildBeliefPlanningModel, belief_obstacle_mask
from drake_belief.systems.robot_geometry import cells_inside, points_within_distance, robot_geometry_ids
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, AddPanda
from drake_belief.systems.sweep import plan_disambiguating_sweep
from drake_belief.systems.sweep_candidates import class_coverage, disagreement_map

HOME = PANDA_HOME_POSITIONS


@pytest.fixture(scope="module")
def panda(panda_robot_diagram):
    return panda_robot_diagram


def hand_grid(resolution=0.04):
    """A grid around the hand's reach in front of the Panda."""
    return VoxelGrid(np.ceil(np.array([0.6, 0.8, 0.8]) / resolution).astype(int), resolution, (0.1, -0.4, 0.0))


def test_home_pose_is_free_of_self_collision(panda):
    """panda_collision.urdf's link1 and link3 overlap at home; AddPanda filters that pair."""
    diagram, instance = panda
    builder = RobotDiagramBuilder(0.0)
    other = AddPanda(builder.plant(), visuals="none")
    builder.plant().Finalize()
    checker = SceneGraphCollisionChecker(model=builder.Build(), robot_model_instances=[other], edge_step_size=0.05)
    assert checker.CheckConfigCollisionFree(HOME)
    link1, link3 = (checker.plant().GetBodyByName(n) for n in ("panda_link1", "panda_link3"))
    assert checker.IsCollisionFilteredBetween(link1, link3)
    assert not checker.IsCollisionFilteredBetween(
        checker.plant().GetBodyByName("panda_link1"), checker.plant().GetBodyByName("panda_link5")
    )


def test_displacement_bounds_bound_how_far_geometry_moves(panda):
    diagram, instance = panda
    query = RobotCellQuery(diagram, [instance], hand_grid())
    plant = diagram.plant()
    context = plant.CreateDefaultContext()
    inspector = diagram.scene_graph().model_inspector()
    ids = robot_geometry_ids(plant, [instance])
    rng = np.random.default_rng(0)

    def points(q):
        """Geometry centres and the ends of their OBB axes, in the world."""
        plant.SetPositions(context, q)
        result = []
        for g in ids:
            X_WB = plant.EvalBodyPoseInWorld(context, plant.GetBodyFromFrameId(inspector.GetFrameId(g)))
            obb = inspector.GetObbInGeometryFrame(g)
            X_WO = X_WB.multiply(inspector.GetPoseInFrame(g)).multiply(obb.pose())
            for corner in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T:
                result.append(X_WO.multiply(corner * obb.half_width()))
        return np.array(result)

    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    for _ in range(20):
        q = rng.uniform(lower, upper)
        dq = rng.normal(size=q.shape) * 0.01
        moved = np.linalg.norm(points(q + dq) - points(q), axis=1).max()
        assert moved <= np.abs(dq) @ query.displacement_bounds + 1e-12


def reference_cells(diagram, instance, grid, configurations, threshold):
    """Slow reference: every cell centre of the grid queried at every configuration."""
    plant, scene_graph = diagram.plant(), diagram.scene_graph()
    context = diagram.CreateDefaultContext()
    ids = robot_geometry_ids(plant, [instance])
    centres = grid.cell_centers().reshape(-1, 3)
    touched = np.zeros(grid.num_cells, dtype=bool)
    inside = np.zeros(grid.shape, dtype=bool)
    for q in configurations:
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
        query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        touched |= points_within_distance(query_object, ids, centres, threshold)
        inside |= cells_inside(query_object, grid, ids)
    return touched.reshape(grid.shape), inside


def touched_union(query, configurations, threshold):
    """Cells touched at any of the configurations, at ``threshold`` (the kernel path, which
    ``test_motion_cells_kernel.py`` checks cell for cell against Drake's queries)."""
    touched = np.zeros(query.grid.shape, dtype=bool)
    for q in configurations:
        touched |= query.cells_at(q, threshold=threshold)[0]
    return touched


def reaching_motion():
    target = HOME.copy()
    target[[0, 1, 3]] += [0.3, 0.35, 0.4]
    return PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.column_stack([HOME, target]))


def test_motion_cells_equal_the_reference_at_the_samples_and_skip_nothing(panda):
    diagram, instance = panda
    grid = hand_grid()
    query = RobotCellQuery(diagram, [instance], grid)
    trajectory = reaching_motion()
    cells = query.motion_cells(trajectory)
    assert cells.max_displacement <= 0.5 * grid.resolution
    assert cells.touched.sum() > 100 and cells.inside.sum() > 10
    # The fast path equals querying every cell at every sample with the same threshold.
    touched, inside_all = reference_cells(diagram, instance, grid, cells.configurations, cells.threshold)
    np.testing.assert_array_equal(cells.touched, touched)
    # Inside cells: evidence at a subset of the samples, so within the reference's union.
    assert not np.any(cells.inside & ~inside_all)
    assert cells.inside.sum() >= 0.8 * inside_all.sum()
    # Nothing between the samples is skipped: 8x finer sampling at the exact threshold finds no more cells.
    fine_times = np.linspace(0.0, 1.0, 8 * len(cells.times))
    fine = np.array([trajectory.value(t).reshape(-1) for t in fine_times])
    fine_touched = touched_union(query, fine, np.sqrt(3) / 2 * grid.resolution)
    assert not np.any(fine_touched & ~cells.touched)


def test_a_curved_trajectory_skips_no_cell(panda):
    """A cubic through three configurations: the bisection on joint steps still misses nothing."""
    diagram, instance = panda
    grid = hand_grid()
    query = RobotCellQuery(diagram, [instance], grid)
    middle = HOME.copy()
    middle[[0, 1, 3]] += [0.5, 0.2, 0.1]
    end = HOME.copy()
    end[[0, 1, 3]] += [0.1, 0.4, 0.5]
    trajectory = PiecewisePolynomial.CubicShapePreserving([0.0, 0.5, 1.0], np.column_stack([HOME, middle, end]))
    cells = query.motion_cells(trajectory)
    assert cells.max_displacement <= 0.5 * grid.resolution
    fine_times = np.linspace(0.0, 1.0, 8 * len(cells.times))
    fine = np.array([trajectory.value(t).reshape(-1) for t in fine_times])
    fine_touched = touched_union(query, fine, np.sqrt(3) / 2 * grid.resolution)
    assert fine_touched.sum() > 100
    assert not np.any(fine_touched & ~cells.touched)


def test_a_sequence_of_configurations_is_joined_by_straight_lines(panda):
    diagram, instance = panda
    grid = hand_grid()
    query = RobotCellQuery(diagram, [instance], grid)
    trajectory = reaching_motion()
    from_knots = query.motion_cells([HOME, trajectory.value(1.0).reshape(-1)])
    from_trajectory = query.motion_cells(trajectory)
    np.testing.assert_array_equal(from_knots.touched, from_trajectory.touched)
    np.testing.assert_array_equal(from_knots.configurations[-1], trajectory.value(1.0).reshape(-1))


def test_bad_motions_are_named(panda):
    diagram, instance = panda
    query = RobotCellQuery(diagram, [instance], hand_grid())
    short = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.zeros((7, 2)))
    with pytest.raises(InvalidParameterError, match="size 7x1; the plant has 9 positions"):
        query.motion_cells(short)
    with pytest.raises(InvalidParameterError, match=r"9 positions, got shape \(2, 8\)"):
        query.motion_cells(np.zeros((2, 8)))
    with pytest.raises(InvalidParameterError, match="finite"):
        query.motion_cells([HOME, HOME * np.nan])
    with pytest.raises(InvalidParameterError, match="max_step"):
        RobotCellQuery(diagram, [instance], hand_grid(), max_step=0.0)


def block_posterior(grid, block_lower, block_upper, p_block=0.97, p_free=0.12):
    """A posterior of no objects whose grid saw a block of occupied cells and free space elsewhere."""
    occupancy = OccupancyGrid(grid, prior=0.5)
    centres = grid.cell_centers()
    in_block = np.all((centres >= block_lower) & (centres <= block_upper), axis=-1)
    occupancy.set_probabilities(np.where(in_block, p_block, p_free), observed=np.ones(grid.shape, dtype=bool))
    nothing = ObjectBelief([np.zeros(0, dtype=np.int64)], [1.0], name="nothing")
    return fuse([nothing], occupancy), in_block


def test_risk_of_a_motion_through_an_obstacle(panda):
    diagram, instance = panda
    grid = hand_grid()
    query = RobotCellQuery(diagram, [instance], grid)
    trajectory = reaching_motion()
    cells = query.motion_cells(trajectory)
    own, _ = query.cells_at(HOME)
    # A block where the motion goes (cells it touches at its end) and one far from it.
    end_touched, _ = query.cells_at(trajectory.value(1.0).reshape(-1))
    centre = grid.flat_cell_center(np.flatnonzero(end_touched & ~own))[0]
    blocked, _ = block_posterior(grid, centre - 0.05, centre + 0.05, p_free=0.0)
    clear, _ = block_posterior(grid, np.array([0.6, -0.4, 0.7]), np.array([0.7, -0.3, 0.8]), p_free=0.0)
    assert motion_collision_probability(blocked, query, trajectory) > 0.99
    assert motion_collision_probability(clear, query, trajectory) < 1e-12
    expected = collision_probability(blocked, cells.touched & ~own)
    assert motion_collision_probability(blocked, query, trajectory) == expected


def test_obstacle_mask_and_its_bad_threshold():
    grid = VoxelGrid((4, 4, 4), 0.1)
    posterior, in_block = block_posterior(grid, np.array([0.0, 0.0, 0.0]), np.array([0.2, 0.2, 0.2]))
    np.testing.assert_array_equal(belief_obstacle_mask(posterior, 0.5), in_block)
    assert belief_obstacle_mask(posterior, 0.0).all()
    for bad in (-0.1, 1.5, float("nan"), "high"):
        with pytest.raises(InvalidProbabilityError, match="threshold"):
            belief_obstacle_mask(posterior, bad)


def test_the_planner_bridge_plans_around_belief_boxes():
    """Occupied belief cells become boxes in a planning plant; the checker sees them and a detour avoids them."""
    grid = VoxelGrid((15, 20, 20), 0.02, (0.35, -0.2, 0.2))
    start = HOME.copy()
    start[0] = -0.6
    goal = HOME.copy()
    goal[0] = 0.6
    # A wall of occupied cells that the hand crosses on the straight joint-space path (at x ~ 0.4-0.5 m).
    posterior, in_block = block_posterior(grid, np.array([0.35, -0.05, 0.3]), np.array([0.65, 0.05, 0.6]), p_free=0.0)
    mask = belief_obstacle_mask(posterior, 0.5)
    boxes = cells_to_boxes(grid, mask)
    assert 0 < boxes.shape[0] < mask.sum()
    # The belief boxes' default padding (belief_box_padding) keeps the robot off every cell centre that the
    # risk's conservative touched test ((sqrt(3)/2)·res + half a sample step) could count.
    model = BuildBeliefPlanningModel(lambda plant: [AddPanda(plant, visuals="none")], grid=grid, mask=mask)
    checker = model.checker
    assert checker.CheckConfigCollisionFree(start) and checker.CheckConfigCollisionFree(goal)
    assert not checker.CheckEdgeCollisionFree(start, goal)
    # A detour: the first via configuration (lifted and tucked) whose two edges are free.
    rng = np.random.default_rng(0)
    plan = None
    for _ in range(200):
        via = 0.5 * (start + goal) + np.r_[rng.normal(0, 0.6, 7), 0, 0]
        if (
            checker.CheckConfigCollisionFree(via)
            and checker.CheckEdgeCollisionFree(start, via)
            and checker.CheckEdgeCollisionFree(via, goal)
        ):
            plan = [start, via, goal]
            break
    assert plan is not None
    # The plan's hand stays out of the boxes: its risk under the belief is ~0, the straight one's is not.
    query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
    assert motion_collision_probability(posterior, query, plan) < 1e-9
    assert motion_collision_probability(posterior, query, [start, goal]) > 0.99
    # The same plant serves trajectory optimisation's distance constraint.
    from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint

    context = model.diagram.CreateDefaultContext()
    constraint = MinimumDistanceLowerBoundConstraint(
        model.plant, 0.005, model.plant.GetMyMutableContextFromRoot(context)
    )
    straight = [s * goal + (1 - s) * start for s in np.linspace(0, 1, 50)]
    midway = min(straight, key=lambda q: checker.CalcRobotClearance(q, 0.05).distances().min())
    assert checker.CalcRobotClearance(midway, 0.05).distances().min() < 0.0  # into a belief box
    assert constraint.CheckSatisfied(plan[1]) and not constraint.CheckSatisfied(midway)


def test_disagreement_map_matches_a_loop():
    grid = VoxelGrid((8, 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=0.3)
    footprints = [segment_footprint(grid, s, length) for length in (1, 3) for s in range(0, 8 - length + 1)]
    labels = [(length, s) for length in (1, 3) for s in range(0, 8 - length + 1)]
    rng = np.random.default_rng(1)
    belief = ObjectBelief(footprints, rng.random(len(footprints)) + 0.1, labels=labels)
    posterior = fuse([belief], occupancy)
    d = disagreement_map(posterior, 0, lambda label: label[0]).reshape(-1)
    p = posterior.objects[0].probabilities
    expected = np.zeros(8)
    classes = sorted({label[0] for label in labels})
    p_class = {c: sum(p[h] for h, label in enumerate(labels) if label[0] == c) for c in classes}
    for j in range(8):
        cover = {
            c: sum(p[h] for h, label in enumerate(labels) if label[0] == c and j in footprints[h]) / p_class[c]
            for c in classes
        }
        mean = sum(p_class[c] * cover[c] for c in classes)
        expected[j] = sum(p_class[c] * abs(cover[c] - mean) for c in classes)
    np.testing.assert_allclose(d, expected, atol=1e-12)


def test_class_coverage_rejects_a_dense_object():
    grid = VoxelGrid((4, 4, 4), 1.0)
    dense = DensePoseBelief(np.ones((1, 1, 1, 1), dtype=bool), np.ones((1, 4, 4, 4)))
    posterior = fuse([dense], OccupancyGrid(grid, prior=0.3))
    with pytest.raises(InvalidParameterError, match="object 0 is dense"):
        class_coverage(posterior, 0, None)


def test_sweep_planner_rejects_a_bad_threshold(panda):
    diagram, instance = panda
    grid = hand_grid()
    posterior, _ = block_posterior(grid, np.zeros(3), np.zeros(3))
    query = RobotCellQuery(diagram, [instance], grid)
    with pytest.raises(InvalidProbabilityError, match="risk_threshold must lie in"):
        plan_disambiguating_sweep(
            posterior, query, HOME, hand_frame="panda_hand", options=SweepOptions(risk_threshold=2.0)
        )
    with pytest.raises(InvalidParameterError, match="SweepOptions"):
        plan_disambiguating_sweep(posterior, query, HOME, hand_frame="panda_hand", options={"risk_threshold": 0.1})
    with pytest.raises(InvalidParameterError, match="object index 3"):
        plan_disambiguating_sweep(posterior, query, HOME, hand_frame="panda_hand", object=3)
    for hand_frame in ("", "no_such_frame", 3):
        with pytest.raises(InvalidParameterError, match=f"hand_frame must name a frame.*{hand_frame!r}"):
            plan_disambiguating_sweep(posterior, query, HOME, hand_frame=hand_frame)  # type: ignore[arg-type]
