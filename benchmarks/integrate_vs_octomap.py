"""Point clouds into an occupancy grid: drake-belief against OctoMap, side by side, on three kinds of scan.

Scans (synthesised in pure numpy, the points rounded to float32 as OctoMap stores them):

- a 640x480 pinhole depth image of a table-top scene (a table top 1.2 m x 0.8 m
  at 0.75 m height with a few boxes on it, the floor, a low partition behind
  the table; the camera looks down at the table from about 1 m; pixels that see
  nothing within 2.5 m are +inf, Drake's "too far"), at 2 cm and 1 cm;
- the same scene as a small 320x240 image (per-call costs show there), at 2 cm and 1 cm;
- a rotating-lidar scan of an outdoor, street-like scene (64 rings from -24.8
  to +2 degrees, 1600 azimuths: about 97,000 returns; ground, building walls
  and poles up to 30 m; the sensor at the origin, 1.7 m above the ground), at
  0.2, 0.1 and 0.05 m, in a grid of 60.8 m x 60.8 m x 6.4 m (3M to 189M cells).

The finite points go into OctoMap's ``insertPointCloud`` (the ``pyoctomap``
binding; ``discretize = false``, ``lazy_eval = false``, no max range) and into
``OccupancyGrid.integrate_points``, in one run, interleaved (OctoMap, the
default path, every ray), with a fresh map of each for every repetition. Each
row prints the median times and their ratio to OctoMap's, and how many cells
agree with OctoMap after the scan (observed / unobserved, and log-odds to 1e-5;
OctoMap's tree is read back leaf by leaf, and only the grid's cells are
compared) over the cells that either map touched, and whether the goal is met:
the default path at least 10x OctoMap with at least 99.9% of the touched cells
agreeing. "every ray" casts every ray without collapsing duplicate endpoints
(exact OctoMap semantics, slower). For the 640x480 image it also times
``integrate_depth_image`` on the image itself, with no-return pixels carving
free space up to the camera's range (OctoMap cannot do that from a cloud).

The grid's prior is 0.5 so that its log-odds are comparable with OctoMap's
(whose new nodes start at 0), and its origin is a multiple of the resolution so
that the cells are OctoMap's voxels.

Usage:
    .venv/bin/python benchmarks/integrate_vs_octomap.py [--repetitions N] [--kinds table 320x240 outdoor]
        [--resolutions R [R ...]] [--threads T]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from drake_belief import OccupancyGrid
from drake_belief.testing import (
    CAMERA_RANGE,
    cloud_of,
    octomap_agreement,
    outdoor_grid,
    outdoor_scene,
    table_top_grid,
    table_top_scene,
)

# -- the benchmark ----------------------------------------------------------------------------------


GOAL_RATIO = 10.0  # the default path against OctoMap's insertPointCloud, on every row
GOAL_AGREEMENT = 0.999  # of the cells that either map touched


def scans(width: int = 640, height: int = 480, rings: int = 64, azimuths: int = 1600) -> list[dict]:
    """The benchmark's scan kinds: name, cloud, sensor origin, resolutions, grid maker (and the image, if any)."""
    depth, intrinsics, X_WC = table_top_scene(width, height)
    points_W, origin_W = cloud_of(depth, intrinsics, X_WC)
    small_depth, small_intrinsics, _ = table_top_scene(320, 240)
    small_points_W, _ = cloud_of(small_depth, small_intrinsics, X_WC)
    outdoor_points, outdoor_origin = outdoor_scene(rings, azimuths)
    return [
        {
            "name": f"table top {width}x{height}",
            "points": points_W,
            "origin": origin_W,
            "grid": table_top_grid,
            "resolutions": (0.02, 0.01),
            "image": (depth, intrinsics, X_WC),
        },
        {
            "name": "table top 320x240",
            "points": small_points_W,
            "origin": origin_W,
            "grid": table_top_grid,
            "resolutions": (0.02, 0.01),
        },
        {
            "name": f"outdoor lidar {rings}x{azimuths}",
            "points": outdoor_points,
            "origin": outdoor_origin,
            "grid": outdoor_grid,
            "resolutions": (0.2, 0.1, 0.05),
        },
    ]


def _time(call, *args, **kwargs) -> float:
    start = time.perf_counter()
    call(*args, **kwargs)
    return time.perf_counter() - start


