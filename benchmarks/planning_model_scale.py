"""How the planning model's cost grows with the number of belief boxes, printed against its goal.

``BuildBeliefPlanningModel`` (the Panda, the boxes, ``Finalize``, a
``SceneGraphCollisionChecker``) with 200 and with 2,000 boxes. Goal: 2,000
boxes cost at most 15 times 200 (linear would be 10 times). Two kinds of box:

1. **cells**: every occupied cell of a belief mask given as its own box (2 cm
   cells in a few blocks, as a caller passing per-cell boxes would); the boxes
   are merged by ``merge_boxes`` first (the default), so the geometry count is
   that of the merged boxes. With ``--reference`` the same boxes unmerged too
   (``merge=False``), once.
2. **scattered**: disjoint 2 cm boxes at random places, which nothing can
   merge: every box is one proximity geometry. Drake's SceneGraph keeps a
   collision-filter entry for every pair of proximity geometries (and copies
   the table into every context the checker makes), so this grows with the
   square of the count whatever is done in drake-belief.

Medians over ``--repetitions`` builds, both sizes interleaved in one process. Run::

    .venv/bin/python benchmarks/planning_model_scale.py [--repetitions 3] [--reference]
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from drake_belief import VoxelGrid, cells_to_boxes
from drake_belief.systems.planning import BuildBeliefPlanningModel
from drake_belief.systems.scenes import AddPanda

GOAL = 15.0


def add_panda(plant):
    return [AddPanda(plant, visuals="none")]


def cell_boxes(count: int, seed: int = 0) -> np.ndarray:
    """``count`` one-cell boxes: the cells of random blocks (objects) of a 2 cm grid in front of the Panda."""
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((40, 60, 30), 0.02, (0.2, -0.6, 0.0))
    mask = np.zeros(grid.shape, dtype=bool)
    while mask.sum() < count:
        size = rng.integers(2, 8, 3)
        lower = rng.integers(0, np.array(grid.shape) - size)
        mask[lower[0] : lower[0] + size[0], lower[1] : lower[1] + size[1], lower[2] : lower[2] + size[2]] = True
    cells = np.argwhere(mask)[:count]
    one = np.zeros(grid.shape, dtype=bool)
    boxes = []
    for cell in cells:
        one[:] = False
        one[tuple(cell)] = True
        boxes.append(cells_to_boxes(grid, one)[0])
    return np.array(boxes)


def scattered_boxes(count: int, seed: int = 0) -> np.ndarray:
    """``count`` disjoint 2 cm boxes at random places on a 5 cm lattice (none touches another)."""
    rng = np.random.default_rng(seed)
    places = rng.choice(40 * 40 * 20, size=count, replace=False)
    lower = np.array(np.unravel_index(places, (40, 40, 20))).T * 0.05 + np.array([-1.0, -1.0, 0.0])
    return np.stack([lower, lower + 0.02], axis=1)


def build_seconds(boxes: np.ndarray, merge: bool = True) -> tuple[float, int]:
    start = time.perf_counter()
    model = BuildBeliefPlanningModel(add_panda, boxes=boxes, merge=merge)
    return time.perf_counter() - start, int(model.boxes.shape[0])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=3)
    parser.add_argument("--reference", action="store_true", help="also build the 2,000 cell boxes unmerged, once")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.WARNING)
    build_seconds(cell_boxes(10))  # warm (imports, the Panda's files)
    for name, make in (("cells", cell_boxes), ("scattered", scattered_boxes)):
        boxes = {n: make(n) for n in (200, 2000)}
        times: dict[int, list[float]] = {200: [], 2000: []}
        registered = {}
        for _ in range(args.repetitions):
            for n in (200, 2000):
                seconds, registered[n] = build_seconds(boxes[n])
                times[n].append(seconds)
        small, large = (float(np.median(times[n])) for n in (200, 2000))
        ratio = large / small
        verdict = "met" if ratio <= GOAL else f"missed by {ratio - GOAL:.1f} ({ratio / GOAL:.2f}x the goal)"
        print(
            f"{name}: 200 boxes ({registered[200]} geometries) {small:.2f} s, "
            f"2,000 boxes ({registered[2000]} geometries) {large:.2f} s: ratio {ratio:.1f} "
            f"(goal <= {GOAL:g}: {verdict})"
        )
        if args.reference and name == "cells":
            seconds, count = build_seconds(boxes[2000], merge=False)
            print(f"  the 2,000 cell boxes unmerged ({count} geometries), once: {seconds:.2f} s")


if __name__ == "__main__":
    main()
