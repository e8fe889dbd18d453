"""Time ``cells_inside`` on the Franka Panda: milliseconds per call at 1 cm and 2 cm.

The grid covers the Panda's reach (1.8 m x 1.8 m x 1.35 m, from z = -0.15 m).
Each call is timed at a random joint configuration; the median over the
configurations is printed, with the brute-force reference (one thresholded
``ComputeSignedDistanceToPoint`` per candidate cell) for scale. Run::

    .venv/bin/python benchmarks/cells_inside_panda.py [--configurations 20] [--resolutions 0.01 0.02]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from drake_belief import VoxelGrid
from drake_belief.systems import cells_inside
from drake_belief.systems.robot_geometry import geometry_aabbs_W, robot_geometry_ids
from drake_belief.systems.scenes import AddPanda


def brute_force(query_object, grid, ids):
    """Reference: one thresholded Drake query per cell centre in some geometry's bounding box."""
    threshold = -np.sqrt(3.0) / 2.0 * grid.resolution
    lower, upper = geometry_aabbs_W(query_object, ids)
    candidate = np.zeros(grid.shape, dtype=bool)
    for g in range(lower.shape[0]):
        begin, end = grid.index_range_of_box(lower[g], upper[g])
        if np.all(end > begin):
            candidate[begin[0] : end[0], begin[1] : end[1], begin[2] : end[2]] = True
    id_set = set(ids)
    mask = np.zeros(grid.shape, dtype=bool)
    for ijk in np.argwhere(candidate):
        centre = grid.cell_center(ijk)[0]
        if any(r.id_G in id_set for r in query_object.ComputeSignedDistanceToPoint(centre, threshold)):
            mask[tuple(ijk)] = True
    return mask


def run(
    *, configurations: int = 10, resolutions: tuple[float, ...] = (0.01, 0.02), seed: int = 0, reference: bool = True
) -> dict[float, float]:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    panda = AddPanda(plant)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    scene_graph_context = scene_graph.GetMyContextFromRoot(context)
    ids = robot_geometry_ids(plant, [panda])
    rng = np.random.default_rng(seed)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    results = {}
    for resolution in resolutions:
        grid = VoxelGrid(np.ceil(np.array([1.8, 1.8, 1.35]) / resolution).astype(int), resolution, (-0.9, -0.9, -0.15))
        times, reference_times, inside = [], [], []
        for _ in range(configurations):
            plant.SetPositions(plant_context, panda, rng.uniform(lower, upper))
            query_object = scene_graph.get_query_output_port().Eval(scene_graph_context)
            start = time.perf_counter()
            mask = cells_inside(query_object, grid, ids)
            times.append(time.perf_counter() - start)
            inside.append(int(mask.sum()))
            if reference and len(reference_times) < 3:
                start = time.perf_counter()
                expected = brute_force(query_object, grid, ids)
                reference_times.append(time.perf_counter() - start)
                assert np.array_equal(mask, expected), "cells_inside disagrees with the brute-force reference"
        median = 1e3 * float(np.median(times))
        results[resolution] = median
        line = (
            f"resolution {resolution * 100:g} cm, grid {grid.shape}: cells_inside {median:.1f} ms per call "
            f"(median of {configurations}; min {1e3 * min(times):.1f}, max {1e3 * max(times):.1f}), "
            f"{int(np.median(inside))} cells inside"
        )
        if reference_times:
            brute = 1e3 * float(np.median(reference_times))
            line += f"; brute force {brute:.1f} ms, ratio {brute / median:.1f}x"
        print(line)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configurations", type=int, default=10)
    parser.add_argument("--resolutions", type=float, nargs="+", default=[0.01, 0.02])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-reference", action="store_true", help="skip the brute-force comparison")
    args = parser.parse_args()
    run(
        configurations=args.configurations,
        resolutions=tuple(args.resolutions),
        seed=args.seed,
        reference=not args.no_reference,
    )


if __name__ == "__main__":
    main()
