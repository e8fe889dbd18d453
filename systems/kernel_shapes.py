"""The robot's collision shapes as the compiled cell kernel's shapes, and a warning for those it cannot take.

The kernel of ``drake_belief._shape_distance`` evaluates the signed distance
that Drake's ``QueryObject.ComputeSignedDistanceToPoint`` computes, in closed
form, for

- spheres, cylinders, boxes and capsules (:func:`primitive_shape`);
- ``Convex`` shapes: Drake measures the distance to the shape's convex hull,
  which ``Convex.GetConvexHull()`` reports; the kernel stores its faces;
- ``Mesh`` shapes (``.obj``) whose mesh is closed and convex: Drake measures
  the distance to the mesh's own surface, which is then the boundary of its
  hull. A mesh counts as closed and convex when every edge is shared by
  exactly two triangles in opposite directions, every triangle lies in a face
  plane of the hull (to 1e-12 of the mesh's size), and the mesh encloses the
  hull's volume with outward triangles; then the two surfaces are the same.

Everything else (a non-convex or open mesh, a ``.vtk`` mesh, an ellipsoid, a
half space) is left to Drake's point queries, which cost one to three orders
of magnitude more; :func:`warn_slow_shape` says so once per shape kind,
naming the geometry, through this module's logger.

A polytope is posed in the kernel in a frame H of its own: its vertices'
principal axes (the longest along z, so that the kernel's bounding capsule
along z is tight for a long link), centred on its box there. X_GH is
:attr:`KernelShape.X_GS`.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, ReadObjToTriangleSurfaceMesh, Sphere

from drake_belief import _shape_distance
from drake_belief._convex_distance import PackedHulls, pack_hulls

_logger = logging.getLogger(__name__)
# Shape kinds already warned about (one warning per kind per process).
_warned: set[str] = set()
# A mesh triangle lies in a hull face's plane when its vertices are within this (relative to the mesh's size).
_PLANE_TOLERANCE = 1e-12
# The mesh's enclosed volume must equal its hull's to this relative tolerance.
_VOLUME_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)  # compared (and hashed) by identity: see ``compiled_shapes``
class KernelShape:
    """One shape as the kernel takes it.

    Attributes:
        kind: a kind of ``drake_belief._shape_distance`` (``SPHERE`` ... ``CONVEX``).
        params: its three parameters (for ``CONVEX`` set when packing: see :func:`compile_shapes`).
        X_GS: (3, 4) the pose of the kernel's frame S in the geometry's frame G (identity for primitives).
        polytope: for ``CONVEX``, (vertices (V, 3) in S, faces as lists of vertex indices).
    """

    kind: int
    params: tuple[float, float, float]
    X_GS: np.ndarray
    polytope: tuple[np.ndarray, tuple[np.ndarray, ...]] | None = None


_IDENTITY = np.eye(4)[:3]


def primitive_shape(shape) -> tuple[int, tuple[float, float, float]] | None:
    """(kind, parameters) of a primitive the compiled kernel knows (``_shape_distance``'s kinds), else None."""
    if isinstance(shape, Sphere):
        return _shape_distance.SPHERE, (shape.radius(), 0.0, 0.0)
    if isinstance(shape, Cylinder):
        return _shape_distance.CYLINDER, (shape.radius(), shape.length(), 0.0)
    if isinstance(shape, Box):
        return _shape_distance.BOX, (0.5 * shape.width(), 0.5 * shape.depth(), 0.5 * shape.height())
    if isinstance(shape, Capsule):
        return _shape_distance.CAPSULE, (shape.radius(), shape.length(), 0.0)
    return None


def _hull_polytope(hull) -> tuple[np.ndarray, list[np.ndarray]]:
    """(vertices (V, 3), faces) of Drake's ``PolygonSurfaceMesh``."""
    vertices = np.array([hull.vertex(v) for v in range(hull.num_vertices())], dtype=np.float64).reshape(-1, 3)
    faces = []
    for f in range(hull.num_faces()):
        element = hull.element(f)
        faces.append(np.array([element.vertex(k) for k in range(element.num_vertices())], dtype=np.int64))
    return vertices, faces


def _centred_frame(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X_GH (3, 4), vertices in H): H along the vertices' principal axes (the longest along z), centred on its box."""
    spread = vertices - vertices.mean(axis=0)
    _, axes = np.linalg.eigh(spread.T @ spread)  # ascending: the largest variance last, as z
    if np.linalg.det(axes) < 0.0:
        axes[:, 0] = -axes[:, 0]
    local = vertices @ axes
    centre = 0.5 * (local.min(axis=0) + local.max(axis=0))
    X_GH = np.empty((3, 4))
    X_GH[:, :3] = axes
    X_GH[:, 3] = axes @ centre
    return X_GH, local - centre


def _closed_convex_mesh(triangles: np.ndarray, vertices: np.ndarray, hull) -> str | None:
    """None when the triangle mesh's surface is its hull's boundary (module docstring), else why not."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    if len(directed) != edges.shape[0] or any((b, a) not in directed for a, b in directed):
        return "the mesh is not closed with consistently oriented triangles"
    hull_vertices, faces = _hull_polytope(hull)
    size = max(float(np.ptp(hull_vertices, axis=0).max()), 1e-300)
    packed = pack_hulls([(hull_vertices, faces)])
    normals, offsets = packed.planes[:, :3], packed.planes[:, 3]
    corners = vertices[triangles]  # (T, 3, 3)
    off_plane = np.abs(np.einsum("tkj,fj->tkf", corners, normals) - offsets).max(axis=1)  # (T, F)
    if np.any(off_plane.min(axis=1) > _PLANE_TOLERANCE * size):
        return "the mesh is not convex (a triangle lies inside its convex hull)"
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    hull_volume = 0.0
    for face in faces:
        loop = hull_vertices[face]
        hull_volume += float(
            np.einsum("ij,ij->i", np.broadcast_to(loop[0], loop[1:-1].shape), np.cross(loop[1:-1], loop[2:])).sum()
        )
    hull_volume = abs(hull_volume) / 6.0
    if abs(volume - hull_volume) > _VOLUME_TOLERANCE * max(hull_volume, 1e-300):
        return "the mesh does not enclose its convex hull with outward triangles"
    return None


@functools.lru_cache(maxsize=256)
def _polytope_of_file(kind: str, path: str, scale3: tuple[float, float, float]):
    """(KernelShape or None, reason) for a ``Convex`` or ``Mesh`` read from ``path`` (cached: read once)."""
    scale = np.array(scale3, dtype=np.float64)
    # pydrake's stubs type vector arguments as ndarray[float64, ...], which no array matches.
    shape = Convex(path, scale) if kind == "Convex" else Mesh(path, scale)  # pyright: ignore[reportCallIssue, reportArgumentType]
    return _polytope_of(shape)


def _polytope_of(shape) -> tuple[KernelShape | None, str]:
    try:
        hull = shape.GetConvexHull()
    except Exception as error:  # noqa: BLE001 (Drake raises RuntimeError for a degenerate or unreadable mesh)
        return None, f"no convex hull: {error}"
    if isinstance(shape, Mesh):
        source = shape.source()
        if not source.is_path() or shape.extension() != ".obj":
            return None, "only .obj meshes read from a file are compiled"
        scale3 = np.asarray(shape.scale3(), dtype=np.float64)
        surface = ReadObjToTriangleSurfaceMesh(source.path(), scale3)  # pyright: ignore[reportCallIssue, reportArgumentType]
        vertices = np.array(surface.vertices(), dtype=np.float64).reshape(-1, 3)
        triangles = np.array(
            [[t.vertex(0), t.vertex(1), t.vertex(2)] for t in surface.triangles()], dtype=np.int64
        ).reshape(-1, 3)
        reason = _closed_convex_mesh(triangles, vertices, hull)
        if reason is not None:
            return None, reason
    vertices, faces = _hull_polytope(hull)
    X_GS, local = _centred_frame(vertices)
    return KernelShape(_shape_distance.CONVEX, (0.0, 0.0, 0.0), X_GS, (local, tuple(faces))), ""


def kernel_shape(shape) -> tuple[KernelShape | None, str]:
    """(the kernel's form of a Drake shape, or None and why not)."""
    primitive = primitive_shape(shape)
    if primitive is not None:
        return KernelShape(primitive[0], primitive[1], _IDENTITY), ""
    if isinstance(shape, (Convex, Mesh)):
        source = shape.source()
        if source.is_path():
            return _polytope_of_file(type(shape).__name__, str(source.path()), tuple(float(s) for s in shape.scale3()))
        return _polytope_of(shape)
    return None, "no closed form"


def warn_slow_shape(shape, name: str, reason: str) -> None:
    """Log, once per shape kind, that geometry ``name`` takes Drake's point queries (the slow path)."""
    kind = type(shape).__name__
    if kind in _warned:
        return
    _warned.add(kind)
    _logger.warning(
        "robot geometry %r (%s): %s; its cells are decided by Drake's point queries, one to three orders of "
        "magnitude slower than the compiled kernel (said once per shape kind)",
        name,
        kind,
        reason,
    )


def compile_shapes(shapes: list[KernelShape]) -> tuple[np.ndarray, np.ndarray, np.ndarray, PackedHulls]:
    """(kinds (G,), params (G, 3), X_GS (G, 3, 4), packed polytopes) of kernel shapes, polytopes numbered in order."""
    kinds = np.array([s.kind for s in shapes], dtype=np.int64)
    params = np.array([s.params for s in shapes], dtype=np.float64).reshape(-1, 3)
    polytopes = []
    for g, s in enumerate(shapes):
        if s.polytope is not None:
            params[g] = (len(polytopes), 0.0, 0.0)
            polytopes.append((s.polytope[0], list(s.polytope[1])))
    X_GS = np.array([s.X_GS for s in shapes], dtype=np.float64).reshape(-1, 3, 4)
    return kinds, params, X_GS, pack_hulls(polytopes)


def capsule_shapes(
    kinds: np.ndarray, params: np.ndarray, X_BG: np.ndarray, bodies: list[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The touch test's shapes: (pose index, kind, parameters), a cylinder capped by two balls as one capsule.

    A cylinder of radius r and length l whose body also carries balls of
    radius r centred at its two end discs' centres (``panda_collision.urdf``
    models every link so) is, with them, exactly the capsule (r, l). Outside
    it the distance to the union is the least of the three distances, and
    inside it both are at most 0, so for a threshold t >= 0 "some shape within
    t" equals "the capsule within t", with a third of the work. (Rounding
    differences are far below the kernel's AMBIGUITY, whose cells Drake's
    query decides with the original shapes.)
    """
    used = np.zeros(kinds.shape[0], dtype=bool)
    fused = []
    for c in np.flatnonzero(kinds == _shape_distance.CYLINDER):
        radius, length = params[c, 0], params[c, 1]
        ends = X_BG[c, :, :3] @ np.array([[0.0, 0.0, -0.5 * length], [0.0, 0.0, 0.5 * length]]).T + X_BG[c, :, 3:]
        caps = []
        for end in ends.T:
            caps += [
                g
                for g in np.flatnonzero((kinds == _shape_distance.SPHERE) & ~used)
                if bodies[g] == bodies[c]
                and abs(params[g, 0] - radius) <= 1e-12
                and np.linalg.norm(X_BG[g, :, 3] - end) <= 1e-10
            ][:1]
        if len(caps) == 2 and caps[0] != caps[1]:
            used[[c, *caps]] = True
            fused.append(c)
    rest = np.flatnonzero(~used)
    pose = np.r_[fused, rest].astype(np.int64)
    kind = np.r_[np.full(len(fused), _shape_distance.CAPSULE), kinds[rest]].astype(np.int64)
    parameters = np.vstack([params[fused], params[rest]]).reshape(-1, 3)
    return pose, kind, parameters


@dataclass(frozen=True, eq=False)
class CompiledShapes:
    """Geometries split into the kernel's (compiled) and the others (Drake's point queries).

    Attributes:
        ids: the kernel's geometries; slow_ids: the others.
        kinds, params, X_GS, hulls: the kernel's shapes (see :func:`compile_shapes`), in the order of ``ids``.
    """

    ids: tuple
    slow_ids: tuple
    kinds: np.ndarray
    params: np.ndarray
    X_GS: np.ndarray
    hulls: PackedHulls

    def world_poses(self, query_object) -> np.ndarray:
        """(G, 3, 4) X_WS of the kernel's shapes at ``query_object``'s poses."""
        X_WG = np.array([query_object.GetPoseInWorld(g).GetAsMatrix34() for g in self.ids]).reshape(-1, 3, 4)
        X_WS = np.empty_like(X_WG)
        X_WS[..., :3] = X_WG[..., :3] @ self.X_GS[..., :3]
        X_WS[..., 3] = (X_WG[..., :3] @ self.X_GS[..., 3:])[..., 0] + X_WG[..., 3]
        return X_WS


# compiled_shapes' results, by the geometries' id values and their kernel shapes (a key holds the polytope
# shapes themselves, so that their identities stay unique while cached). The key holds the ids' integer
# values, never GeometryId objects: a GeometryId that pydrake returned by reference (a plant's
# GetCollisionGeometriesForBody) reads freed memory once its owner is gone, and a key whose hash changes
# can be neither found nor evicted.
_compiled: dict[tuple, CompiledShapes] = {}
_COMPILED_ENTRIES = 64


def compiled_shapes(inspector, geometry_ids) -> CompiledShapes:
    """The kernel's form of the geometries (``inspector``'s shapes), cached; the others are warned about once.

    The result's ``ids`` and ``slow_ids`` are always the objects given in this call (a cached entry
    keeps only the compiled arrays).
    """
    fast, shapes, slow, key = [], [], [], []
    for geometry_id in geometry_ids:
        shape = inspector.GetShape(geometry_id)
        compiled, reason = kernel_shape(shape)
        value = int(geometry_id.get_value())
        if compiled is None:
            warn_slow_shape(shape, inspector.GetName(geometry_id), reason)
            slow.append(geometry_id)
            key.append((value, None))
            continue
        fast.append(geometry_id)
        shapes.append(compiled)
        key.append((value, compiled.kind, compiled.params, compiled if compiled.polytope is not None else None))
    cache_key = tuple(key)
    found = _compiled.get(cache_key)
    if found is None:
        kinds, params, X_GS, hulls = compile_shapes(shapes)
        found = CompiledShapes(tuple(fast), tuple(slow), kinds, params, X_GS, hulls)
        while len(_compiled) >= _COMPILED_ENTRIES:
            _compiled.pop(next(iter(_compiled)))
        _compiled[cache_key] = found
        return found
    return dataclasses.replace(found, ids=tuple(fast), slow_ids=tuple(slow))


__all__ = [
    "capsule_shapes",
    "CompiledShapes",
    "KernelShape",
    "compile_shapes",
    "compiled_shapes",
    "kernel_shape",
    "primitive_shape",
    "warn_slow_shape",
]
