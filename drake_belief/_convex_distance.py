"""Signed distance from points to convex polytopes (convex hulls), compiled with numba.

Drake's point signed distance to a ``Convex`` shape is the distance to its
convex hull, and to a ``Mesh`` the distance to the mesh's own surface, which
for a closed convex mesh is the same polytope. A polytope P is stored as its
faces: for each face f an outward unit normal n_f and offset d_f (P is the set
n_f . x <= d_f for all f), and the face's polygon, its vertices in
counter-clockwise order about n_f. The signed distance of a point x is then

- inside or on P (every n_f . x - d_f <= 0): max_f (n_f . x - d_f), exactly
  (the nearest boundary point lies on the nearest face plane);
- outside: the distance to the nearest point of the boundary. That point lies
  on a face f whose plane the point is beyond (n_f . x > d_f: the vector from
  the nearest point to x lies in the normal cone there, which some such face's
  normal spans); on such a face it is x's projection when that falls inside
  the polygon, and otherwise a point of an edge whose side the projection is
  beyond. So the distance is the least of those faces' plane distances and
  edge distances, an exact computation over a few features.

max_f (n_f . x - d_f) is a lower bound of the signed distance everywhere (the
polytope lies in each face's half space), so a point whose bound exceeds a
threshold is outside it without the edge work (``cutoff``). Two cylinders about
the polytope's z axis bound it more cheaply still: the signed distance to one
that holds the polytope is a lower bound, to one inside it an upper bound, so
a point below ``inner`` or beyond ``cutoff`` by them needs no face at all.

Polytopes are packed into flat arrays (:func:`pack_hulls`), one row of
``hull_info`` per polytope, so that one compiled kernel serves any number of
them. This module imports no pydrake.
"""

from __future__ import annotations

import numpy as np

from drake_belief._jit import njit

__all__ = ["HULL_INFO_COLUMNS", "PackedHulls", "convex_signed_distance", "convex_signed_distances", "pack_hulls"]

# Columns of ``hull_info``: first face, end face, half extents (x, y, z) of the polytope's box in
# its frame H, the half length s of its bounding capsule's segment along z and the capsule's radius
# (also the radius of its bounding cylinder, of half length s), and the radius and half length of a
# cylinder inside it (radius 0: none), all about H's z axis.
HULL_INFO_COLUMNS = 9
# Half lengths tried for the inner cylinder, as fractions of the polytope's half length.
_INNER_STEPS = 32
# Faces whose plane the point is beyond by more than this (m, negative: a little before) are examined outside.
_FACE_SLACK = -1e-12


class PackedHulls:
    """Polytopes as flat arrays for the kernel (see :func:`pack_hulls`).

    Attributes:
        info: (H, 7) per polytope: first face, end face, box half extents (x, y, z), bounding
            capsule half length s and radius (all in the polytope's frame H, centred on its box).
        planes: (F, 4) per face: outward unit normal and offset d (inside: n . x <= d).
        loop_start: (F + 1,) int64: face f's polygon is ``loops[loop_start[f]:loop_start[f + 1]]``.
        loops: (L, 3) the polygons' vertices, counter-clockwise about their face's normal.
    """

    def __init__(self, info: np.ndarray, planes: np.ndarray, loop_start: np.ndarray, loops: np.ndarray):
        self.info = info
        self.planes = planes
        self.loop_start = loop_start
        self.loops = loops

    @property
    def count(self) -> int:
        return int(self.info.shape[0])

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.info, self.planes, self.loop_start, self.loops


