"""Plan around the belief: reaching past a train whose second car hides in the camera's shadow.

The arm-sweep example's scene (:mod:`drake_belief.systems.scenes.arm_sweep`), but the train truly has two
cars: the camera, looking along the train, sees the engine and the free space
around it, not the second car behind it. The Panda's hand must move from one
side of the train to the other, low over the table, through the place where a
second car would stand.

Two plans, each with Drake's ``SceneGraphCollisionChecker`` on a planning
plant whose obstacles are boxes made from grid cells
(:func:`~drake_belief.systems.planning.BuildBeliefPlanningModel`):

- **grid only**: obstacles are the cells the camera saw occupied (grid
  probability >= 0.5, observed), as an OctoMap-based planner would avoid;
- **belief aware**: obstacles are the cells whose *fused* occupancy is at least
  0.3: the train's possible second car (the type the camera cannot rule out)
  and the space nobody has seen.

Each plan is the straight joint-space motion when the checker finds it free,
else a detour (up from the start, across above the grid, down to the goal) at
the first height of ``VIA_HEIGHTS`` whose edges the checker finds free. The
example prints each plan's collision probability under the fused belief
(stuff counted where the grid saw it occupied, the train's hypotheses
everywhere), then checks both against the truth: the same motion
in a plant holding the true train (both cars), contact or not.

Example:
    python examples/plan_around_belief.py
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from drake_belief import collision_probability
from drake_belief.systems import (
    BuildBeliefPlanningModel,
    RobotCellQuery,
    belief_obstacle_mask,
    hand_ik,
    hand_rotation,
)
from drake_belief.systems.scenes import PANDA_HAND_FRAME, PANDA_HOME_POSITIONS, AddPanda, AddTableCollision
from drake_belief.systems.scenes.arm_sweep import (
    CAR_SIZE,
    ENGINE_CENTER,
    LOOK_UNTIL,
    SECOND_CAR_OFFSET_Y,
    BuildArmSweepScenario,
    fused_posterior,
)

# The reach: hand pointing down, from beside the train to its other side, through the second car's place.
REACH_START = (0.74, 0.06, 0.15)
REACH_GOAL = (0.30, 0.06, 0.15)
VIA_HEIGHTS = (0.40, 0.45, 0.50)  # detours over the grid (its top is at 0.302 m)
BELIEF_THRESHOLD = 0.3
# panda_collision.urdf's wrist spheres (link5 / link7) overlap by a few mm with the hand pointing down: tolerated.
SELF_PADDING = -0.01
# The hand points down with its finger-to-finger axis along x, the direction of the reach (it is narrow across).
R_WHand = hand_rotation(-0.5 * math.pi)
SECOND_CAR_CENTER = (ENGINE_CENTER[0], ENGINE_CENTER[1] + SECOND_CAR_OFFSET_Y, ENGINE_CENTER[2])


@dataclass
class PlanResult:
    """One plan and what it met.

    Attributes:
        name: "grid only" or "belief aware".
        configurations: (K, 9) the plan's knots (joint-space straight lines between them).
        obstacle_boxes: boxes its checker avoided.
        risk: collision probability of the motion under the fused belief.
        contact: whether the motion meets the true train (or the table).
    """

    name: str
    configurations: np.ndarray
    obstacle_boxes: int
    risk: float
    contact: bool


def _add_true_train(plant) -> None:
    AddTableCollision(plant)
    for name, centre in (("engine", ENGINE_CENTER), ("second_car", SECOND_CAR_CENTER)):
        plant.RegisterCollisionGeometry(
            plant.world_body(), RigidTransform(centre), Box(*CAR_SIZE), name, ProximityProperties()
        )


def _plan(model, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    checker = model.checker
    if checker.CheckEdgeCollisionFree(start, goal):
        return np.array([start, goal])
    plant = model.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PANDA_HAND_FRAME)
    for height in VIA_HEIGHTS:
        # Up from the start, across above the grid, down to the goal.
        up = hand_ik(plant, context, frame, R_WHand, (REACH_START[0], REACH_START[1], height), start)
        over = (
            None if up is None else hand_ik(plant, context, frame, R_WHand, (REACH_GOAL[0], REACH_GOAL[1], height), up)
        )
        if over is None:
            continue
        knots = np.array([start, up, over, goal])
        if all(checker.CheckEdgeCollisionFree(a, b) for a, b in zip(knots[:-1], knots[1:])):
            return knots
    raise RuntimeError("no detour found over the obstacles")


def _contact(checker, configurations: np.ndarray) -> bool:
    """Does the robot meet non-robot geometry anywhere along the knots' straight lines (1 mm steps)."""
    return not all(checker.CheckEdgeCollisionFree(a, b) for a, b in zip(configurations[:-1], configurations[1:]))


def run(*, resolution: float = 0.02, num_samples: int = 64, seed: int = 0, verbose: bool = True) -> list[PlanResult]:
    """Look, fuse, plan twice, score both plans under the belief and against the truth."""
    scenario = BuildArmSweepScenario(
        None, resolution=resolution, camera_size=(160, 120), period=0.1, num_samples=num_samples, seed=seed
    )
    grid = scenario.grid
    simulator = Simulator(scenario.diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(scenario.stack, simulator.get_context())
    types = posterior.objects[0].probabilities.reshape(2, -1).sum(axis=1)
    if verbose:
        print(f"after the look: P(one_car) = {types[0]:.3f}, P(two_cars) = {types[1]:.3f} (truth: two cars)")

    seen_occupied = posterior.observed & (posterior.grid_probabilities() >= 0.5)
    masks = {"grid only": seen_occupied, "belief aware": belief_obstacle_mask(posterior, BELIEF_THRESHOLD)}
    truth = BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")],
        boxes=np.zeros((0, 2, 3)),
        add_environment=_add_true_train,
        edge_step_size=0.001,
        self_collision_padding=SELF_PADDING,
    )
    results = []
    for name, mask in masks.items():
        model = BuildBeliefPlanningModel(
            lambda plant: [AddPanda(plant, visuals="none")],
            grid=grid,
            mask=mask,
            add_environment=AddTableCollision,
            env_collision_padding=0.01,
            self_collision_padding=SELF_PADDING,
        )
        plant = model.plant
        context = plant.CreateDefaultContext()
        frame = plant.GetFrameByName(PANDA_HAND_FRAME)
        start = hand_ik(plant, context, frame, R_WHand, REACH_START, PANDA_HOME_POSITIONS)
        goal = hand_ik(plant, context, frame, R_WHand, REACH_GOAL, start)
        configurations = _plan(model, start, goal)
        query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
        cells = query.motion_cells(configurations)
        own, _ = query.cells_at(start)
        # Stuff where the grid saw it (p >= 0.5), the train's hypotheses everywhere (see
        # plan_disambiguating_sweep for why the clamped free cells are not counted as stuff).
        risk = collision_probability(posterior, cells.touched & ~own, stuff_cells=seen_occupied)
        contact = _contact(truth.checker, configurations)
        results.append(PlanResult(name, configurations, int(model.boxes.shape[0]), risk, contact))
        if verbose:
            print(
                f"{name:>12}: {len(configurations) - 1} segment(s) around {model.boxes.shape[0]} boxes; "
                f"collision probability under the belief {risk:.3f}; with the true train: "
                + ("CONTACT" if contact else "no contact")
            )
    return results


def main(argv: Sequence[str] | None = None) -> list[PlanResult]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="detector and fusion seed (default: 0)")
    args = parser.parse_args(argv)
    return run(seed=args.seed)


if __name__ == "__main__":
    main()
