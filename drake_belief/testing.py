"""Synthetic scans and an OctoMap reader, for checking the occupancy grid against OctoMap.

The tests and ``benchmarks/integrate_vs_octomap.py`` put the same clouds into
an :class:`~drake_belief.grid.OccupancyGrid` and into OctoMap (the ``pyoctomap``
binding, a test dependency: nothing here imports it) and compare the two maps
cell by cell. Pure numpy (and numba for reading the tree back):

- :func:`table_top_scene`: a pinhole depth image of a table top with a few
  boxes on it, the floor and a low partition (+inf beyond the camera's range);
  :func:`cloud_of` turns it into world points; :func:`table_top_grid` is the
  grid around it;
- :func:`outdoor_scene`: a rotating-lidar scan of a street-like scene;
  :func:`outdoor_grid` is the grid around it;
- :func:`octree_to_dense` reads an OctoMap tree's leaves onto a grid, and
  :func:`octomap_agreement` gives the fraction of cells on which the two maps
  agree;
- :func:`random_rotation`: a uniformly random rotation matrix, for tests and
  benchmarks at random poses.

Points are rounded to float32, as OctoMap stores them; the grids' origins are
multiples of their resolutions, so that their cells are OctoMap's voxels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drake_belief._jit import njit
from drake_belief.camera import PinholeIntrinsics
from drake_belief.grid import OccupancyGrid
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "CAMERA_RANGE",
    "LIDAR_HEIGHT",
    "LIDAR_RANGE",
    "cloud_of",
    "look_at",
    "octomap_agreement",
    "octree_to_dense",
    "outdoor_grid",
    "outdoor_scene",
    "random_rotation",
    "table_top_grid",
    "table_top_scene",
]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A (3, 3) rotation matrix drawn uniformly (the normalised quaternion of four standard normals)."""
    q = rng.standard_normal(4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# -- the table-top scene --------------------------------------------------------------------------------------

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


def table_top_grid(resolution: float) -> VoxelGrid:
    """The grid around the table-top scene (2 m x 2.2 m x 1.6 m) at ``resolution``."""
    shape = np.round((GRID_UPPER - GRID_LOWER) / resolution).astype(int)
    return VoxelGrid(tuple(int(n) for n in shape), resolution, tuple(float(v) for v in GRID_LOWER))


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
    boxes: list[tuple[tuple[float, ...], tuple[float, ...]]] = [((-30.0, -30.0, ground - 0.5), (30.0, 30.0, ground))]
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


def outdoor_grid(resolution: float) -> VoxelGrid:
    """The grid around the outdoor scene (60.8 m x 60.8 m x 6.4 m) at ``resolution``."""
    shape = np.round((OUTDOOR_UPPER - OUTDOOR_LOWER) / resolution).astype(int)
    return VoxelGrid(tuple(int(n) for n in shape), resolution, tuple(float(v) for v in OUTDOOR_LOWER))


# -- reading OctoMap back ---------------------------------------------------------------------------


@njit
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


@njit
def _rasterise(lows, sizes, values, offset, shape, log_odds, observed):
    for leaf in range(lows.shape[0]):
        size = sizes[leaf]
        for a in range(max(lows[leaf, 0] - offset[0], 0), min(lows[leaf, 0] + size - offset[0], shape[0])):
            for b in range(max(lows[leaf, 1] - offset[1], 0), min(lows[leaf, 1] + size - offset[1], shape[1])):
                for c in range(max(lows[leaf, 2] - offset[2], 0), min(lows[leaf, 2] + size - offset[2], shape[2])):
                    log_odds[a, b, c] = values[leaf]
                    observed[a, b, c] = True


def octree_to_dense(tree: Any, grid: VoxelGrid) -> tuple[np.ndarray, np.ndarray]:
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


def octomap_agreement(occupancy: OccupancyGrid, tree: Any) -> tuple[float, float, int]:
    """Fractions of cells that agree with OctoMap: over the grid, over cells either touched; mismatches.

    A cell agrees when both maps say the same observed / unobserved and, if observed, the same log-odds to
    1e-5. ``tree`` is a ``pyoctomap.OcTree`` (anything with OctoMap's ``write()``)."""
    log_odds, observed = octree_to_dense(tree, occupancy.grid)
    ours = occupancy.observed
    same = (ours == observed) & (~observed | (np.abs(occupancy.log_odds - log_odds) <= 1e-5))
    touched = ours | observed
    mismatches = int(np.count_nonzero(~same))
    return 1.0 - mismatches / same.size, 1.0 - mismatches / max(int(np.count_nonzero(touched)), 1), mismatches
