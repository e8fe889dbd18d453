"""Time the planning queries and print them against the goals of the planning issue.

1. ``collision_probability`` and ``expected_information_gain`` (over the type)
   for a 500-cell swept set at the paper's scale: 2 cm cells over 1 m x 0.4 m x
   0.2 m (10^4 cells), one train of 2 types x 2,000 pose samples. Goal: at most
   1 ms each.
2. Swept (touched and inside) cells of a 2 s Panda trajectory at 2 cm: the
   arm-sweep example's pass (lower, pass along x, lift). Goal: at most 50 ms.
   Measured on the example's grid (40 x 60 x 28 cm) and on one over the
   Panda's reach (1.8 x 1.8 x 1.35 m), by the compiled shape kernel (the
   default) and, once, by Drake's point queries (``method="drake"``, the
   reference path), with the ratio and whether both give the same cells.
3. ``cells_to_boxes`` of a table-top posterior's occupied cells (the arm-sweep
   example after its look), with the box count, and the cost of a planning
   plant and checker with those boxes.

Medians over ``--repetitions`` runs, one process. Run::

    .venv/bin/python benchmarks/planning_queries.py [--repetitions 30]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_belief import (
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    cells_to_boxes,
    collision_probability,
    expected_information_gain,
    fuse,
)
from drake_belief.footprints import boxes_footprints
from drake_belief.poses import pose_from_xyz_yaw


def _median_ms(function, repetitions: int) -> float:
    function()  # warm (compilation, caches)
    times = []
    for _ in range(repetitions):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def _goal(value: float, goal: float, unit: str = "ms") -> str:
    if value <= goal:
        return f"goal <= {goal:g} {unit}: met"
    return f"goal <= {goal:g} {unit}: missed by {value - goal:.3g} {unit} ({value / goal:.1f}x)"


def paper_scale_posterior(seed: int = 0):
    """The paper-scale case: 10^4 cells, a train of one or two cars, 2,000 pose samples per type."""
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((50, 20, 10), 0.02)
    occupancy = OccupancyGrid(grid, prior=0.5)
    # Seen free (0.12) except where the train may stand, which the camera did not see (the prior).
    probabilities = np.full(grid.shape, 0.12)
    probabilities[15:35, 2:20, 0:6] = 0.5
    occupancy.set_probabilities(probabilities)
    car = (0.086, 0.106, 0.085)
    X_OSecond = pose_from_xyz_yaw(0.0, 0.126, 0.0, 0.0)
    samples = 2000
    poses = np.array(
        [
            pose_from_xyz_yaw(x, y, 0.0425, yaw)
            for x, y, yaw in zip(
                rng.normal(0.5, 0.02, samples), rng.normal(0.12, 0.02, samples), rng.normal(0.0, 0.1, samples)
            )
        ]
    )
    indices, offsets, labels = [], [0], []
    for t, parts in enumerate([[(car, np.eye(4))], [(car, np.eye(4)), (car, X_OSecond)]]):
        type_indices, type_offsets = boxes_footprints(grid, [s for s, _ in parts], [X for _, X in parts], poses)
        indices.append(type_indices)
        offsets.extend((offsets[-1] + type_offsets[1:]).tolist())
        labels.extend((t, k) for k in range(samples))
    belief = ObjectBelief.from_flat(
        np.concatenate(indices), np.array(offsets), np.ones(2 * samples), labels=labels, name="train"
    )
    return grid, fuse([belief], occupancy), belief


def bench_queries(repetitions: int) -> None:
    grid, posterior, belief = paper_scale_posterior()
    # A 500-cell swept set: a 10 x 10 x 5 block through the second car's place.
    mask = np.zeros(grid.shape, dtype=bool)
    mask[20:30, 8:18, 0:5] = True
    cells = np.flatnonzero(mask)

    def key(label):
        return label[0]

    print(
        f"paper scale: {grid.num_cells} cells, {belief.num_hypotheses} hypotheses, "
        f"{belief.footprint_indices.shape[0]} footprint entries, swept set of {cells.shape[0]} cells"
    )
    none = np.zeros(0, dtype=np.int64)
    p = collision_probability(posterior, cells)
    p_object = collision_probability(posterior, cells, stuff_cells=none)
    gain = expected_information_gain(posterior, cells, key=key, stuff_cells=none)
    print(
        f"  collision probability {p:.4f} (with the train alone: {p_object:.4f}); expected information gain "
        f"about the type, contact with the train alone: {gain:.4f} bits"
    )
    t = _median_ms(lambda: collision_probability(posterior, cells), repetitions)
    print(f"  collision_probability:     {t:8.3f} ms   {_goal(t, 1.0)}")
    t = _median_ms(lambda: expected_information_gain(posterior, cells, key=key), repetitions)
    print(f"  expected_information_gain: {t:8.3f} ms   {_goal(t, 1.0)}")
    t = _median_ms(lambda: expected_information_gain(posterior, cells, key=key, stuff_cells=none), repetitions)
    print(f"  ... with stuff_cells:      {t:8.3f} ms   {_goal(t, 1.0)}")


def bench_swept_cells(repetitions: int, reference: bool = True) -> None:
    from drake_belief.systems import hand_rotation
    from drake_belief.systems.motion import RobotCellQuery
    from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, BuildPandaTablePlanningModel
    from drake_belief.systems.scenes.arm_sweep import arm_sweep_grid

    model = BuildPandaTablePlanningModel()
    # A 2 s motion: the example's kind of pass (lower to 13 cm, 40 cm along x at y = 16 cm, lift).
    from pydrake.trajectories import PiecewisePolynomial

    from drake_belief.systems.sweep import hand_ik

    plant = model.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName("panda_hand")
    q = PANDA_HOME_POSITIONS
    knots = []
    for position in [(0.3, 0.16, 0.3), *[(x, 0.16, 0.132) for x in np.arange(0.3, 0.701, 0.05)], (0.7, 0.16, 0.3)]:
        q = hand_ik(plant, context, frame, hand_rotation(), position, q)
        knots.append(q)
    times = np.r_[0.0, np.linspace(0.3, 1.7, len(knots) - 2), 2.0]
    trajectory = PiecewisePolynomial.FirstOrderHold(times, np.column_stack(knots))
    for name, grid in [
        ("example grid 40x60x28 cm", arm_sweep_grid(0.02)),
        ("Panda's reach 1.8x1.8x1.35 m", VoxelGrid((90, 90, 68), 0.02, (-0.9, -0.9, -0.15))),
    ]:
        query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
        cells = query.motion_cells(trajectory)
        t = _median_ms(lambda query=query: query.motion_cells(trajectory), max(5, repetitions // 3))
        print(
            f"swept cells of a 2 s Panda trajectory at 2 cm, {name}: {len(cells.times)} samples, "
            f"{int(cells.touched.sum())} touched, {int(cells.inside.sum())} inside"
        )
        print(f"  motion_cells (shape kernel): {t:8.1f} ms   {_goal(t, 50.0)}")
        if reference:
            # The Drake point-query path (method="drake"), once: seconds per call.
            slow = RobotCellQuery(model.diagram, model.robot_model_instances, grid, method="drake")
            start = time.perf_counter()
            expected = slow.motion_cells(trajectory)
            t_slow = 1e3 * (time.perf_counter() - start)
            same = np.array_equal(expected.touched, cells.touched) and np.array_equal(expected.inside, cells.inside)
            print(
                f"  motion_cells (Drake point queries, one run): {t_slow:8.1f} ms   "
                f"{t_slow / t:.0f}x the kernel's time; same cells: {same}"
            )


def bench_boxes(repetitions: int) -> None:
    from pydrake.systems.analysis import Simulator

    from drake_belief.systems.planning import BuildBeliefPlanningModel, belief_obstacle_mask
    from drake_belief.systems.scenes import AddPanda
    from drake_belief.systems.scenes.arm_sweep import LOOK_UNTIL, BuildArmSweepScenario, fused_posterior

    scenario = BuildArmSweepScenario(None, resolution=0.02, camera_size=(160, 120), period=0.1, num_samples=64, seed=0)
    grid = scenario.grid
    simulator = Simulator(scenario.diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(scenario.stack, simulator.get_context())
    for label, threshold, unobserved in (
        ("fused occupancy >= 0.9", 0.9, False),
        ("fused occupancy >= 0.6", 0.6, False),
        ("fused occupancy >= 0.5 (unseen cells are at the prior 0.5)", 0.5, False),
        ("fused occupancy >= 0.6 or unobserved", 0.6, True),
    ):
        mask = belief_obstacle_mask(posterior, threshold, unobserved_occupied=unobserved)
        boxes = cells_to_boxes(grid, mask)
        t = _median_ms(lambda mask=mask: cells_to_boxes(grid, mask), repetitions)
        start = time.perf_counter()
        BuildBeliefPlanningModel(lambda plant: [AddPanda(plant, visuals="none")], grid=grid, mask=mask)
        build = time.perf_counter() - start
        print(
            f"table-top posterior ({grid.num_cells} cells), {label}: {int(mask.sum())} cells -> "
            f"{boxes.shape[0]} boxes ({mask.sum() / max(1, boxes.shape[0]):.1f} cells per box); "
            f"cells_to_boxes {t:.3f} ms; planning plant + checker {build:.2f} s"
        )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=30)
    parser.add_argument(
        "--no-reference", action="store_true", help="skip timing motion cells by Drake's point queries (about a minute)"
    )
    args = parser.parse_args(argv)
    bench_queries(args.repetitions)
    bench_swept_cells(args.repetitions, reference=not args.no_reference)
    bench_boxes(args.repetitions)


if __name__ == "__main__":
    main()
