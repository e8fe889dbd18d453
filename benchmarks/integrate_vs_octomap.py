"""Depth-image clouds into an occupancy grid: drake-belief against OctoMap, side by side.

Synthesises (pure numpy) a 640x480 pinhole depth image of a table-top scene: a
table top 1.2 m x 0.8 m at 0.75 m height with a few boxes on it, the floor, and
a low partition behind the table; the camera looks down at the table from
about 1 m. Pixels that see nothing within the camera's range are +inf (Drake's
"too far"). The finite pixels, back-projected to world points (rounded to
float32, as OctoMap stores them), go into OctoMap's ``insertPointCloud`` (the
``pyoctomap`` binding; ``discretize = false``, ``lazy_eval = false``, no max
range) and into ``OccupancyGrid.integrate_points``, in one run, interleaved,
with a fresh map for every repetition, at 2 cm and 1 cm voxels. It prints the
median points per second of each and their ratio, and how many grid cells agree
after one scan (observed / unobserved, and log-odds to 1e-5; OctoMap's tree is
read back leaf by leaf): over all cells of the grid, and over the cells that
either map touched. The row "every ray" casts every ray without collapsing
duplicate endpoints (exact OctoMap semantics, slower). It also times
``integrate_depth_image`` on the image itself, with no-return pixels carving
free space up to the camera's range (OctoMap cannot do that from a cloud).

The grid's prior is 0.5 so that its log-odds are comparable with OctoMap's
(whose new nodes start at 0), and its origin is a multiple of the resolution so
that the cells are OctoMap's voxels.

Usage:
    .venv/bin/python benchmarks/integrate_vs_octomap.py [--repetitions N] [--resolutions R [R ...]]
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
    directions_C = np.stack(((columns - intrinsics.cx) / intrinsics.fx, (rows - intrinsics.cy) / intrinsics.fy,
                             np.ones_like(columns)), axis=-1)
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
    points_C = np.stack(((columns - intrinsics.cx) / intrinsics.fx * d, (rows - intrinsics.cy) / intrinsics.fy * d, d),
                        axis=1)
    points_W = points_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    return points_W.astype(np.float32).astype(np.float64), X_WC[:3, 3].astype(np.float32).astype(np.float64)


def grid_for(resolution: float) -> VoxelGrid:
    shape = np.round((GRID_UPPER - GRID_LOWER) / resolution).astype(int)
    return VoxelGrid(shape, resolution, GRID_LOWER)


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
        value = data[position:position + 4].view(np.float32)[0]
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
    data = np.frombuffer(stream[stream.index(b"data\n") + 5:], dtype=np.uint8)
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


def run(*, repetitions: int = 5, resolutions=(0.02, 0.01), width: int = 640, height: int = 480) -> list[dict]:
    """Time both on the same clouds, interleaved; print and return one row per resolution and method."""
    import pyoctomap

    depth, intrinsics, X_WC = table_top_scene(width, height)
    points_W, origin_W = cloud_of(depth, intrinsics, X_WC)
    num_points = points_W.shape[0]
    print(f"table-top depth image {width}x{height}: {num_points} finite points, "
          f"{int(np.isinf(depth).sum())} no-return pixels, median depth {np.median(depth[np.isfinite(depth)]):.2f} m; "
          f"{repetitions} repetitions, medians; numba threads {numba.get_num_threads()}")
    rows = []
    for resolution in resolutions:
        grid = grid_for(resolution)
        OccupancyGrid(grid).integrate_points(points_W[:100], origin_W)  # compile / load the kernels
        OccupancyGrid(grid).integrate_depth_image(depth, intrinsics, X_WC, max_range=CAMERA_RANGE)
        OccupancyGrid(grid).integrate_points(points_W[:100], origin_W, every_ray=True)
        times = {"octomap": [], "ours": [], "every ray": [], "depth image": []}
        for _ in range(repetitions):
            tree = pyoctomap.OcTree(resolution)
            start = time.perf_counter()
            tree.insertPointCloud(points_W, origin_W)
            times["octomap"].append(time.perf_counter() - start)
            occupancy = OccupancyGrid(grid, prior=0.5)
            start = time.perf_counter()
            occupancy.integrate_points(points_W, origin_W)
            times["ours"].append(time.perf_counter() - start)
            exact = OccupancyGrid(grid, prior=0.5)
            start = time.perf_counter()
            exact.integrate_points(points_W, origin_W, every_ray=True)
            times["every ray"].append(time.perf_counter() - start)
            carved = OccupancyGrid(grid, prior=0.5)
            start = time.perf_counter()
            stats = carved.integrate_depth_image(depth, intrinsics, X_WC, max_range=CAMERA_RANGE,
                                                 no_return_is_free=True)
            times["depth image"].append(time.perf_counter() - start)
        octomap_rate = num_points / float(np.median(times["octomap"]))
        for method, occupancy_used in (("octomap", None), ("ours", occupancy), ("every ray", exact)):
            rate = num_points / float(np.median(times[method]))
            row = {"resolution": resolution, "method": method, "points_per_second": rate,
                   "ratio": rate / octomap_rate}
            if occupancy_used is not None:
                row["agreement_all"], row["agreement_touched"], row["mismatches"] = agreement(occupancy_used, tree)
            rows.append(row)
        rows.append({"resolution": resolution, "method": "depth image", "ratio": float("nan"),
                     "points_per_second": depth.size / float(np.median(times["depth image"])),
                     "note": f"pixels/s; {stats.no_return_rays_carved} no-return rays carved to {CAMERA_RANGE} m, "
                             f"{stats.cells_freed} cells freed, {stats.cells_hit} hit"})
    _print_table(rows)
    return rows


def _print_table(rows: list[dict]) -> None:
    print(f"{'resolution':>10}  {'method':<12} {'points/s':>12} {'ratio':>7}  {'agree (all cells)':>17}  "
          f"{'agree (touched)':>15}  mismatches")
    for row in rows:
        ratio = "" if np.isnan(row["ratio"]) else f"{row['ratio']:.1f}x"
        line = f"{row['resolution'] * 100:>8.0f}cm  {row['method']:<12} {row['points_per_second']:>12,.0f} {ratio:>7}"
        if "agreement_all" in row:
            line += f"  {row['agreement_all']:>17.6%}  {row['agreement_touched']:>15.5%}  {row['mismatches']}"
        if "note" in row:
            line += f"  ({row['note']})"
        print(line)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=5, help="timed runs of each method (default 5)")
    parser.add_argument("--resolutions", type=float, nargs="+", default=[0.02, 0.01], help="voxel sizes in metres")
    parser.add_argument("--width", type=int, default=640, help="image width (default 640)")
    parser.add_argument("--height", type=int, default=480, help="image height (default 480)")
    args = parser.parse_args()
    run(repetitions=args.repetitions, resolutions=tuple(args.resolutions), width=args.width, height=args.height)


if __name__ == "__main__":
    main()
