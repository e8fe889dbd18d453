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

from drake_belief import OccupancyGrid, PinholeIntrinsics, VoxelGrid

# -- the scene --------------------------------------------------------------------------------------

CAMERA_RANGE = 2.5  # metres; farther pixels read +inf
GRID_LOWER = np.array([-1.0, -0.8, 0.0])
GRID_UPPER = np.array([1.0, 1.4, 1.6])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """X_WC of a camera (Drake's C: x right, y down, z forward) at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    X_WC = np.eye(4)
    X_WC[:3, 0], X_WC[:3, 1], X_WC[:3, 2], X_WC[:3, 3] = right, down, forward, eye
    return X_WC


def table_top_scene(width: int = 640, height: int = 480, X_WC: np.ndarray | None = None):
    """Depth image (float32, metres; +inf beyond the camera range), intrinsics and X_WC.

    The camera is at about 1 m from the table's centre, looking down at it, unless ``X_WC`` is given.
    """
    focal = 525.0 * width / 640.0
    intrinsics = PinholeIntrinsics(width, height, focal, focal, (width - 1) / 2.0, (height - 1) / 2.0)
    if X_WC is None:
        X_WC = look_at((0.05, -0.62, 1.5), (0.0, 0.1, 0.75))
    # Axis-aligned boxes (lower corner, upper corner) in W. Their faces are kept off the cell boundaries of
    # both resolutions, as real surfaces are: a surface exactly on a boundary makes every ray end in a tie.
    boxes = [
        ((-0.6, -0.3, 0.715), (0.6, 0.5, 0.745)),  # table top
        ((-0.253, -0.047, 0.745), (-0.083, 0.153, 0.947)),  # boxes on the table
        ((0.103, 0.097, 0.745), (0.283, 0.253, 0.837)),
        ((0.003, -0.203, 0.745), (0.073, -0.117, 0.993)),
        ((-0.447, 0.253, 0.745), (-0.297, 0.397, 0.803)),
        ((-3.0, -3.0, -0.02), (3.0, 3.0, 0.005)),  # floor
        ((-3.0, 1.005, 0.0), (3.0, 1.055, 1.103)),  # low partition behind the table
    ]
    columns, rows = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    directions_C = np.stack(
        ((columns - intrinsics.cx) / intrinsics.fx, (rows - intrinsics.cy) / intrinsics.fy, np.ones_like(columns)),
        axis=-1,
    )
    directions_W = directions_C @ X_WC[:3, :3].T  # per unit depth
    eye = X_WC[:3, 3]
    depth = np.full((height, width), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for lower, upper in boxes:
            t1 = (np.array(lower) - eye) / directions_W
            t2 = (np.array(upper) - eye) / directions_W
            t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
            hit = (t_far >= t_near) & (t_near > 0.0)
            depth = np.where(hit & (t_near < depth), t_near, depth)
    range_ = depth * np.linalg.norm(directions_C, axis=-1)
    depth[range_ > CAMERA_RANGE] = np.inf
    return depth.astype(np.float32), intrinsics, X_WC


def cloud_of(depth: np.ndarray, intrinsics: PinholeIntrinsics, X_WC: np.ndarray):
    """World points of the finite pixels and the camera position, both rounded to float32."""
    rows, columns = np.nonzero(np.isfinite(depth) & (depth > 0))
    d = depth[rows, columns].astype(np.float64)
    points_C = np.stack(
        ((columns - intrinsics.cx) / intrinsics.fx * d, (rows - intrinsics.cy) / intrinsics.fy * d, d), axis=1
    )
    points_W = points_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    return points_W.astype(np.float32).astype(np.float64), X_WC[:3, 3].astype(np.float32).astype(np.float64)


def grid_for(resolution: float) -> VoxelGrid:
    shape = np.round((GRID_UPPER - GRID_LOWER) / resolution).astype(int)
    return VoxelGrid(shape, resolution, GRID_LOWER)


# -- the outdoor scene ------------------------------------------------------------------------------

LIDAR_HEIGHT = 1.713  # metres above the ground; the sensor is at the origin (surfaces kept off cell boundaries)
LIDAR_RANGE = 30.0  # metres; farther returns are dropped (no return)
OUTDOOR_LOWER = np.array([-30.4, -30.4, -2.0])
OUTDOOR_UPPER = np.array([30.4, 30.4, 4.4])


def outdoor_scene(rings: int = 64, azimuths: int = 1600, seed: int = 3):
    """A rotating-lidar scan of a street-like scene: (points (N, 3), sensor origin), rounded to float32.

    The sensor is at the origin, 1.713 m above flat ground; ``rings`` beams from
    -24.8 to +2 degrees elevation, each sampled at ``azimuths`` angles (64 x 1600
    = 102,400 rays), see building walls (axis-aligned boxes 3-6 m high at 6-28 m),
    poles (0.3 m square, 4-6 m high) and the ground; returns beyond 30 m, and
    rays that see nothing, are dropped. Pure numpy.
    """
    rng = np.random.default_rng(seed)
    elevation = np.deg2rad(np.linspace(-24.8, 2.0, rings))
    azimuth = np.linspace(0.0, 2.0 * np.pi, azimuths, endpoint=False) + 0.000713
    elevation, azimuth = np.meshgrid(elevation, azimuth, indexing="ij")
    directions = np.stack(
        (np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)), axis=-1
    ).reshape(-1, 3)
    ground = -LIDAR_HEIGHT
    boxes = [((-30.0, -30.0, ground - 0.5), (30.0, 30.0, ground))]  # the ground
    for side in range(4):  # a street: a row of buildings on each side, the street's ends closed by walls
        for _ in range(6):
            along = rng.uniform(-26.0, 22.0)
            length = rng.uniform(3.0, 8.0)
            distance = rng.uniform(6.0, 28.0) if side >= 2 else rng.uniform(6.0, 12.0)
            depth = rng.uniform(2.0, 6.0)
            height = ground + rng.uniform(3.0, 6.0)
            near = distance if side % 2 == 0 else -distance - depth
            lower = [along, near, ground]
            upper = [along + length, near + depth, height]
            if side >= 2:  # across the street's axis
                lower[0], lower[1], upper[0], upper[1] = near, along, near + depth, along + length
            boxes.append((tuple(lower), tuple(upper)))
    for _ in range(40):  # poles and posts
        x, y = rng.uniform(-27.0, 27.0, size=2)
        if np.hypot(x, y) < 2.0:
            continue
        boxes.append(((x - 0.15, y - 0.15, ground), (x + 0.15, y + 0.15, ground + rng.uniform(4.0, 6.0))))
    distance = np.full(directions.shape[0], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for lower, upper in boxes:
            lower, upper = np.array(lower) + 0.00137, np.array(upper) + 0.00137  # off the cell boundaries
            t1 = lower / directions
            t2 = upper / directions
            t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
            hit = (t_far >= t_near) & (t_near > 0.0)
            distance = np.where(hit & (t_near < distance), t_near, distance)
    keep = distance <= LIDAR_RANGE
    points = directions[keep] * distance[keep, None]
    return points.astype(np.float32).astype(np.float64), np.zeros(3)


def outdoor_grid_for(resolution: float) -> VoxelGrid:
    shape = np.round((OUTDOOR_UPPER - OUTDOOR_LOWER) / resolution).astype(int)
    return VoxelGrid(shape, resolution, OUTDOOR_LOWER)


# -- reading OctoMap back ---------------------------------------------------------------------------


@numba.njit  # not cached: this file also runs as __main__ and is loaded by path in the tests
def _parse_octree(data):
    """Leaves of an OctoMap ``.ot`` stream: lowest key corner (n, 3), edge in finest cells, log-odds."""
    capacity = data.size // 5 + 1
    lows = np.empty((capacity, 3), dtype=np.int64)
    sizes = np.empty(capacity, dtype=np.int64)
    values = np.empty(capacity, dtype=np.float32)
    stack_low = np.zeros((20, 3), dtype=np.int64)
    stack_size = np.zeros(20, dtype=np.int64)
    stack_children = np.zeros(20, dtype=np.int64)
    stack_next = np.zeros(20, dtype=np.int64)
    if data.size < 5:
        return lows[:0], sizes[:0], values[:0]
    count = 0
    # A node is a float32 log-odds then one byte with a bit per existing child (OcTreeBaseImpl::writeNodesRecurs).
    root_value = data[0:4].view(np.float32)[0]
    stack_size[0] = 1 << 16
    stack_children[0] = data[4]
    position = 5
    if data[4] == 0:
        lows[0, :] = 0
        sizes[0] = 1 << 16
        values[0] = root_value
        return lows[:1], sizes[:1], values[:1]
    depth = 0
    while depth >= 0:
        child = stack_next[depth]
        if child >= 8:
            depth -= 1
            continue
        stack_next[depth] = child + 1
        if not (stack_children[depth] >> child) & 1:
            continue
        half = stack_size[depth] // 2
        x = stack_low[depth, 0] + (child & 1) * half
        y = stack_low[depth, 1] + ((child >> 1) & 1) * half
        z = stack_low[depth, 2] + ((child >> 2) & 1) * half
        value = data[position : position + 4].view(np.float32)[0]
        children = data[position + 4]
        position += 5
        if children == 0:
            lows[count, 0], lows[count, 1], lows[count, 2] = x, y, z
            sizes[count] = half
            values[count] = value
            count += 1
        else:
            depth += 1
            stack_low[depth, 0], stack_low[depth, 1], stack_low[depth, 2] = x, y, z
            stack_size[depth] = half
            stack_children[depth] = children
            stack_next[depth] = 0
    return lows[:count], sizes[:count], values[:count]


@numba.njit  # not cached: this file also runs as __main__ and is loaded by path in the tests
def _rasterise(lows, sizes, values, offset, shape, log_odds, observed):
    for leaf in range(lows.shape[0]):
        size = sizes[leaf]
        for a in range(max(lows[leaf, 0] - offset[0], 0), min(lows[leaf, 0] + size - offset[0], shape[0])):
            for b in range(max(lows[leaf, 1] - offset[1], 0), min(lows[leaf, 1] + size - offset[1], shape[1])):
                for c in range(max(lows[leaf, 2] - offset[2], 0), min(lows[leaf, 2] + size - offset[2], shape[2])):
                    log_odds[a, b, c] = values[leaf]
                    observed[a, b, c] = True


def octree_to_dense(tree, grid: VoxelGrid) -> tuple[np.ndarray, np.ndarray]:
    """OctoMap's leaves (pruned ones expanded) on ``grid``: float32 log-odds and bool "node exists".

    The grid origin must be a multiple of the tree's resolution.
    """
    stream = tree.write()
    data = np.frombuffer(stream[stream.index(b"data\n") + 5 :], dtype=np.uint8)
    lows, sizes, values = _parse_octree(data)
    offset = np.round(grid.origin / grid.resolution).astype(np.int64) + (1 << 15)  # OctoMap's tree_max_val
    log_odds = np.zeros(grid.shape, dtype=np.float32)
    observed = np.zeros(grid.shape, dtype=bool)
    _rasterise(lows, sizes, values, offset, np.array(grid.shape, dtype=np.int64), log_odds, observed)
    return log_odds, observed


def agreement(occupancy: OccupancyGrid, tree) -> tuple[float, float, int]:
    """Fractions of cells that agree with OctoMap: over the grid, over cells either touched; mismatches."""
    log_odds, observed = octree_to_dense(tree, occupancy.grid)
    ours = occupancy.observed
    same = (ours == observed) & (~observed | (np.abs(occupancy.log_odds - log_odds) <= 1e-5))
    touched = ours | observed
    mismatches = int(np.count_nonzero(~same))
    return 1.0 - mismatches / same.size, 1.0 - mismatches / max(int(np.count_nonzero(touched)), 1), mismatches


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
            "grid": grid_for,
            "resolutions": (0.02, 0.01),
            "image": (depth, intrinsics, X_WC),
        },
        {
            "name": "table top 320x240",
            "points": small_points_W,
            "origin": origin_W,
            "grid": grid_for,
            "resolutions": (0.02, 0.01),
        },
        {
            "name": f"outdoor lidar {rings}x{azimuths}",
            "points": outdoor_points,
            "origin": outdoor_origin,
            "grid": outdoor_grid_for,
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
                all_cells, touched, mismatches = agreement(occupancy_used, tree)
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
