"""Signed distance from points to kernel shapes, and the grid cells near posed shapes, compiled with numba.

The robot's cells along a motion (``drake_belief.systems.motion``) ask, at
every sample of the motion, which grid cells have their centre at signed
distance at most t from some collision shape of the robot. For the primitive
shapes (sphere, cylinder, box, capsule) the signed distance has a closed form,
the same one Drake's ``QueryObject.ComputeSignedDistanceToPoint`` evaluates
(exact to a few ulps), so the kernel (``drake_belief._cell_sweep``) answers
for all samples at once and visits only the cells of each shape's
world-aligned bounding box.


Shapes are described in their own frame G, as Drake (and SDFormat) define them:

- sphere (``SPHERE``): radius r at the origin;
- cylinder (``CYLINDER``): radius r, length l along z, centred at the origin;
- box (``BOX``): half sizes (a, b, c), centred at the origin;
- capsule (``CAPSULE``): the points within r of the segment z in [-l/2, l/2];
- convex polytope (``CONVEX``): parameter a is the index of a polytope of the
  packed hulls (``drake_belief._convex_distance``), in a frame H centred on it
  (a ``Convex`` shape's hull, or a closed convex ``Mesh``): its signed distance
  is exact there too, and its bounds are the box and capsule of ``hull_info``.

Signed distance is negative inside (minus the distance to the boundary).
Floating-point differences from Drake's own evaluation are far below
``AMBIGUITY``: a cell whose distance lies within ``AMBIGUITY`` of the threshold
is not decided here but reported, so that the caller can decide it with
Drake's query and the answer equals Drake's exactly.

This module imports no pydrake.
"""

from __future__ import annotations

import numpy as np

from drake_belief._convex_distance import convex_signed_distance
from drake_belief._jit import njit

SPHERE = 0
CYLINDER = 1
BOX = 2
CAPSULE = 3
CONVEX = 4

# Distances within this of a threshold are left to the caller (Drake's own query).
AMBIGUITY = 1e-9


@njit
def signed_distance_local(kind: int, a: float, b: float, c: float, x: float, y: float, z: float) -> float:
    """Signed distance of the point (x, y, z) of frame G to the shape (kind, a, b, c) of G."""
    if kind == SPHERE:
        return np.sqrt(x * x + y * y + z * z) - a
    if kind == CYLINDER:
        radial = np.sqrt(x * x + y * y) - a
        axial = abs(z) - 0.5 * b
        if radial > 0.0 and axial > 0.0:
            return np.sqrt(radial * radial + axial * axial)
        return max(radial, axial)
    if kind == BOX:
        dx = abs(x) - a
        dy = abs(y) - b
        dz = abs(z) - c
        if dx <= 0.0 and dy <= 0.0 and dz <= 0.0:
            return max(dx, max(dy, dz))
        ox = max(dx, 0.0)
        oy = max(dy, 0.0)
        oz = max(dz, 0.0)
        return np.sqrt(ox * ox + oy * oy + oz * oz)
    # CAPSULE
    half = 0.5 * b
    zc = min(max(z, -half), half)
    dz = z - zc
    return np.sqrt(x * x + y * y + dz * dz) - a


@njit
def local_half_extents(kind: int, a: float, b: float, c: float) -> tuple:
    """Half extents of the shape's bounding box in its own frame."""
    if kind == SPHERE:
        return a, a, a
    if kind == CYLINDER:
        return a, a, 0.5 * b
    if kind == BOX:
        return a, b, c
    return a, a, 0.5 * b + a


@njit
def signed_distances(kind: int, params: np.ndarray, X_WG: np.ndarray, points_W: np.ndarray) -> np.ndarray:
    """(N,) signed distance of each world point to one shape posed at X_WG ((3, 4): rotation | translation)."""
    n = points_W.shape[0]
    result = np.empty(n)
    for i in range(n):
        px = points_W[i, 0] - X_WG[0, 3]
        py = points_W[i, 1] - X_WG[1, 3]
        pz = points_W[i, 2] - X_WG[2, 3]
        # p_G = R_WG^T (p_W - p_WG)
        x = X_WG[0, 0] * px + X_WG[1, 0] * py + X_WG[2, 0] * pz
        y = X_WG[0, 1] * px + X_WG[1, 1] * py + X_WG[2, 1] * pz
        z = X_WG[0, 2] * px + X_WG[1, 2] * py + X_WG[2, 2] * pz
        result[i] = signed_distance_local(kind, params[0], params[1], params[2], x, y, z)
    return result


