"""Time the occupancy filter's robot evidence per update: the motion's cells against the instant's.

The toy-train demo's planned sweep (seed 0, one car), its knots on the
filter's 0.1 s updates: for every update interval of the sweep, the cells
wholly inside the Panda along the interval's motion
(``RobotMotionEvidence.inside_cells``, the planner's ``RobotCellQuery``) and
the cells inside it at the interval's end instant (``cells_inside`` on the
SceneGraph's query object, the filter's former evidence), with how many cells
each finds, and the union of each over the sweep against the planner's
predicted cells. Medians and maxima over the intervals (each timed
``--repetitions`` times, the median kept), one process. Run::

    .venv/bin/python benchmarks/robot_motion_evidence.py [--repetitions 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.robot_geometry import cells_inside, robot_geometry_ids
from drake_belief.systems.robot_motion import RobotMotionEvidence
from drake_belief.systems.scenes import AddPanda, train_run
from drake_belief.systems.scenes import train_sweep as train_belief


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=5)
    repetitions = parser.parse_args().repetitions

    demo = train_run.build_train_scenario(cars=1, seed=0, camera_size=(96, 72))
    demo.simulator.AdvanceTo(train_run.LOOK_UNTIL)
    sweep = train_belief.plan_sweep(
        demo.posterior(), start_time=train_run.LOOK_UNTIL, model=demo.planning_model, period=train_run.PERIOD
    )
    trajectory = sweep.trajectory
    model = demo.planning_model
    assert model is not None
    query = RobotCellQuery(model.diagram, model.robot_model_instances, demo.grid)
    evidence = RobotMotionEvidence(query, model.plant, model.robot_model_instances)
    # The instant's evidence: the Panda in a plant with a SceneGraph, as the filter's query object sees it.
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = AddPanda(plant)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    ids = robot_geometry_ids(plant, [instance])

    def timed(function):
        values, result = [], None
        for _ in range(repetitions):
            start = time.perf_counter()
            result = function()
            values.append(time.perf_counter() - start)
        return float(np.median(values)), result

    times = np.arange(trajectory.start_time(), trajectory.end_time() + 1e-9, train_run.PERIOD)
    motion_ms, instant_ms, motion_cells, instant_cells = [], [], [], []
    motion_union = np.zeros(demo.grid.shape, dtype=bool)
    instant_union = np.zeros(demo.grid.shape, dtype=bool)
    for a, b in zip(times[:-1], times[1:]):
        qa, qb = trajectory.value(a).reshape(-1), trajectory.value(b).reshape(-1)
        seconds, inside = timed(lambda qa=qa, qb=qb: evidence.inside_cells([qa, qb]))
        motion_ms.append(1e3 * seconds)
        motion_cells.append(int(np.count_nonzero(inside)))
        motion_union |= inside

        def instant(qb=qb):
            plant.SetPositions(plant_context, qb)
            query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
            return cells_inside(query_object, demo.grid, ids)

        seconds, inside = timed(instant)
        instant_ms.append(1e3 * seconds)
        instant_cells.append(int(np.count_nonzero(inside)))
        instant_union |= inside
    print(f"{len(motion_ms)} update intervals of the planned sweep ({trajectory.end_time() - times[0]:.1f} s)")
    for name, ms, cells in (("motion", motion_ms, motion_cells), ("instant", instant_ms, instant_cells)):
        print(
            f"{name:8s}: median {np.median(ms):5.1f} ms, max {np.max(ms):5.1f} ms per update; "
            f"cells per update median {np.median(cells):.0f}, max {np.max(cells)}"
        )
    predicted = np.zeros(demo.grid.num_cells, dtype=bool)
    predicted[sweep.swept_cells] = True
    for name, union in (("motion", motion_union), ("instant", instant_union)):
        found = int(np.count_nonzero(union.reshape(-1) & predicted))
        print(f"{name:8s}: {int(union.sum())} cells over the sweep, {found} of the {int(predicted.sum())} predicted")


if __name__ == "__main__":
    main()