def pack_hulls(polytopes: list[tuple[np.ndarray, list[np.ndarray]]]) -> PackedHulls:
    """Pack polytopes, each (vertices (V, 3) in its frame H, list of faces as vertex index loops).

    Each face loop is a convex polygon of the polytope's boundary; its orientation is
    taken from the polytope (the normal pointing away from the vertices' centroid), and
    its plane from Newell's normal and the loop's mean. The box half extents and the
    bounding capsule (segment along H's z, through H's origin) are computed from the
    vertices, so H should be centred on the polytope (as ``hull_frame`` makes it).
    """
    info = np.zeros((len(polytopes), HULL_INFO_COLUMNS))
    planes: list[np.ndarray] = []
    loop_start = [0]
    loops: list[np.ndarray] = []
    for h, (vertices, faces) in enumerate(polytopes):
        vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        centroid = vertices.mean(axis=0)
        info[h, 0] = len(planes)
        for face in faces:
            loop = vertices[np.asarray(face, dtype=np.int64)]
            following = np.roll(loop, -1, axis=0)
            normal = np.array(
                [
                    np.sum((loop[:, 1] - following[:, 1]) * (loop[:, 2] + following[:, 2])),
                    np.sum((loop[:, 2] - following[:, 2]) * (loop[:, 0] + following[:, 0])),
                    np.sum((loop[:, 0] - following[:, 0]) * (loop[:, 1] + following[:, 1])),
                ]
            )
            normal /= np.linalg.norm(normal)
            middle = loop.mean(axis=0)
            if normal @ (middle - centroid) < 0.0:
                normal, loop = -normal, loop[::-1]
            planes.append(np.r_[normal, normal @ middle])
            loops.append(loop)
            loop_start.append(loop_start[-1] + loop.shape[0])
        info[h, 1] = len(planes)
        info[h, 2:5] = np.abs(vertices).max(axis=0)
        info[h, 5] = info[h, 4]
        info[h, 6] = np.sqrt(vertices[:, 0] ** 2 + vertices[:, 1] ** 2).max()
        info[h, 7:9] = _inner_cylinder(np.array(planes[int(info[h, 0]) :]), info[h, 4])
    return PackedHulls(
        info,
        np.array(planes, dtype=np.float64).reshape(-1, 4),
        np.array(loop_start, dtype=np.int64),
        np.vstack(loops) if loops else np.zeros((0, 3)),
    )


def _inner_cylinder(planes: np.ndarray, half_length: float) -> tuple[float, float]:
    """(radius, half length) of a large cylinder about z, centred at the origin, inside the faces' half spaces.

    The cylinder (r, h) lies in n . x <= d when |n_z| h + |n_xy| r <= d; of the half
    lengths tried, the one with the largest r^2 h. (0, 0) when the origin is not inside.
    """
    normals, offsets = planes[:, :3], planes[:, 3]
    if planes.shape[0] == 0 or np.any(offsets <= 0.0):
        return 0.0, 0.0
    radial = np.hypot(normals[:, 0], normals[:, 1])
    best = (0.0, 0.0, 0.0)
    for h in half_length * np.arange(1, _INNER_STEPS + 1) / _INNER_STEPS:
        room = offsets - np.abs(normals[:, 2]) * h
        if np.any(room[radial <= 1e-12] < 0.0):
            break
        r = float(np.min(room[radial > 1e-12] / radial[radial > 1e-12], initial=np.inf))
        if r <= 0.0 or not np.isfinite(r):
            break
        if r * r * h > best[0]:
            best = (r * r * h, r, h)
    # Shrunk by a part in 10^9 against rounding: the cylinder must lie inside.
    return best[1] * (1.0 - 1e-9), best[2] * (1.0 - 1e-9)