@njit
def bounding_capsule(kind: int, a: float, b: float, c: float, offset: float) -> tuple:
    """(half segment length s along z, radius) of a capsule of G holding every point with phi <= offset.

    ``offset`` may be negative (points at least -offset deep) as long as the
    shrunk half extents stay non-negative: the set {phi <= offset} of a sphere,
    cylinder or capsule is the same shape with radius (and a cylinder's half
    length) grown by ``offset``; of a box, the box grown by ``offset`` on each
    side for offset <= 0, and inside its corners' sphere grown by it for offset > 0.
    """
    if kind == SPHERE:
        return 0.0, a + offset
    if kind == CYLINDER:
        return max(0.5 * b + min(offset, 0.0), 0.0), a + offset
    if kind == BOX:
        if offset <= 0.0:
            x, y, z = a + offset, b + offset, c + offset
            return 0.0, np.sqrt(x * x + y * y + z * z)
        return 0.0, np.sqrt(a * a + b * b + c * c) + offset
    return 0.5 * b, a + offset


@njit(inline="always")  # no call, so no reference counting of the hull arrays per point
def shape_phi(kind, a, b, c, hulls, x, y, z, inner, cutoff):
    """Signed distance of (x, y, z) of the shape's frame (a polytope's: exact in (inner, cutoff], see its kernel)."""
    if kind == CONVEX:
        return convex_signed_distance(hulls[0], hulls[1], hulls[2], hulls[3], int(a), x, y, z, cutoff, inner)
    return signed_distance_local(kind, a, b, c, x, y, z)


@njit
def shape_bounds(kind, a, b, c, offset, info) -> tuple:
    """(hx, hy, hz, s, radius): the box and capsule of G holding every point with phi <= offset.

    For a polytope (the box and capsule of its vertices in ``info``): the points within offset
    of it lie within offset of its box and capsule, and for offset < 0 the points at least
    -offset deep lie at least that deep in them, so both grow (or shrink) by offset.
    """
    if kind == CONVEX:
        h = int(a)
        return (
            info[h, 2] + offset,
            info[h, 3] + offset,
            info[h, 4] + offset,
            info[h, 5],
            info[h, 6] + offset,
        )
    hx, hy, hz = local_half_extents(kind, a, b, c)
    s, radius = bounding_capsule(kind, a, b, c, offset)
    return hx + offset, hy + offset, hz + offset, s, radius


@njit(inline="always")  # (inlined: no call, so no reference counting of the arrays per point)
def world_phi(X, kind, param, hulls, px, py, pz, inner, cutoff):
    """phi (:func:`shape_phi`) of the world point (px, py, pz) for the shape posed at X ((3, 4))."""
    qx = px - X[0, 3]
    qy = py - X[1, 3]
    qz = pz - X[2, 3]
    x = X[0, 0] * qx + X[1, 0] * qy + X[2, 0] * qz
    y = X[0, 1] * qx + X[1, 1] * qy + X[2, 1] * qz
    z = X[0, 2] * qx + X[1, 2] * qy + X[2, 2] * qz
    return shape_phi(kind, param[0], param[1], param[2], hulls, x, y, z, inner, cutoff)


@njit
def grown_world_boxes(X_WG: np.ndarray, kinds: np.ndarray, params: np.ndarray, cutoff: float, hull_info: np.ndarray):
    """(lower, upper, usable): each posed shape's world box ((G, 3) each) holding every point with phi <= cutoff.

    ``usable[g]`` is False (its box unset) for a shape with no such point (a bound shrunk below zero).
    """
    shapes = kinds.shape[0]
    lower = np.empty((shapes, 3))
    upper = np.empty((shapes, 3))
    usable = np.zeros(shapes, dtype=np.bool_)
    for g in range(shapes):
        hx, hy, hz, _, _ = shape_bounds(kinds[g], params[g, 0], params[g, 1], params[g, 2], cutoff, hull_info)
        if hx < 0.0 or hy < 0.0 or hz < 0.0:
            continue
        usable[g] = True
        X = X_WG[g]
        for axis in range(3):
            half = abs(X[axis, 0]) * hx + abs(X[axis, 1]) * hy + abs(X[axis, 2]) * hz + 1e-6
            lower[g, axis] = X[axis, 3] - half
            upper[g, axis] = X[axis, 3] + half
    return lower, upper, usable


