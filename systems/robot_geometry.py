"""The robot's collision geometry as grid cells and point masks, through Drake's queries.

Both questions the belief stack asks of the robot's body reduce to "is the
signed distance from this point to the robot at most t?":

- :func:`cells_inside`: cells wholly inside the robot (Sec. VI-C of the paper),
  t = -(sqrt(3)/2)·resolution at the cell centre;
- :func:`points_within_distance`: depth points on or near the robot (the robot
  seeing itself is not evidence), t = the padding margin.

Shapes the compiled kernel knows (``drake_belief.systems.kernel_shapes``:
spheres, cylinders, boxes, capsules, ``Convex`` shapes and closed convex
``Mesh`` shapes) are answered by it, with the signed distance Drake computes
at each point or cell centre of the shapes' bounds; an answer within 1e-9 m of
the threshold is left to Drake's query. The other shapes, and those undecided
points, go to Drake's ``QueryObject.ComputeSignedDistanceToPoint``
(:func:`drake_cells_inside`, :func:`drake_points_within_distance`: the
reference path, for every shape). One query per point costs a few
microseconds, too slow for every candidate cell of the robot at every step. The signed
distance to a union of shapes, min_g phi_g, is 1-Lipschitz, so one query at the
centre c of a block of points that lie within r of c bounds every point's
distance to [D - r, D + r]: the block is decided whole when that interval is
clear of t, and split in eight otherwise (for convex shapes a tangent-plane
bound also rules out points of a block). Only points within about one block
radius of the level set phi = t are queried one by one, each with the same query
as the brute-force reference, so the result is that reference's exactly.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, GeometryId, QueryObject, Sphere
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from drake_belief import _cell_sweep, _point_distance, _shape_distance
from drake_belief.errors import InvalidParameterError
from drake_belief.systems.kernel_shapes import capsule_shapes, compiled_shapes, primitive_shape
from drake_belief.voxel_grid import VoxelGrid

# Blocks are decided only when their distance interval clears the threshold by
# this much, which covers Drake's point-distance error (<= 6e-15 m for every
# shape but the ellipsoid) with a wide margin.
_DECISION_MARGIN = 1e-9
# Block edge (metres) at the top of the hierarchy: about a robot link's radius.
_TOP_BLOCK_SIZE = 0.08
# Levels of the block hierarchy below the top blocks (the finest block is top / 2^levels).
_LEVELS = 16
# The tangent-plane bound is tried on blocks up to this edge (metres).
_HYPERPLANE_MAX_BLOCK_SIZE = 0.05
# Shapes whose signed distance Drake computes exactly and which are convex.
_CONVEX_SHAPES = (Box, Capsule, Convex, Cylinder, Sphere)


def robot_geometry_ids(plant: MultibodyPlant, model_instances: Iterable[ModelInstanceIndex]) -> list[GeometryId]:
    """Collision (proximity) geometry ids of every body of the given model instances.

    Raises:
        InvalidParameterError: a model instance that does not exist in the plant (named in the
            message), or a plant not registered with a SceneGraph.
    """
    instances = list(model_instances)
    if not plant.geometry_source_is_registered():
        raise InvalidParameterError("the plant is not registered with a SceneGraph, so the robot has no geometry")
    count = plant.num_model_instances()
    ids: list[GeometryId] = []
    for instance in instances:
        if not isinstance(instance, ModelInstanceIndex):
            raise InvalidParameterError(f"robot model instance {instance!r} is not a ModelInstanceIndex")
        if not 0 <= int(instance) < count:
            raise InvalidParameterError(
                f"robot model instance {int(instance)} does not exist: the plant has {count} model instances"
            )
        for body_index in plant.GetBodyIndices(instance):
            ids.extend(plant.GetCollisionGeometriesForBody(plant.get_body(body_index)))
    return ids


def geometry_aabbs_W(query_object: QueryObject, geometry_ids: Sequence[GeometryId]) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounds (lower (G, 3), upper (G, 3)) of geometries, from Drake's OBBs."""
    inspector = query_object.inspector()
    lower = np.empty((len(geometry_ids), 3))
    upper = np.empty((len(geometry_ids), 3))
    for g, geometry_id in enumerate(geometry_ids):
        obb = inspector.GetObbInGeometryFrame(geometry_id)
        if obb is None:  # a shape Drake has no box for (e.g. a half space): unbounded
            lower[g], upper[g] = -np.inf, np.inf
            continue
        X_WB = query_object.GetPoseInWorld(geometry_id).multiply(obb.pose())
        radius = np.abs(X_WB.rotation().matrix()) @ obb.half_width()
        lower[g] = X_WB.translation() - radius
        upper[g] = X_WB.translation() + radius
    return lower, upper


