"""Plan under a risk bound (PlanUnderRisk) against planning around boxes at occupancy thresholds.

The table-top scene of the arm-sweep example after its look: a train whose
second car (if it has one) hides in the camera's shadow, fused at 2 cm. For
``--pairs`` random reachable start/goal pairs (hand pointing down, the start
beside the train on the far side of the table, the goal on the near side, each
found by inverse kinematics and free of the table and of self collision):

- ``PlanUnderRisk`` at each bound of ``--bounds`` (default 0.05 and 0.5): success
  rate, median planning time, and each result's risk against its bound (and
  that it equals ``motion_collision_probability`` of the returned path);
- the same pairs planned around boxes made of the cells of fused occupancy
  at least 0.3 / 0.5 / 0.9 (``belief_obstacle_mask``, ``BuildBeliefPlanningModel``),
  with OMPL's RRT-Connect and shortcutting in that checker (``PlanUnderRisk`` with
  bound 1, which puts no constraint on the risk), scored under the same belief: risk and joint-space length.

Risk counts stuff where the grid saw it occupied and the train's hypotheses
everywhere (as the example does). Goal: median planning time at most 1 s at
ε = 0.05. Run::

    .venv/bin/python benchmarks/plan_under_risk.py [--pairs 20] [--time-limit 5]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_belief import collision_probability
from drake_belief.errors import InvalidParameterError
from drake_belief.systems import (
    BuildBeliefPlanningModel,
    PlanUnderRisk,
    RobotCellQuery,
    belief_obstacle_mask,
    hand_ik,
    hand_rotation,
    motion_collision_probability,
)
from drake_belief.systems.scenes import PANDA_HAND_FRAME, PANDA_HOME_POSITIONS, AddPanda, AddTableCollision
from drake_belief.systems.scenes.arm_sweep import LOOK_UNTIL, BuildArmSweepScenario, fused_posterior

THRESHOLDS = (0.3, 0.5, 0.9)
SELF_PADDING = -0.01
R_WHand = hand_rotation(-0.5 * math.pi)


def _model(grid=None, mask=None):
    boxes = None if mask is not None else np.zeros((0, 2, 3))
    return BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")],
        grid=grid,
        mask=mask,
        boxes=boxes,
        add_environment=AddTableCollision,
        self_collision_padding=SELF_PADDING,
    )


def _pairs(model, query, posterior, stuff, count: int, rng: np.random.Generator):
    """Random reachable (start, goal): far side x in [0.62, 0.76], near side x in [0.28, 0.40], low over the table.

    Each free of the table and of self collision, and where the robot's own cells at it have risk at most 0.05
    (so that the tight bound can be met at both ends; the arm over the hidden car's place is left out). Returns the
    pairs and how many candidates were left out for the risk at an end.
    """
    plant = model.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(PANDA_HAND_FRAME)
    pairs, risky = [], 0
    for _ in range(50 * count):
        if len(pairs) == count:
            break
        a = (rng.uniform(0.62, 0.76), rng.uniform(-0.10, 0.20), rng.uniform(0.12, 0.25))
        b = (rng.uniform(0.28, 0.40), rng.uniform(-0.10, 0.20), rng.uniform(0.12, 0.25))
        start = hand_ik(plant, context, frame, R_WHand, a, PANDA_HOME_POSITIONS)
        goal = None if start is None else hand_ik(plant, context, frame, R_WHand, b, start)
        if goal is None or start is None:
            continue
        if not (model.checker.CheckConfigCollisionFree(start) and model.checker.CheckConfigCollisionFree(goal)):
            continue
        if max(collision_probability(posterior, query.cells_at(q)[0], stuff_cells=stuff) for q in (start, goal)) > 0.05:
            risky += 1
            continue
        pairs.append((start, goal))
    return pairs, risky


def _length(configurations: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(configurations, axis=0), axis=1).sum()) if len(configurations) > 1 else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=20)
    parser.add_argument("--bounds", type=float, nargs="+", default=[0.05, 0.5])
    parser.add_argument("--time-limit", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    scenario = BuildArmSweepScenario(None, resolution=0.02, camera_size=(160, 120), period=0.1, num_samples=64, seed=0)
    simulator = Simulator(scenario.diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(scenario.stack, simulator.get_context())
    grid = scenario.grid
    stuff = posterior.observed & (posterior.grid_probabilities() >= 0.5)
    model = _model()
    query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
    pairs, risky = _pairs(model, query, posterior, stuff, args.pairs, np.random.default_rng(args.seed))
    print(
        f"{len(pairs)} start/goal pairs ({risky} candidates left out: an end over the hidden car's place); "
        f"grid {grid.shape} at {grid.resolution} m; time limit {args.time_limit} s"
    )
    # Warm the compiled kernels and OMPL once (not timed).
    PlanUnderRisk(model, query, posterior, *pairs[0], risk_bound=1.0, stuff_cells=stuff, time_limit=1.0)

    results: dict[str, list] = {}
    for bound in args.bounds:
        rows = []
        for n, (start, goal) in enumerate(pairs):
            plan = PlanUnderRisk(
                model, query, posterior, start, goal, risk_bound=bound, stuff_cells=stuff,
                time_limit=args.time_limit, seed=args.seed + n,
            )  # fmt: skip
            exact = (
                motion_collision_probability(posterior, query, plan.configurations, stuff_cells=stuff)
                if len(plan.configurations)
                else math.nan
            )
            rows.append((plan.solved, plan.planning_seconds, plan.risk, exact, _length(plan.configurations)))
        results[f"eps={bound:g}"] = rows

    baselines: dict[float, list] = {}
    for threshold in THRESHOLDS:
        mask = belief_obstacle_mask(posterior, threshold)
        began = time.perf_counter()
        boxed = _model(grid, mask)
        boxed_query = RobotCellQuery(boxed.diagram, boxed.robot_model_instances, grid)
        build = time.perf_counter() - began
        rows = []
        for n, (start, goal) in enumerate(pairs):
            try:
                plan = PlanUnderRisk(
                    boxed, boxed_query, posterior, start, goal, risk_bound=1.0, stuff_cells=stuff,
                    time_limit=args.time_limit, seed=args.seed + n,
                )  # fmt: skip
            except InvalidParameterError:  # the start or goal lies inside the boxes
                rows.append((False, math.nan, math.nan, math.nan, math.nan))
                continue
            rows.append((plan.solved, plan.planning_seconds, plan.risk, plan.risk, _length(plan.configurations)))
        baselines[threshold] = rows
        boxes = boxed.boxes.shape[0]
        print(f"threshold {threshold}: {int(mask.sum())} cells as {boxes} boxes, model built in {build:.1f} s")

    print()
    print(f"{'pair':>4} " + " ".join(f"{name + ' risk/len/s':>24}" for name in results) + " " + " ".join(
        f"{'boxes>=' + str(t) + ' risk/len':>20}" for t in THRESHOLDS
    ))  # fmt: skip
    for n in range(len(pairs)):
        cells = []
        for rows in results.values():
            solved, seconds, risk, _, length = rows[n]
            cells.append(f"{risk:7.3f}{'' if solved else '!'} {length:5.2f} {seconds:5.2f}".rjust(24))
        for rows in baselines.values():
            solved, _, risk, _, length = rows[n]
            cells.append(("inside boxes" if math.isnan(risk) else f"{risk:7.3f} {length:5.2f}").rjust(20))
        print(f"{n:>4} " + " ".join(cells))
    print("('!' marks a plan that did not meet its bound: the least-risk path found)")
    print()
    median_at_tight = None
    for (name, rows), bound in zip(results.items(), args.bounds):
        solved = [r for r in rows if r[0]]
        seconds = [r[1] for r in rows]
        over = sum(1 for r in solved if r[2] > bound)
        mismatched = sum(1 for r in rows if not (r[2] == r[3] or (math.isnan(r[2]) and math.isnan(r[3]))))
        median = float(np.median(seconds))
        if bound == 0.05:
            median_at_tight = median
        print(
            f"PlanUnderRisk {name}: solved {len(solved)}/{len(rows)}, median planning time {median:.2f} s "
            f"(max {max(seconds):.2f} s), median risk {np.median([r[2] for r in rows]):.4f}, solved plans over the "
            f"bound: {over}, risk != motion_collision_probability: {mismatched}, "
            f"median length {np.median([r[4] for r in solved]) if solved else math.nan:.2f} rad"
        )
    for threshold, rows in baselines.items():
        planned = [r for r in rows if not math.isnan(r[2])]
        risks = [r[2] for r in planned]
        within = sum(1 for r in risks if r <= 0.05)
        print(
            f"boxes at occupancy >= {threshold}: planned {len(planned)}/{len(rows)} (others start or end inside the "
            f"boxes), median risk {np.median(risks) if risks else math.nan:.4f}, within 0.05: {within}/{len(rows)}, "
            f"median length {np.median([r[4] for r in planned]) if planned else math.nan:.2f} rad, median time "
            f"{np.median([r[1] for r in planned]) if planned else math.nan:.2f} s"
        )
    tight = results.get("eps=0.05")
    if tight is not None and median_at_tight is not None:
        box_times = [r[1] for r in baselines[0.5] if not math.isnan(r[1])]
        if box_times:
            print(f"ratio: median time at eps=0.05 / boxes at 0.5: {median_at_tight / float(np.median(box_times)):.2f}")
        verdict = "met" if median_at_tight <= 1.0 else f"missed by {median_at_tight - 1.0:.2f} s"
        print(f"goal: median planning time <= 1 s at eps=0.05: {verdict} ({median_at_tight:.2f} s)")


if __name__ == "__main__":
    main()