def run(
    *,
    repetitions: int = 5,
    kinds=None,
    resolutions=None,
    width: int = 640,
    height: int = 480,
    threads: int | None = None,
) -> list[dict]:
    """Time OctoMap and both grid paths on the same clouds, interleaved; print and return one row per scan.

    Each repetition inserts the cloud into a fresh OctoMap tree and into a fresh
    grid of the same shape (so each pays for its first touch of memory, as a new
    map does), OctoMap first, then the default path, then every ray.
    """
    import pyoctomap

    rows = []
    print(
        f"{repetitions} repetitions, medians; grid threads "
        f"{threads if threads is not None else 'default'}; numba threads {numba.get_num_threads()}"
    )
    for scan in scans(width, height):
        if kinds is not None and not any(kind in scan["name"] for kind in kinds):
            continue
        points_W, origin_W = scan["points"], scan["origin"]
        num_points = points_W.shape[0]
        print(
            f"{scan['name']}: {num_points} points, farthest {np.max(np.linalg.norm(points_W - origin_W, axis=1)):.1f} m"
        )
        for resolution in scan["resolutions"]:
            if resolutions is not None and not any(abs(resolution - r) < 1e-9 for r in resolutions):
                continue
            grid = scan["grid"](resolution)
            OccupancyGrid(grid).integrate_points(points_W[:100], origin_W, threads=threads)  # compile / load
            OccupancyGrid(grid).integrate_points(points_W[:100], origin_W, every_ray=True, threads=threads)
            times = {"octomap": [], "ours": [], "every ray": [], "depth image": []}
            for _ in range(repetitions):
                tree = pyoctomap.OcTree(resolution)
                times["octomap"].append(_time(tree.insertPointCloud, points_W, origin_W))
                occupancy = OccupancyGrid(grid, prior=0.5)
                times["ours"].append(_time(occupancy.integrate_points, points_W, origin_W, threads=threads))
                exact = OccupancyGrid(grid, prior=0.5)
                times["every ray"].append(
                    _time(exact.integrate_points, points_W, origin_W, every_ray=True, threads=threads)
                )
                if "image" in scan:
                    depth, intrinsics, X_WC = scan["image"]
                    carved = OccupancyGrid(grid, prior=0.5)
                    times["depth image"].append(
                        _time(
                            carved.integrate_depth_image,
                            depth,
                            intrinsics,
                            X_WC,
                            max_range=CAMERA_RANGE,
                            no_return_is_free=True,
                            threads=threads,
                        )
                    )
            octomap = float(np.median(times["octomap"]))
            row = {
                "scan": scan["name"],
                "resolution": resolution,
                "points": num_points,
                "cells": grid.num_cells,
                "octomap_ms": 1e3 * octomap,
                "octomap_range_ms": (1e3 * min(times["octomap"]), 1e3 * max(times["octomap"])),
            }
            for method, occupancy_used in (("ours", occupancy), ("every ray", exact)):
                median = float(np.median(times[method]))
                row[f"{method}_ms"] = 1e3 * median
                row[f"{method}_ratio"] = octomap / median
                all_cells, touched, mismatches = octomap_agreement(occupancy_used, tree)
                row[f"{method}_agreement"], row[f"{method}_agreement_all"] = touched, all_cells
                row[f"{method}_mismatches"] = mismatches
            if times["depth image"]:
                row["depth_image_ms"] = 1e3 * float(np.median(times["depth image"]))
            rows.append(row)
            del occupancy, exact, tree
    _print_table(rows)
    return rows


def verdict(row: dict) -> str:
    """'met', or by how much the default path misses the goals (ratio, agreement)."""
    misses = []
    if row["ours_ratio"] < GOAL_RATIO:
        misses.append(f"missed by {GOAL_RATIO - row['ours_ratio']:.2f}x")
    if row["ours_agreement"] < GOAL_AGREEMENT:
        misses.append(f"agreement missed by {100 * (GOAL_AGREEMENT - row['ours_agreement']):.3f} points")
    return "met" if not misses else ", ".join(misses)


def _print_table(rows: list[dict]) -> None:
    print(
        f"\ngoal: default path >= {GOAL_RATIO:.0f}x OctoMap insertPointCloud, >= {GOAL_AGREEMENT:.1%} of touched "
        "cells agreeing"
    )
    print(
        f"{'scan':<26} {'res':>6} {'points':>7} {'OctoMap ms':>11} {'default ms':>10} {'ratio':>6} {'agree':>9} "
        f"{'every ray ms':>12} {'ratio':>6} {'agree':>9}  goal"
    )
    for row in rows:
        line = (
            f"{row['scan']:<26} {row['resolution'] * 100:>4.0f}cm {row['points']:>7} {row['octomap_ms']:>11.1f} "
            f"{row['ours_ms']:>10.2f} {row['ours_ratio']:>5.1f}x {row['ours_agreement']:>9.4%} "
            f"{row['every ray_ms']:>12.2f} {row['every ray_ratio']:>5.1f}x {row['every ray_agreement']:>9.4%}  "
            f"{verdict(row)}"
        )
        print(line)
    for row in rows:
        if "depth_image_ms" in row:
            print(
                f"{row['scan']} at {row['resolution'] * 100:.0f} cm as a depth image (integrate_depth_image, "
                f"no-return pixels carved to {CAMERA_RANGE} m): {row['depth_image_ms']:.2f} ms"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=5, help="timed runs of each method (default 5)")
    parser.add_argument(
        "--kinds",
        nargs="+",
        default=None,
        help="scan kinds to run, by part of their name (table, 320x240, outdoor); default all",
    )
    parser.add_argument(
        "--resolutions",
        type=float,
        nargs="+",
        default=None,
        help="only the rows at these voxel sizes (metres; default all of each kind's own)",
    )
    parser.add_argument("--threads", type=int, default=None, help="grid threads per scan (default: the grid's)")
    parser.add_argument("--width", type=int, default=640, help="image width (default 640)")
    parser.add_argument("--height", type=int, default=480, help="image height (default 480)")
    args = parser.parse_args()
    run(
        repetitions=args.repetitions,
        kinds=args.kinds,
        resolutions=None if args.resolutions is None else tuple(args.resolutions),
        width=args.width,
        height=args.height,
        threads=args.threads,
    )


if __name__ == "__main__":
    main()