@njit
def _segment_distance(x, y, z, a, b) -> float:
    """Distance from (x, y, z) to the segment from a to b ((3,) arrays)."""
    ex, ey, ez = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    wx, wy, wz = x - a[0], y - a[1], z - a[2]
    length2 = ex * ex + ey * ey + ez * ez
    t = 0.0
    if length2 > 0.0:
        t = min(max((wx * ex + wy * ey + wz * ez) / length2, 0.0), 1.0)
    dx, dy, dz = wx - t * ex, wy - t * ey, wz - t * ez
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@njit
def convex_signed_distance(
    info: np.ndarray,
    planes: np.ndarray,
    loop_start: np.ndarray,
    loops: np.ndarray,
    hull: int,
    x: float,
    y: float,
    z: float,
    cutoff: float,
    inner: float = -np.inf,
) -> float:
    """Signed distance of (x, y, z) (in the polytope's frame) to polytope ``hull``.

    Exact, except for a point known to be beyond ``cutoff`` (it gets a lower bound
    of its distance above ``cutoff``: a face plane's value, or the distance to the
    bounding cylinder, which holds the polytope) or within ``inner`` (it gets an
    upper bound at most ``inner``: the distance to the inner cylinder, which the
    polytope holds).
    """
    # Most points the kernel asks about lie well inside the touch threshold: the inner cylinder first.
    if info[hull, 7] > 0.0:
        upper = _cylinder_distance(info[hull, 7], info[hull, 8], x, y, z)
        if upper <= inner:
            return upper
    lower = _cylinder_distance(info[hull, 6], info[hull, 5], x, y, z)
    if lower > cutoff:
        return lower
    first, end = int(info[hull, 0]), int(info[hull, 1])
    bound = -np.inf
    top = first
    for f in range(first, end):
        h = planes[f, 0] * x + planes[f, 1] * y + planes[f, 2] * z - planes[f, 3]
        if h > cutoff:
            return h  # beyond the cutoff already: the rest cannot bring it back
        if h > bound:
            bound = h
            top = f
    if bound <= 0.0:
        return bound
    # Most often the point projects into the face of the largest plane value: then that value is the distance.
    if _face_distance(planes, loop_start, loops, top, x, y, z, bound, False) == bound:
        return bound
    best = np.inf
    for f in range(first, end):
        h = planes[f, 0] * x + planes[f, 1] * y + planes[f, 2] * z - planes[f, 3]
        if h > _FACE_SLACK:
            best = min(best, _face_distance(planes, loop_start, loops, f, x, y, z, h, True))
    return best


@njit
def _cylinder_distance(radius: float, half_length: float, x: float, y: float, z: float) -> float:
    """Signed distance to the cylinder about z (the same formula as the kernel's ``CYLINDER``)."""
    radial = np.sqrt(x * x + y * y) - radius
    axial = abs(z) - half_length
    if radial > 0.0 and axial > 0.0:
        return np.sqrt(radial * radial + axial * axial)
    return max(radial, axial)


@njit
def _face_distance(planes, loop_start, loops, f, x, y, z, h, edges) -> float:
    """Distance from (x, y, z), at plane value h, to face f: h if it projects into the polygon.

    Otherwise the least distance to the edges whose side the projection is beyond
    when ``edges``, else +inf (the caller only asked whether it projects inside).
    """
    nx, ny, nz = planes[f, 0], planes[f, 1], planes[f, 2]
    begin, stop = loop_start[f], loop_start[f + 1]
    best = np.inf
    inside = True
    for k in range(begin, stop):
        a = loops[k]
        b = loops[k + 1] if k + 1 < stop else loops[begin]
        ex, ey, ez = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        wx, wy, wz = x - a[0], y - a[1], z - a[2]
        # (e x w) . n < 0: the projection is beyond this edge's side of the polygon.
        side = (ey * wz - ez * wy) * nx + (ez * wx - ex * wz) * ny + (ex * wy - ey * wx) * nz
        if side < 0.0:
            if not edges:
                return np.inf
            inside = False
            best = min(best, _segment_distance(x, y, z, a, b))
    return h if inside else best


@njit
def convex_signed_distances(
    info: np.ndarray,
    planes: np.ndarray,
    loop_start: np.ndarray,
    loops: np.ndarray,
    hull: int,
    X_WH: np.ndarray,
    points_W: np.ndarray,
) -> np.ndarray:
    """(N,) exact signed distance of each world point to polytope ``hull`` posed at X_WH ((3, 4))."""
    n = points_W.shape[0]
    result = np.empty(n)
    for i in range(n):
        px = points_W[i, 0] - X_WH[0, 3]
        py = points_W[i, 1] - X_WH[1, 3]
        pz = points_W[i, 2] - X_WH[2, 3]
        x = X_WH[0, 0] * px + X_WH[1, 0] * py + X_WH[2, 0] * pz
        y = X_WH[0, 1] * px + X_WH[1, 1] * py + X_WH[2, 1] * pz
        z = X_WH[0, 2] * px + X_WH[1, 2] * py + X_WH[2, 2] * pz
        result[i] = convex_signed_distance(info, planes, loop_start, loops, hull, x, y, z, np.inf)
    return result