@dataclass(frozen=True)
class GeometrySnapshot:
    """What the queries of one step need to know of the robot's geometries, computed once.

    Attributes:
        ids: the geometries.
        convex: those whose signed distance function is convex (convex shapes, computed exactly).
        lower, upper: (G, 3) world axis-aligned bounds, in the order of ``geometry_ids``
            (see :func:`geometry_aabbs_W`).
    """

    ids: frozenset
    convex: frozenset
    lower: np.ndarray
    upper: np.ndarray


def geometry_snapshot(query_object: QueryObject, geometry_ids: Sequence[GeometryId]) -> GeometrySnapshot:
    """The :class:`GeometrySnapshot` of the geometries at ``query_object``'s poses."""
    inspector = query_object.inspector()
    lower, upper = geometry_aabbs_W(query_object, geometry_ids)
    return GeometrySnapshot(
        ids=frozenset(geometry_ids),
        convex=frozenset(g for g in geometry_ids if isinstance(inspector.GetShape(g), _CONVEX_SHAPES)),
        lower=lower,
        upper=upper,
    )


def _classify(
    query_object: QueryObject,
    geometry: GeometrySnapshot,
    points: np.ndarray,
    threshold: float,
    block_origin: np.ndarray,
    top_block_size: float,
) -> np.ndarray:
    """Bool (N,): min_g phi_g(point) <= threshold, by pruning over a hierarchy of blocks.

    A block of points within r of its query point c is decided whole when
    D + r <= t (every point inside, Lipschitz) or D - r > t (none inside), with
    D = min_g phi_g(c). For convex shapes phi_g is convex, so a point p of an
    undecided block is also outside when phi_g(c) + grad phi_g(c) . (p - c) > t
    for every geometry g near c (supporting-hyperplane bound). Blocks of one
    point are decided by the query at that point, as the reference would.
    """
    geometry_ids, convex = geometry.ids, geometry.convex
    result = np.zeros(points.shape[0], dtype=bool)
    # Points in Z order (a Morton code over a lattice of 2^levels steps inside each top
    # block), so the blocks of every level are contiguous runs and no level has to sort.
    top_keys = np.floor((points - block_origin) / top_block_size).astype(np.int64)
    top_keys -= top_keys.min(axis=0)
    top_code = np.ravel_multi_index(top_keys.T, top_keys.max(axis=0) + 1).astype(np.uint64)
    levels = min(_LEVELS, (63 - int(top_code.max()).bit_length()) // 3)
    if levels < 1:
        raise InvalidParameterError(f"{points.shape[0]} points span too many blocks of {top_block_size} m")
    low = np.floor(
        ((points - block_origin) / top_block_size - np.floor((points - block_origin) / top_block_size)) * 2.0**levels
    ).astype(np.int64)
    low = np.clip(low, 0, (1 << levels) - 1).astype(np.uint64)
    codes = (
        (top_code << np.uint64(3 * levels))
        | _part1by2(low[:, 0])
        | (_part1by2(low[:, 1]) << np.uint64(1))
        | (_part1by2(low[:, 2]) << np.uint64(2))
    )
    pending = np.argsort(codes, kind="stable")
    compute = query_object.ComputeSignedDistanceToPoint
    level = 0
    while pending.size:
        members = points[pending]
        if level > levels:  # points in one quantum never separate: query each one
            starts = np.arange(pending.shape[0])
        else:
            keys = codes[pending] >> np.uint64(3 * (levels - level))
            starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        counts = np.diff(np.r_[starts, pending.shape[0]])
        num_blocks = starts.shape[0]
        centres = np.add.reduceat(members, starts, axis=0) / counts[:, None]
        block_of = np.repeat(np.arange(num_blocks), counts)
        offsets = members - centres[block_of]
        radius = np.maximum.reduceat(np.sqrt(np.einsum("ij,ij->i", offsets, offsets)), starts)
        single = counts == 1
        radius[single] = 0.0
        query_thresholds = (threshold + _DECISION_MARGIN + radius).tolist()
        # The queries: the only per-block Python work.
        pair_block, pair_distance, pair_result = [], [], []
        for b, centre in enumerate(centres):
            for found in compute(centre, query_thresholds[b]):
                if found.id_G in geometry_ids:
                    pair_block.append(b)
                    pair_distance.append(found.distance)
                    pair_result.append(found)
        pair_block_array = np.asarray(pair_block, dtype=np.int64)
        pair_distance_array = np.asarray(pair_distance, dtype=np.float64)
        nearest = np.full(num_blocks, np.inf)
        np.minimum.at(nearest, pair_block_array, pair_distance_array)
        block_decided = (nearest - radius > threshold + _DECISION_MARGIN) | single
        block_inside = np.where(single, nearest <= threshold, nearest + radius <= threshold - _DECISION_MARGIN)
        block_decided |= block_inside
        point_decided = block_decided[block_of]
        if top_block_size * 0.5**level <= _HYPERPLANE_MAX_BLOCK_SIZE:  # on big blocks it rarely decides a point
            _hyperplane_outside(
                query_object,
                convex,
                threshold,
                block_decided,
                block_of,
                offsets,
                pair_block_array,
                pair_distance_array,
                pair_result,
                point_decided,
            )
        inside = block_inside[block_of] & point_decided
        result[pending[inside]] = True
        pending = pending[~point_decided]
        level += 1
    return result


def _part1by2(values: np.ndarray) -> np.ndarray:
    """Spread the low 21 bits of each value to every third bit (for a 3-D Morton code)."""
    x = values.astype(np.uint64) & np.uint64(0x1FFFFF)
    x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
    return x


def _hyperplane_outside(
    query_object,
    convex,
    threshold,
    block_decided,
    block_of,
    offsets,
    pair_block,
    pair_distance,
    pair_result,
    point_decided,
) -> None:
    """Mark points of undecided blocks that every nearby convex geometry's tangent plane rules out."""
    open_pair = np.flatnonzero(~block_decided[pair_block]) if pair_block.size else pair_block
    if open_pair.size == 0:
        return
    is_convex = np.array([pair_result[k].id_G in convex for k in open_pair], dtype=bool)
    eligible_block = np.zeros(block_decided.shape[0], dtype=bool)
    eligible_block[np.unique(pair_block[open_pair])] = True
    eligible_block[pair_block[open_pair[~is_convex]]] = False
    open_pair = open_pair[eligible_block[pair_block[open_pair]]]
    if open_pair.size == 0:
        return
    gradients = np.array([pair_result[k].grad_W for k in open_pair]).reshape(-1, 3)
    distances = pair_distance[open_pair]
    blocks = pair_block[open_pair]  # increasing: pairs were appended block by block
    pair_start = np.searchsorted(blocks, np.arange(block_decided.shape[0]), side="left")
    pair_count = np.searchsorted(blocks, np.arange(block_decided.shape[0]), side="right") - pair_start
    points = np.flatnonzero(eligible_block[block_of] & ~point_decided)
    if points.size == 0:
        return
    per_point = pair_count[block_of[points]]
    entry_point = np.repeat(points, per_point)
    first = np.cumsum(per_point) - per_point
    entry_pair = (
        np.arange(entry_point.shape[0])
        - np.repeat(first, per_point)
        + np.repeat(pair_start[block_of[points]], per_point)
    )
    bound = distances[entry_pair] + np.einsum("ij,ij->i", offsets[entry_point], gradients[entry_pair])
    lowest = np.minimum.reduceat(bound, first)
    point_decided[points[lowest > threshold + _DECISION_MARGIN]] = True


def points_within_distance(
    query_object: QueryObject,
    geometry_ids: Sequence[GeometryId],
    points_W: np.ndarray,
    distance: float,
    *,
    snapshot: GeometrySnapshot | None = None,
) -> np.ndarray:
    """Bool (N,): is each point's signed distance to the geometries at most ``distance``.

    The signed distance to several geometries is the least of the distances to
    each (negative inside). Non-finite points are never within. Exactly the
    answer of querying ``ComputeSignedDistanceToPoint`` at every point: the
    kernel's shapes (``drake_belief.systems.kernel_shapes``) by the compiled
    closed form, with every point within 1e-9 m of ``distance`` decided by
    Drake's query, and the other shapes by Drake's queries
    (:func:`drake_points_within_distance`). Each point visits only the shapes
    listed in its bin of a coarse grid over their grown boxes
    (``drake_belief._point_distance``), and stops at the first shape that puts
    it clearly within, which changes no answer.

    Args:
        snapshot: :func:`geometry_snapshot` of these geometries at this query
            object, when the caller has it already (saves computing it again).
    """
    points = np.asarray(points_W, dtype=np.float64).reshape(-1, 3)
    result = np.zeros(points.shape[0], dtype=bool)
    if not len(geometry_ids) or points.shape[0] == 0:
        return result
    compiled = compiled_shapes(query_object.inspector(), geometry_ids)
    if not compiled.ids:
        return drake_points_within_distance(query_object, geometry_ids, points, distance, snapshot=snapshot)
    limit = float(distance)
    # Non-finite points are neither within nor undecided. (C order: the kernel's one compiled layout.)
    result, undecided = _point_distance.points_within_threshold(
        np.ascontiguousarray(points),
        compiled.world_poses(query_object),
        compiled.kinds,
        compiled.params,
        limit,
        _shape_distance.AMBIGUITY,
        _point_distance.bins_for(points.shape[0]),
        *compiled.hulls.arrays(),
    )
    if undecided.size:
        result[undecided] = drake_points_within_distance(query_object, compiled.ids, points[undecided], limit)
    if compiled.slow_ids:
        rest = np.flatnonzero(~result & np.all(np.isfinite(points), axis=1))
        result[rest] = drake_points_within_distance(query_object, compiled.slow_ids, points[rest], limit)
    return result


def drake_points_within_distance(
    query_object: QueryObject,
    geometry_ids: Sequence[GeometryId],
    points_W: np.ndarray,
    distance: float,
    *,
    snapshot: GeometrySnapshot | None = None,
) -> np.ndarray:
    """:func:`points_within_distance` by Drake's point queries alone (the reference, for every shape).

    Args:
        snapshot: :func:`geometry_snapshot` of these geometries at this query
            object, when the caller has it already (saves computing it again).
    """
    points = np.asarray(points_W, dtype=np.float64).reshape(-1, 3)
    result = np.zeros(points.shape[0], dtype=bool)
    if not len(geometry_ids) or points.shape[0] == 0:
        return result
    geometry = snapshot if snapshot is not None else geometry_snapshot(query_object, geometry_ids)
    lower, upper = geometry.lower, geometry.upper
    finite = np.all(np.isfinite(points), axis=1)
    candidates = np.flatnonzero(finite)
    if candidates.size == 0:
        return result
    candidate_points = points[candidates]
    slack = max(float(distance), 0.0) + 1e-6
    # First the union of the boxes (one pass over all points), then each box.
    in_union = np.all(
        (candidate_points >= lower.min(axis=0) - slack) & (candidate_points <= upper.max(axis=0) + slack), axis=1
    )
    candidates, candidate_points = candidates[in_union], candidate_points[in_union]
    near = np.zeros(candidates.shape[0], dtype=bool)
    for g in range(lower.shape[0]):
        near |= np.all((candidate_points >= lower[g] - slack) & (candidate_points <= upper[g] + slack), axis=1)
    candidates = candidates[near]
    if candidates.size == 0:
        return result
    result[candidates] = _classify(
        query_object,
        geometry,
        points[candidates],
        float(distance),
        block_origin=points[candidates].min(axis=0),
        top_block_size=_TOP_BLOCK_SIZE,
    )
    return result


def cells_inside(
    query_object: QueryObject,
    grid: VoxelGrid,
    geometry_ids: Sequence[GeometryId],
    *,
    snapshot: GeometrySnapshot | None = None,
) -> np.ndarray:
    """Bool array of ``grid.shape``: cells wholly inside the given geometries.

    A cell counts when the signed distance from its centre to the geometries is
    at most -(sqrt(3)/2)·resolution, so no corner can stick out (Sec. VI-C).
    The answer equals querying Drake's point signed distance at every cell: the
    kernel's shapes (``drake_belief.systems.kernel_shapes``) are tested by the
    compiled sweep of ``drake_belief._cell_sweep`` at the cells of their
    bounds, the cells within 1e-9 m of the threshold decided by Drake's query,
    and the other shapes by Drake's queries (:func:`drake_cells_inside`).

    Args:
        query_object: the SceneGraph's query object (geometry poses of the current context).
        grid: the voxel grid.
        geometry_ids: the robot's geometries (see :func:`robot_geometry_ids`).
        snapshot: :func:`geometry_snapshot` of these geometries at this query
            object, when the caller has it already (saves computing it again).
    """
    if not len(geometry_ids):
        return np.zeros(grid.shape, dtype=bool)
    compiled = compiled_shapes(query_object.inspector(), geometry_ids)
    if not compiled.ids:
        return drake_cells_inside(query_object, grid, geometry_ids, snapshot=snapshot)
    threshold = -np.sqrt(3.0) / 2.0 * grid.resolution
    mask = np.zeros(grid.num_cells, dtype=bool)
    none = np.zeros(0, dtype=np.int64)
    arguments = (np.asarray(grid.shape, dtype=np.int64), np.asarray(grid.origin, dtype=np.float64))
    arguments += (float(grid.resolution), 0.0, float(threshold), np.ones(1, dtype=np.bool_))
    rows = _cell_sweep.sweep_cells_shared(
        compiled.world_poses(query_object)[None],
        (none, none, np.zeros((0, 3))),
        (np.arange(compiled.kinds.size), compiled.kinds, compiled.params),
        arguments,
        np.zeros(1, dtype=np.bool_),
        mask,
        compiled.hulls.arrays(),
        1,  # one thread: the parts of a single configuration's sweep cost about what they save
        1024,
    )
    cells = np.unique(rows[:, 1])
    cells = cells[~mask[cells]]
    if cells.size:
        mask[cells] = drake_points_within_distance(query_object, compiled.ids, grid.flat_cell_center(cells), threshold)
    mask = mask.reshape(grid.shape)
    if compiled.slow_ids:
        mask |= drake_cells_inside(query_object, grid, compiled.slow_ids)
    return mask


def drake_cells_inside(
    query_object: QueryObject,
    grid: VoxelGrid,
    geometry_ids: Sequence[GeometryId],
    *,
    snapshot: GeometrySnapshot | None = None,
) -> np.ndarray:
    """:func:`cells_inside` by Drake's point queries alone (the reference, for every shape).

    Only cells whose centres lie in some geometry's bounding box are examined,
    by the block hierarchy of this module's docstring.

    Args:
        query_object: the SceneGraph's query object (geometry poses of the current context).
        grid: the voxel grid.
        geometry_ids: the robot's geometries (see :func:`robot_geometry_ids`).
        snapshot: :func:`geometry_snapshot` of these geometries at this query
            object, when the caller has it already (saves computing it again).
    """
    mask = np.zeros(grid.shape, dtype=bool)
    if not len(geometry_ids):
        return mask
    geometry = snapshot if snapshot is not None else geometry_snapshot(query_object, geometry_ids)
    threshold = -np.sqrt(3.0) / 2.0 * grid.resolution
    lower, upper = geometry.lower, geometry.upper
    # A centre at depth |threshold| inside a shape lies in its box shrunk by that much.
    lower = np.maximum(lower - threshold, grid.origin)
    upper = np.minimum(upper + threshold, grid.upper)  # (also bounds unbounded shapes)
    candidate = np.zeros(grid.shape, dtype=bool)
    for g in range(lower.shape[0]):
        begin, end = grid.index_range_of_box(lower[g], upper[g])
        if np.all(end > begin):
            candidate[begin[0] : end[0], begin[1] : end[1], begin[2] : end[2]] = True
    ijk = np.argwhere(candidate)
    if ijk.shape[0] == 0:
        return mask
    resolution = grid.resolution
    # Blocks of 2^k cells aligned with the grid, so that each block holds whole cells.
    top = resolution * 2.0 ** max(0, int(np.ceil(np.log2(_TOP_BLOCK_SIZE / resolution))))
    inside = _classify(
        query_object,
        geometry,
        grid.cell_center(ijk),
        threshold,
        block_origin=np.asarray(grid.origin, dtype=np.float64),
        top_block_size=top,
    )
    mask[tuple(ijk[inside].T)] = True
    return mask


def within_some_sphere(points: np.ndarray, centres: np.ndarray, radii: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Bool (N,): is each point within radii[g] of centres[g] for some g."""
    result = np.zeros(points.shape[0], dtype=bool)
    for start in range(0, points.shape[0], chunk):
        block = points[start : start + chunk]
        squared = ((block[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
        result[start : start + chunk] = np.any(squared <= (radii * radii)[None, :], axis=1)
    return result


def displacement_bounds(
    plant: MultibodyPlant, inspector, robot_model_instances: Sequence[ModelInstanceIndex]
) -> np.ndarray:
    """(plant.num_positions(),) L_k: a geometry point moves at most L_k per unit of position k.

    Revolute joints: the largest distance from the joint's origin to any
    collision-geometry point outboard of it (configuration independent, by the
    triangle inequality down the tree). Prismatic joints: 1. Positions of
    other model instances: 0 (they are not the robot's and do not move it).

    Raises:
        InvalidParameterError: a robot joint that is neither revolute,
            prismatic nor weld (for example a floating base), named in the message.
    """
    instances = {int(i) for i in robot_model_instances}
    children: dict[int, list] = {}
    for joint_index in plant.GetJointIndices():
        joint = plant.get_joint(joint_index)
        children.setdefault(int(joint.parent_body().index()), []).append(joint)

    def travel(joint) -> float:
        if joint.type_name() != "prismatic":
            return 0.0
        limits = np.concatenate([joint.position_lower_limits(), joint.position_upper_limits()])
        if not np.all(np.isfinite(limits)):
            raise InvalidParameterError(f"prismatic joint {joint.name()!r} has unbounded limits {limits.tolist()}")
        return float(np.max(np.abs(limits)))

    def reach(body, point: np.ndarray) -> float:
        """Largest distance from ``point`` (in ``body``'s frame) to any collision point on or outboard of body."""
        best = 0.0
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            obb = inspector.GetObbInGeometryFrame(geometry_id)
            X_BG = inspector.GetPoseInFrame(geometry_id)
            if obb is None:
                raise InvalidParameterError(f"robot geometry {inspector.GetName(geometry_id)!r} is unbounded")
            centre = X_BG.multiply(obb.pose().translation())
            best = max(best, float(np.linalg.norm(centre - point) + np.linalg.norm(obb.half_width())))
        for joint in children.get(int(body.index()), []):
            p_BF = joint.frame_on_parent().GetFixedPoseInBodyFrame().translation()
            p_CM = joint.frame_on_child().GetFixedPoseInBodyFrame().translation()
            best = max(best, float(np.linalg.norm(p_BF - point)) + travel(joint) + reach(joint.child_body(), p_CM))
        return best

    bounds = np.zeros(plant.num_positions())
    for joint_index in plant.GetJointIndices():
        joint = plant.get_joint(joint_index)
        if joint.num_positions() == 0:
            continue
        if int(joint.model_instance()) not in instances:
            continue
        kind = joint.type_name()
        start = joint.position_start()
        if kind == "revolute":
            p_CM = joint.frame_on_child().GetFixedPoseInBodyFrame().translation()
            # pydrake's stubs type returned vectors as ndarray[float64, ...] (the dtype where the shape goes).
            bounds[start] = reach(joint.child_body(), p_CM)  # pyright: ignore[reportArgumentType]
        elif kind == "prismatic":
            bounds[start] = 1.0
        else:
            raise InvalidParameterError(
                f"joint {joint.name()!r} of type {kind!r}: only revolute and prismatic robot joints are supported"
            )
    return bounds


__all__ = [
    "capsule_shapes",
    "displacement_bounds",
    "primitive_shape",
    "within_some_sphere",
    "GeometrySnapshot",
    "cells_inside",
    "drake_cells_inside",
    "drake_points_within_distance",
    "geometry_aabbs_W",
    "geometry_snapshot",
    "points_within_distance",
    "robot_geometry_ids",
]