@njit
def min_signed_distances(
    points_W: np.ndarray,
    X_WG: np.ndarray,
    kinds: np.ndarray,
    params: np.ndarray,
    inner: float,
    cutoff: float,
    hull_info: np.ndarray,
    hull_planes: np.ndarray,
    hull_loop_start: np.ndarray,
    hull_loops: np.ndarray,
) -> np.ndarray:
    """(N,) the least signed distance of each world point to the shapes posed at X_WG ((G, 3, 4)).

    Exact wherever it lies in (``inner``, ``cutoff``]; elsewhere a value on the same
    side of that interval (+inf for a point outside every shape's box grown by ``cutoff``).
    The plain loop over every shape at every point: the reference of
    ``drake_belief._point_distance.binned_min_signed_distances`` (the same values, faster on many points).
    """
    hulls = (hull_info, hull_planes, hull_loop_start, hull_loops)
    shapes = kinds.shape[0]
    lower, upper, usable = grown_world_boxes(X_WG, kinds, params, cutoff, hull_info)
    result = np.full(points_W.shape[0], np.inf)
    for i in range(points_W.shape[0]):
        best = np.inf
        for g in range(shapes):
            if not usable[g]:
                continue
            if (
                points_W[i, 0] < lower[g, 0]
                or points_W[i, 0] > upper[g, 0]
                or points_W[i, 1] < lower[g, 1]
                or points_W[i, 1] > upper[g, 1]
                or points_W[i, 2] < lower[g, 2]
                or points_W[i, 2] > upper[g, 2]
            ):
                continue
            phi = world_phi(
                X_WG[g], kinds[g], params[g], hulls, points_W[i, 0], points_W[i, 1], points_W[i, 2], inner, cutoff
            )
            if phi < best:
                best = phi
        result[i] = best
    return result


@njit
def lever_arms(
    X_WB: np.ndarray,
    sphere_pose: np.ndarray,
    centres_B: np.ndarray,
    radii: np.ndarray,
    joint_pose: np.ndarray,
    X_CM: np.ndarray,
    axes_M: np.ndarray,
    moves: np.ndarray,
    revolute: np.ndarray,
    prismatic: np.ndarray,
) -> np.ndarray:
    """(S, G, n) how far a point of geometry g moves per unit of position k, at each sample.

    For a revolute position k that moves geometry g: the distance from g's
    bounding-sphere centre to joint k's axis plus the sphere's radius (a
    point p of g moves at |q̇_k| · dist(p, axis_k) under joint k); for a
    prismatic one: 1; otherwise 0.

    Args:
        X_WB: (S, B, 3, 4) world poses of bodies at each sample.
        sphere_pose: (G,) the body (index into B) of each geometry; centres_B: (G, 3) its bounding
            sphere's centre in that body's frame; radii: (G,) the sphere's radius.
        joint_pose: (n,) the child body (index into B) of each revolute position's joint; X_CM: (n, 3, 4)
            the joint's child frame M in that body; axes_M: (n, 3) the joint's unit axis in M.
        moves: (G, n) bool, whether position k moves geometry g.
        revolute, prismatic: (n,) bool, the kind of each position's joint.
    """
    samples = X_WB.shape[0]
    geometries = sphere_pose.shape[0]
    positions = revolute.shape[0]
    result = np.zeros((samples, geometries, positions))
    centre = np.empty(3)
    origin = np.empty(3)
    axis = np.empty(3)
    axis_C = np.empty(3)
    for s in range(samples):
        for k in range(positions):
            if prismatic[k]:
                for g in range(geometries):
                    if moves[g, k]:
                        result[s, g, k] = 1.0
                continue
            if not revolute[k]:
                continue
            X = X_WB[s, joint_pose[k]]
            for a in range(3):
                origin[a] = X[a, 3]
                axis_C[a] = 0.0
            for a in range(3):
                for b in range(3):
                    origin[a] += X[a, b] * X_CM[k, b, 3]
                    axis_C[a] += X_CM[k, a, b] * axes_M[k, b]
            for a in range(3):
                axis[a] = X[a, 0] * axis_C[0] + X[a, 1] * axis_C[1] + X[a, 2] * axis_C[2]
            for g in range(geometries):
                if not moves[g, k]:
                    continue
                Y = X_WB[s, sphere_pose[g]]
                for a in range(3):
                    centre[a] = (
                        Y[a, 3]
                        + Y[a, 0] * centres_B[g, 0]
                        + Y[a, 1] * centres_B[g, 1]
                        + Y[a, 2] * centres_B[g, 2]
                        - origin[a]
                    )
                cx = centre[1] * axis[2] - centre[2] * axis[1]
                cy = centre[2] * axis[0] - centre[0] * axis[2]
                cz = centre[0] * axis[1] - centre[1] * axis[0]
                result[s, g, k] = np.sqrt(cx * cx + cy * cy + cz * cz) + radii[g]
    return result


__all__ = [
    "AMBIGUITY",
    "BOX",
    "CAPSULE",
    "CONVEX",
    "CYLINDER",
    "SPHERE",
    "bounding_capsule",
    "grown_world_boxes",
    "lever_arms",
    "local_half_extents",
    "min_signed_distances",
    "shape_bounds",
    "shape_phi",
    "signed_distance_local",
    "signed_distances",
    "world_phi",
]
