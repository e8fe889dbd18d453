"""Plan around the belief: reaching past a train whose second car hides in the camera's shadow, under a risk bound.

The arm-sweep example's scene (:mod:`drake_belief.systems.scenes.arm_sweep`), but the train truly has two
cars: the camera, looking along the train, sees the engine and the free space
around it, not the second car behind it. The Panda's hand must move from one
side of the train to the other, low over the table, through the place where a
second car would stand.

The reach is planned with :func:`~drake_belief.systems.PlanUnderRisk` (OMPL's
RRT-Connect with the fused belief's risk as the constraint; the ``planning``
extra) at several risk bounds ε (``RISK_BOUNDS``): the collision probability
of the whole path under the fused belief (stuff counted where the grid saw it
occupied, the train's hypotheses everywhere) must be at most ε. Drake's
``SceneGraphCollisionChecker`` keeps the table and the robot itself out of
collision. A loose bound takes the short, straight reach through the second
car's place (its risk is about P(two cars)); a tight one goes around it. The
example prints each plan's risk, then checks it against the truth: the same
motion in a plant holding the true train (both cars), contact or not.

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

from drake_belief.systems import BuildBeliefPlanningModel, PlanUnderRisk, RobotCellQuery, hand_ik, hand_rotation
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
RISK_BOUNDS = (1.0, 0.5, 0.05)
# panda_collision.urdf's wrist spheres (link5 / link7) overlap by a few mm with the hand pointing down: tolerated.
SELF_PADDING = -0.01
# The hand points down with its finger-to-finger axis along x, the direction of the reach (it is narrow across).
R_WHand = hand_rotation(-0.5 * math.pi)
SECOND_CAR_CENTER = (ENGINE_CENTER[0], ENGINE_CENTER[1] + SECOND_CAR_OFFSET_Y, ENGINE_CENTER[2])


@dataclass
class PlanResult:
    """One plan and what it met.

    Attributes:
        risk_bound: the bound ε it was planned under.
        solved: whether the planner met the bound.
        configurations: (K, 9) the plan's knots (joint-space straight lines between them).
        risk: collision probability of the motion under the fused belief.
        seconds: planning time.
        contact: whether the motion meets the true train (or the table).
    """

    risk_bound: float
    solved: bool
    configurations: np.ndarray
    risk: float
    seconds: float
    contact: bool


def _add_true_train(plant) -> None:
    AddTableCollision(plant)
    for name, centre in (("engine", ENGINE_CENTER), ("second_car", SECOND_CAR_CENTER)):
        plant.RegisterCollisionGeometry(
            plant.world_body(), RigidTransform(centre), Box(*CAR_SIZE), name, ProximityProperties()
        )


def _contact(checker, configurations: np.ndarray) -> bool:
    """Does the robot meet non-robot geometry anywhere along the knots' straight lines (1 mm steps)."""
    return not all(checker.CheckEdgeCollisionFree(a, b) for a, b in zip(configurations[:-1], configurations[1:]))


def run(
    *,
    resolution: float = 0.02,
    num_samples: int = 64,
    seed: int = 0,
    risk_bounds: Sequence[float] = RISK_BOUNDS,
    time_limit: float = 5.0,
    verbose: bool = True,
) -> list[PlanResult]:
    """Look, fuse, plan under each risk bound, score each plan under the belief and against the truth."""
    scenario = BuildArmSweepScenario(
        None, resolution=resolution, camera_size=(160, 120), period=0.1, num_samples=num_samples, seed=seed
    )
    simulator = Simulator(scenario.diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(scenario.stack, simulator.get_context())
    types = posterior.objects[0].type_probabilities(2)
    if verbose:
        print(f"after the look: P(one_car) = {types[0]:.3f}, P(two_cars) = {types[1]:.3f} (truth: two cars)")

    # Stuff where the grid saw it (p >= 0.5), the train's hypotheses everywhere (see
    # plan_disambiguating_sweep for why the clamped free cells are not counted as stuff).
    seen_occupied = posterior.observed & (posterior.grid_probabilities() >= 0.5)
    truth = BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")],
        boxes=np.zeros((0, 2, 3)),
        add_environment=_add_true_train,
        edge_step_size=0.001,
        self_collision_padding=SELF_PADDING,
    )
    # The known geometry only (the table): the belief enters through the risk bound.
    model = BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")],
        boxes=np.zeros((0, 2, 3)),
        add_environment=AddTableCollision,
        self_collision_padding=SELF_PADDING,
    )
    plant = model.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PANDA_HAND_FRAME)
    start = hand_ik(plant, context, frame, R_WHand, REACH_START, PANDA_HOME_POSITIONS)
    goal = hand_ik(plant, context, frame, R_WHand, REACH_GOAL, start)
    query = RobotCellQuery(model.diagram, model.robot_model_instances, scenario.grid)
    results = []
    for bound in risk_bounds:
        plan = PlanUnderRisk(
            model, query, posterior, start, goal, risk_bound=bound, stuff_cells=seen_occupied,
            time_limit=time_limit, seed=seed,
        )  # fmt: skip
        contact = plan.configurations.shape[0] > 1 and _contact(truth.checker, plan.configurations)
        result = PlanResult(bound, plan.solved, plan.configurations, plan.risk, plan.planning_seconds, contact)
        results.append(result)
        if verbose:
            print(
                f"risk bound {bound:.2f}: {'solved' if plan.solved else 'NOT solved'}, "
                f"{len(plan.configurations)} knots in {plan.planning_seconds:.2f} s; "
                f"collision probability under the belief {plan.risk:.3f}; with the true train: "
                + ("CONTACT" if contact else "no contact")
            )
    return results


def main(argv: Sequence[str] | None = None) -> list[PlanResult]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="detector, fusion and planner seed (default: 0)")
    parser.add_argument(
        "--risk-bounds", type=float, nargs="+", default=list(RISK_BOUNDS), help="the bounds (default: 1.0 0.5 0.05)"
    )
    args = parser.parse_args(argv)
    return run(seed=args.seed, risk_bounds=args.risk_bounds)


if __name__ == "__main__":
    main()
