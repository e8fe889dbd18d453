"""How well boxes stand in for a cylinder, and what each part shape costs to voxelise.

1. A mug-sized cylinder (radius 4 cm, length 10 cm) at 2 cm cells, at
   ``--poses`` random poses (yaw about z, and any rotation): the IoU of the
   cells of ``CylinderPart`` and of three box approximations (one square box of
   the same cross-section area, a cross of two such boxes, a star of three)
   against the exact cells (a cell counts when its centre is inside the
   cylinder, tested cell by cell).
2. The voxelisation time per pose of each shape (the same size, yawed poses,
   1 cm cells), median over ``--runs`` runs, after the kernels have compiled.

Run::

    .venv/bin/python benchmarks/object_parts.py [--poses 200] [--runs 20]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from drake_belief import BoxPart, CapsulePart, CylinderPart, MeshPart, SpherePart, VoxelGrid, voxelise_parts
from drake_belief.poses import pose_to_matrix
from drake_belief.testing import random_rotation

RADIUS, LENGTH = 0.04, 0.10


def exact_cylinder_cells(grid, X_WO):
    """Every cell whose centre lies in the cylinder, centre by centre (the reference)."""
    ijk = np.stack(np.unravel_index(np.arange(grid.num_cells), grid.shape), axis=1)
    body = (grid.cell_center(ijk) - X_WO[:3, 3]) @ X_WO[:3, :3]
    inside = (np.hypot(body[:, 0], body[:, 1]) <= RADIUS + 1e-9) & (np.abs(body[:, 2]) <= LENGTH / 2 + 1e-9)
    return np.flatnonzero(inside)


def box_approximations():
    side = RADIUS * math.sqrt(math.pi)  # the square of the circle's area
    square = (BoxPart((side, side, LENGTH)),)
    cross = tuple(BoxPart((2 * RADIUS, RADIUS, LENGTH), pose_to_matrix([0, 0, 0, a])) for a in (0.0, math.pi / 2))
    star = tuple(
        BoxPart((2 * RADIUS, 2 * RADIUS * math.tan(math.pi / 6), LENGTH), pose_to_matrix([0, 0, 0, a]))
        for a in (0.0, math.pi / 3, 2 * math.pi / 3)
    )  # three boxes whose union is the circle's circumscribed hexagon
    return {"one square box": square, "a cross of 2 boxes": cross, "a hexagon of 3 boxes": star}


def iou(a, b):
    union = np.union1d(a, b).size
    return np.intersect1d(a, b).size / union if union else 1.0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    grid = VoxelGrid((20, 20, 20), 0.02, (-0.2, -0.2, -0.2))
    for upright in (True, False):
        poses = pose_to_matrix(
            np.column_stack([rng.uniform(-0.02, 0.02, (args.poses, 3)), rng.uniform(-np.pi, np.pi, args.poses)])
        )
        if not upright:
            for n in range(args.poses):
                poses[n, :3, :3] = random_rotation(rng)
        exact = [exact_cylinder_cells(grid, X) for X in poses]
        rows = {"CylinderPart": (CylinderPart(RADIUS, LENGTH),), **box_approximations()}
        print(f"2 cm cells, {args.poses} poses, {'yaw only' if upright else 'any rotation'}:")
        for label, parts in rows.items():
            indices, offsets = voxelise_parts(grid, parts, poses)
            scores = [iou(indices[offsets[n] : offsets[n + 1]], exact[n]) for n in range(args.poses)]
            same = sum(np.array_equal(indices[offsets[n] : offsets[n + 1]], exact[n]) for n in range(args.poses))
            print(
                f"  {label:22s} IoU min {min(scores):.3f} mean {statistics.fmean(scores):.3f} "
                f"max {max(scores):.3f}; identical at {same}/{args.poses} poses"
            )
    fine = VoxelGrid((40, 40, 40), 0.01, (-0.2, -0.2, -0.2))
    poses = pose_to_matrix(np.column_stack([rng.uniform(-0.02, 0.02, (1000, 3)), rng.uniform(-np.pi, np.pi, 1000)]))
    angles = np.linspace(0, 2 * np.pi, 33)[:-1]
    ring = np.column_stack([np.cos(angles), np.sin(angles)]) * RADIUS
    vertices = np.vstack(
        [np.column_stack([ring, np.full(32, -LENGTH / 2)]), np.column_stack([ring, np.full(32, LENGTH / 2)])]
    )
    vertices = np.vstack([vertices, [[0, 0, -LENGTH / 2], [0, 0, LENGTH / 2]]])
    triangles = []
    for k in range(32):
        a, b = k, (k + 1) % 32
        triangles += [[a, b, 32 + b], [a, 32 + b, 32 + a], [64, b, a], [65, 32 + a, 32 + b]]
    shapes = {
        "BoxPart": BoxPart((2 * RADIUS, 2 * RADIUS, LENGTH)),
        "CylinderPart": CylinderPart(RADIUS, LENGTH),
        "SpherePart": SpherePart(RADIUS),
        "CapsulePart": CapsulePart(RADIUS, LENGTH - 2 * RADIUS),
        "MeshPart (128-triangle cylinder)": MeshPart("cylinder", vertices=vertices, triangles=triangles),
    }
    print(f"voxelisation, 1 cm cells, 1000 yawed poses, median of {args.runs} runs:")
    for label, part in shapes.items():
        voxelise_parts(fine, [part], poses[:2])  # compiled before timing
        times = []
        for _ in range(args.runs):
            start = time.perf_counter()
            indices, _ = voxelise_parts(fine, [part], poses)
            times.append(time.perf_counter() - start)
        per_pose = statistics.median(times) / poses.shape[0]
        print(f"  {label:34s} {per_pose * 1e6:7.2f} us per pose ({indices.size / poses.shape[0]:.0f} cells)")


if __name__ == "__main__":
    main()
