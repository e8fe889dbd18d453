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
threshold is outside it without the edge work (``cutoff``).

Polytopes are packed into flat arrays (:func:`pack_hulls`), one row of
``hull_info`` per polytope, so that one compiled kernel serves any number of
them. This module imports no pydrake.
"""

from __future__ import annotations

import numpy as np

from drake_belief._jit import njit

__all__ = ["HULL_INFO_COLUMNS", "PackedHulls", "convex_signed_distance", "convex_signed_distances", "pack_hulls"]

# Columns of ``hull_info``: first face, end face, half extents (x, y, z) of the polytope's box in
# its frame H, the half length s of its bounding capsule's segment along z and the capsule's radius.
HULL_INFO_COLUMNS = 7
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
    return PackedHulls(
        info,
        np.array(planes, dtype=np.float64).reshape(-1, 4),
        np.array(loop_start, dtype=np.int64),
        np.vstack(loops) if loops else np.zeros((0, 3)),
    )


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
) -> float:
    """Signed distance of (x, y, z) (in the polytope's frame) to polytope ``hull``.

    Exact, except for a point beyond some face plane by more than ``cutoff``: it gets
    that plane's value, a lower bound of its distance (so it is still known to be beyond).
    """
    first, end = int(info[hull, 0]), int(info[hull, 1])
    bound = -np.inf
    for f in range(first, end):
        h = planes[f, 0] * x + planes[f, 1] * y + planes[f, 2] * z - planes[f, 3]
        if h > cutoff:
            return h  # beyond the cutoff already: the rest cannot bring it back
        if h > bound:
            bound = h
    if bound <= 0.0:
        return bound
    best = np.inf
    for f in range(first, end):
        nx, ny, nz = planes[f, 0], planes[f, 1], planes[f, 2]
        h = nx * x + ny * y + nz * z - planes[f, 3]
        if h <= _FACE_SLACK:
            continue
        begin, stop = loop_start[f], loop_start[f + 1]
        inside = True
        for k in range(begin, stop):
            a = loops[k]
            b = loops[k + 1] if k + 1 < stop else loops[begin]
            ex, ey, ez = b[0] - a[0], b[1] - a[1], b[2] - a[2]
            wx, wy, wz = x - a[0], y - a[1], z - a[2]
            # (e x w) . n < 0: the projection is beyond this edge's side of the polygon.
            side = (ey * wz - ez * wy) * nx + (ez * wx - ex * wz) * ny + (ex * wy - ey * wx) * nz
            if side < 0.0:
                inside = False
                best = min(best, _segment_distance(x, y, z, a, b))
        if inside:
            best = min(best, h)
    return best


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
