"""The cells of object parts at many poses: the voxelisation of every part shape.

:func:`voxelise_parts` is the one place a type's parts become cells: the pose
samples (:mod:`drake_belief.hypotheses`), the dense templates
(:mod:`drake_belief._typed_dense`) and through them fusion all call it. A cell
belongs to a part when its centre lies inside the part (the rule of
:mod:`drake_belief.parts`), and to a type when it belongs to any of its parts.
Each shape has a compiled kernel (:mod:`drake_belief._voxelise` for boxes,
:mod:`drake_belief._part_kernels` for the others).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_belief._part_kernels import CAPSULE, CYLINDER, SPHERE, mesh_footprints_kernel, round_footprints_kernel
from drake_belief._voxelise import box_footprints_kernel, merge_footprints_kernel
from drake_belief.errors import InvalidGeometryError
from drake_belief.parts import PART_TYPES, BoxPart, CapsulePart, CylinderPart, MeshPart, ObjectPart, SpherePart
from drake_belief.voxel_grid import VoxelGrid


def part_key(part: ObjectPart) -> tuple:
    """A hashable key equal for parts of the same shape, size and pose (their cells are equal)."""
    pose = np.asarray(part.X_OB).tobytes()
    if isinstance(part, BoxPart):
        return ("box", tuple(part.size), pose)
    if isinstance(part, CylinderPart):
        return ("cylinder", part.radius, part.length, pose)
    if isinstance(part, SpherePart):
        return ("sphere", part.radius, pose)
    if isinstance(part, CapsulePart):
        return ("capsule", part.radius, part.length, pose)
    vertices = np.asarray(part.vertices)
    triangles = np.asarray(part.triangles)
    return ("mesh", vertices.tobytes(), triangles.tobytes(), np.asarray(part.scale).tobytes(), pose)


def mesh_vertices(part: MeshPart) -> np.ndarray:
    """(V, 3) the mesh's vertices in its own frame, scaled."""
    return np.asarray(part.vertices, dtype=np.float64) * np.asarray(part.scale, dtype=np.float64)


def part_bounding_points(part: ObjectPart) -> np.ndarray:
    """(M, 3) points in the object frame whose convex hull holds the part.

    The corners of the part's box in its own frame (for a mesh, its vertices), moved by ``X_OB``.
    """
    if isinstance(part, MeshPart):
        local = mesh_vertices(part)
    else:
        if isinstance(part, BoxPart):
            half = np.asarray(part.size) / 2.0
        elif isinstance(part, CylinderPart):
            half = np.array([part.radius, part.radius, part.length / 2.0])
        elif isinstance(part, SpherePart):
            half = np.full(3, part.radius)
        else:
            half = np.array([part.radius, part.radius, part.length / 2.0 + part.radius])
        signs = np.array(np.meshgrid([-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0], indexing="ij")).reshape(3, -1).T
        local = signs * half
    X_OB = np.asarray(part.X_OB)
    return local @ X_OB[:3, :3].T + X_OB[:3, 3]


def part_footprints(grid: VoxelGrid, part: ObjectPart, X_WOs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells of one part at N object poses: ``(indices, offsets)`` as :func:`voxelise_parts` returns.

    ``X_WOs`` must be a finite (N, 4, 4) float64 array of rigid transforms (not checked here).
    """
    X_WBs = np.ascontiguousarray(X_WOs @ np.asarray(part.X_OB, dtype=np.float64))
    origin = np.asarray(grid.origin, dtype=np.float64)
    resolution = float(grid.resolution)
    shape = np.array(grid.shape, dtype=np.int64)
    if isinstance(part, BoxPart):
        return box_footprints_kernel(X_WBs, np.asarray(part.size, dtype=np.float64) / 2.0, origin, resolution, shape)
    if isinstance(part, CylinderPart):
        return round_footprints_kernel(X_WBs, CYLINDER, part.radius, part.length / 2.0, origin, resolution, shape)
    if isinstance(part, SpherePart):
        return round_footprints_kernel(X_WBs, SPHERE, part.radius, 0.0, origin, resolution, shape)
    if isinstance(part, CapsulePart):
        return round_footprints_kernel(X_WBs, CAPSULE, part.radius, part.length / 2.0, origin, resolution, shape)
    if isinstance(part, MeshPart):
        triangles = np.ascontiguousarray(part.triangles, dtype=np.int64)
        return mesh_footprints_kernel(X_WBs, mesh_vertices(part), triangles, origin, resolution, shape)
    raise InvalidGeometryError(
        f"an object part must be one of {', '.join(t.__name__ for t in PART_TYPES)}, got {type(part).__name__}"
    )


def voxelise_parts(
    grid: VoxelGrid, parts: Sequence[ObjectPart], X_WOs: np.ndarray, cache: dict | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Footprints of an object made of parts at N poses (compiled; each pose's cells are those whose
    centres lie in at least one part).

    Each part is voxelised on its own and the parts' footprints are merged per pose.

    Args:
        grid: the voxel grid.
        parts: the object's parts (validated, any of :data:`drake_belief.parts.PART_TYPES`, mixed).
        X_WOs: (N, 4, 4) rigid poses of the object.
        cache: a dict kept by the caller across calls at the same poses: a
            part shared by several types (common random numbers) is
            voxelised once.

    Returns:
        ``(indices, offsets)``: int64 flat cell indices, sorted and
        duplicate-free per pose; pose n owns ``indices[offsets[n]:offsets[n + 1]]``.

    Raises:
        InvalidGeometryError: poses that are not a finite (N, 4, 4) array; a
            part that is not an object part.
    """
    poses = np.asarray(X_WOs, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.all(np.isfinite(poses)):
        raise InvalidGeometryError(f"X_WOs must be a finite (N, 4, 4) array of transforms, got shape {poses.shape}")
    result = None
    for part in parts:
        if not isinstance(part, PART_TYPES):
            raise InvalidGeometryError(
                f"an object part must be one of {', '.join(t.__name__ for t in PART_TYPES)}, got {type(part).__name__}"
            )
        key = part_key(part)
        if cache is not None and key in cache:
            footprints = cache[key]
        else:
            footprints = part_footprints(grid, part, poses)
            if cache is not None:
                cache[key] = footprints
        result = footprints if result is None else merge_footprints_kernel(*result, *footprints)
    if result is None:
        return np.zeros(0, dtype=np.int64), np.zeros(poses.shape[0] + 1, dtype=np.int64)
    return result


__all__ = ["mesh_vertices", "part_bounding_points", "part_footprints", "part_key", "voxelise_parts"]
