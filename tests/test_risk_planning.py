"""PlanUnderRisk: OMPL paths whose collision probability under the fused belief stays within a bound."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_belief import (
    InvalidParameterError,
    InvalidProbabilityError,
    MissingDependencyError,
    OccupancyGrid,
    VoxelGrid,
    collision_probability,
    fuse,
)
from drake_belief.systems import (
    BuildBeliefPlanningModel,
    PlanUnderRisk,
    RobotCellQuery,
    cell_risks,
    hand_ik,
    hand_rotation,
    motion_collision_probability,
)
from drake_belief.systems.scenes import PANDA_HAND_FRAME, PANDA_HOME_POSITIONS, AddPanda, AddTableCollision
from drake_belief.systems.scenes.arm_sweep import LOOK_UNTIL, BuildArmSweepScenario, fused_posterior

pytest.importorskip("ompl")


@pytest.fixture(scope="module")
def scene():
    """The arm-sweep scene after its look (the second car hidden), the Panda and table model, a low reach."""
    scenario = BuildArmSweepScenario(None, resolution=0.02, camera_size=(160, 120), period=0.1, num_samples=64, seed=0)
    simulator = Simulator(scenario.diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(scenario.stack, simulator.get_context())
    model = BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")],
        boxes=np.zeros((0, 2, 3)),
        add_environment=AddTableCollision,
        self_collision_padding=-0.01,
    )
    plant = model.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PANDA_HAND_FRAME)
    R_WHand = hand_rotation(-0.5 * math.pi)
    start = hand_ik(plant, context, frame, R_WHand, (0.74, 0.06, 0.15), PANDA_HOME_POSITIONS)
    goal = hand_ik(plant, context, frame, R_WHand, (0.30, 0.06, 0.15), start)
    query = RobotCellQuery(model.diagram, model.robot_model_instances, scenario.grid)
    seen = posterior.observed & (posterior.grid_probabilities() >= 0.5)
    return model, query, posterior, start, goal, seen


def check_path(plan, model, query, posterior, start, goal, stuff):
    path = plan.configurations
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    assert all(model.checker.CheckEdgeCollisionFree(a, b) for a, b in zip(path[:-1], path[1:]))
    # The reported risk is the whole path's: motion_collision_probability of it, exactly.
    assert plan.risk == motion_collision_probability(posterior, query, path, stuff_cells=stuff)


def test_loose_bound_goes_straight_tight_bound_goes_around(scene):
    model, query, posterior, start, goal, seen = scene
    loose = PlanUnderRisk(model, query, posterior, start, goal, risk_bound=1.0, stuff_cells=seen, time_limit=3.0)
    tight = PlanUnderRisk(model, query, posterior, start, goal, risk_bound=0.05, stuff_cells=seen, time_limit=3.0)
    for plan in (loose, tight):
        assert plan.solved and plan.risk <= plan.risk_bound and plan.blocking_cells.size == 0
        check_path(plan, model, query, posterior, start, goal, seen)
    # The straight reach crosses the second car's place (about P(two cars)); the tight plan avoids it.
    assert loose.risk > 0.3 and tight.risk <= 0.05
    assert loose.configurations.shape[0] == 2 and tight.configurations.shape[0] > 2


def test_an_infeasible_bound_is_an_answer_with_blocking_cells(scene):
    model, query, posterior, start, _, stuff = scene
    # The goal puts the hand where the hidden second car may stand: no path to it is within 0.05.
    plant = model.plant
    frame = plant.GetFrameByName(PANDA_HAND_FRAME)
    goal = hand_ik(plant, plant.CreateDefaultContext(), frame, hand_rotation(-0.5 * math.pi), (0.5, 0.06, 0.15), start)
    plan = PlanUnderRisk(model, query, posterior, start, goal, risk_bound=0.05, stuff_cells=stuff, time_limit=2.0)
    assert not plan.solved and plan.risk > 0.05
    check_path(plan, model, query, posterior, start, goal, stuff)
    blocking = plan.blocking_cells
    assert blocking.size > 0 and np.all(np.diff(blocking) > 0)
    assert not np.any(posterior.observed.reshape(-1)[blocking])  # unseen cells only
    cells = np.flatnonzero(query.motion_cells(plan.configurations).touched & ~query.cells_at(start)[0])
    assert np.all(np.isin(blocking, cells))
    rest = np.setdiff1d(cells, blocking)
    unseen = cells[~posterior.observed.reshape(-1)[cells]]
    # Taking them out brings the path within the bound, or they are all its risky unseen cells.
    risks = cell_risks(posterior, stuff)
    assert collision_probability(posterior, rest, stuff_cells=stuff) <= 0.05 or np.array_equal(
        blocking, np.sort(unseen[risks[unseen] > 0])
    )


def test_cell_risks_are_each_cells_collision_probability(scene):
    _, _, posterior, _, _, seen = scene
    rng = np.random.default_rng(0)
    covered, _ = posterior.occupancy_near_objects()
    cells = np.concatenate(
        [rng.choice(posterior.grid.num_cells, 40, replace=False), covered[:: max(1, covered.size // 40)]]
    )
    for stuff in (None, seen):
        risks = cell_risks(posterior, stuff)
        reference = [collision_probability(posterior, [int(j)], stuff_cells=stuff) for j in cells]
        np.testing.assert_allclose(risks[cells], reference, rtol=1e-9, atol=1e-12)


def test_bad_arguments_raise_named_errors(scene):
    model, query, posterior, start, goal, seen = scene
    for bound in (-0.1, 1.5, float("nan"), "tight"):
        with pytest.raises(InvalidProbabilityError, match="risk_bound"):
            PlanUnderRisk(model, query, posterior, start, goal, risk_bound=bound)
    with pytest.raises(InvalidParameterError, match="q_start"):
        PlanUnderRisk(model, query, posterior, start[:7], goal)
    with pytest.raises(InvalidParameterError, match="q_goal"):
        PlanUnderRisk(model, query, posterior, start, np.r_[goal, 0.0])
    rng = np.random.default_rng(0)
    lower, upper = model.plant.GetPositionLowerLimits(), model.plant.GetPositionUpperLimits()
    hitting = next(
        q for q in rng.uniform(lower, upper, (200, lower.size)) if not model.checker.CheckConfigCollisionFree(q)
    )
    with pytest.raises(InvalidParameterError, match="q_start .* in collision"):
        PlanUnderRisk(model, query, posterior, hitting, goal)
    other = fuse([], OccupancyGrid(VoxelGrid((4, 4, 4), 0.1)))
    with pytest.raises(InvalidParameterError, match="grid"):
        PlanUnderRisk(model, query, other, start, goal)
    for limit in (0.0, -1.0, float("inf")):
        with pytest.raises(InvalidParameterError, match="time_limit"):
            PlanUnderRisk(model, query, posterior, start, goal, time_limit=limit)


def test_without_ompl_the_error_names_the_extra(scene, monkeypatch):
    model, query, posterior, start, goal, _ = scene
    for name in [m for m in sys.modules if m == "ompl" or m.startswith("ompl.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "ompl", None)  # import ompl raises ImportError
    with pytest.raises(MissingDependencyError, match=r"'planning' extra"):
        PlanUnderRisk(model, query, posterior, start, goal, time_limit=1.0)
    with pytest.raises(ImportError):  # still an ImportError for callers that catch that
        PlanUnderRisk(model, query, posterior, start, goal, time_limit=1.0)
