"""Signed distance from points to primitive shapes, and the grid cells near posed shapes, compiled with numba.

The robot's cells along a motion (``drake_belief.systems.motion``) ask, at
every sample of the motion, which grid cells have their centre at signed
distance at most t from some collision shape of the robot. For the primitive
shapes (sphere, cylinder, box, capsule) the signed distance has a closed form,
the same one Drake's ``QueryObject.ComputeSignedDistanceToPoint`` evaluates
(exact to a few ulps), so the kernel here answers for all samples at once and
visits only the cells of each shape's world-aligned bounding box.

Shapes are described in their own frame G, as Drake (and SDFormat) define them:

- sphere (``SPHERE``): radius r at the origin;
- cylinder (``CYLINDER``): radius r, length l along z, centred at the origin;
- box (``BOX``): half sizes (a, b, c), centred at the origin;
- capsule (``CAPSULE``): the points within r of the segment z in [-l/2, l/2].

Signed distance is negative inside (minus the distance to the boundary).
Floating-point differences from Drake's own evaluation are far below
``AMBIGUITY``: a cell whose distance lies within ``AMBIGUITY`` of the threshold
is not decided here but reported, so that the caller can decide it with
Drake's query and the answer equals Drake's exactly.

This module imports no pydrake.
"""

from __future__ import annotations

import numba
import numpy as np

SPHERE = 0
CYLINDER = 1
BOX = 2
CAPSULE = 3

# Distances within this of a threshold are left to the caller (Drake's own query).
AMBIGUITY = 1e-9


@numba.njit(cache=True)
def _signed_distance_local(kind: int, a: float, b: float, c: float, x: float, y: float, z: float) -> float:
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


@numba.njit(cache=True)
def local_half_extents(kind: int, a: float, b: float, c: float) -> tuple:
    """Half extents of the shape's bounding box in its own frame."""
    if kind == SPHERE:
        return a, a, a
    if kind == CYLINDER:
        return a, a, 0.5 * b
    if kind == BOX:
        return a, b, c
    return a, a, 0.5 * b + a


@numba.njit(cache=True)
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
        result[i] = _signed_distance_local(kind, params[0], params[1], params[2], x, y, z)
    return result


@numba.njit(cache=True)
def _record(ambiguous: np.ndarray, count: int, sample: int, cell: int, test: int) -> int:
    if count < ambiguous.shape[0]:
        ambiguous[count, 0] = sample
        ambiguous[count, 1] = cell
        ambiguous[count, 2] = test
    return count + 1


@numba.njit(cache=True)
def sweep_cells(
    X_WG: np.ndarray,
    kinds: np.ndarray,
    params: np.ndarray,
    shape: np.ndarray,
    origin: np.ndarray,
    resolution: float,
    touch_threshold: float,
    inside_threshold: float,
    take_inside: np.ndarray,
    touched: np.ndarray,
    inside: np.ndarray,
    ambiguous: np.ndarray,
) -> int:
    """Mark the cells near shapes posed at every sample; return how many undecided (sample, cell, test) there were.

    For every sample s and shape g, every cell whose centre lies in g's world
    bounding box grown by ``max(touch_threshold, 0) + AMBIGUITY`` is tested:
    ``touched[cell]`` is set when phi_g(centre) <= touch_threshold - AMBIGUITY
    and, at samples with ``take_inside[s]``, ``inside[cell]`` when
    phi_g(centre) <= inside_threshold - AMBIGUITY. A distance within
    AMBIGUITY of a threshold is written to ``ambiguous`` as a row (s, flat
    cell, 0 for touched / 1 for inside) while rows remain (the count returned
    counts them all, so a count above ``ambiguous.shape[0]`` asks for a rerun
    with more room). Cells outside every grown box are farther than the
    threshold from the shape, so the masks, with the ambiguous rows decided,
    equal testing every cell centre at every sample.

    Args:
        X_WG: (S, G, 3, 4) world pose of each shape at each sample (rotation | translation).
        kinds: (G,) shape kinds (``SPHERE``, ``CYLINDER``, ``BOX``, ``CAPSULE``).
        params: (G, 3) shape parameters (see the module docstring).
        shape: (3,) the grid's cells per axis; origin: (3,) its lowest corner; resolution: the cell edge.
        touch_threshold, inside_threshold: the two distance thresholds.
        take_inside: (S,) bool, the samples at which inside cells are taken.
        touched, inside: flat (C-order) bool masks of the grid, updated in place.
        ambiguous: (K, 3) int64 room for the undecided rows.
    """
    count = 0
    ny, nz = shape[1], shape[2]
    grow = max(touch_threshold, 0.0) + AMBIGUITY
    touch_in = touch_threshold - AMBIGUITY
    touch_out = touch_threshold + AMBIGUITY
    inside_in = inside_threshold - AMBIGUITY
    inside_out = inside_threshold + AMBIGUITY
    begin = np.empty(3, dtype=np.int64)
    end = np.empty(3, dtype=np.int64)
    for s in range(X_WG.shape[0]):
        with_inside = take_inside[s]
        for g in range(kinds.shape[0]):
            kind = kinds[g]
            a, b, c = params[g, 0], params[g, 1], params[g, 2]
            hx, hy, hz = local_half_extents(kind, a, b, c)
            X = X_WG[s, g]
            empty = False
            for axis in range(3):
                half = abs(X[axis, 0]) * hx + abs(X[axis, 1]) * hy + abs(X[axis, 2]) * hz + grow
                low = (X[axis, 3] - half - origin[axis]) / resolution - 0.5
                high = (X[axis, 3] + half - origin[axis]) / resolution - 0.5
                first = max(0, int(np.ceil(low - 1e-9)))
                last = min(shape[axis], int(np.floor(high + 1e-9)) + 1)
                begin[axis] = first
                end[axis] = last
                if last <= first:
                    empty = True
            if empty:
                continue
            for i in range(begin[0], end[0]):
                px = origin[0] + (i + 0.5) * resolution - X[0, 3]
                for j in range(begin[1], end[1]):
                    py = origin[1] + (j + 0.5) * resolution - X[1, 3]
                    row = (i * ny + j) * nz
                    for k in range(begin[2], end[2]):
                        cell = row + k
                        need_inside = with_inside and not inside[cell]
                        if touched[cell] and not need_inside:
                            continue
                        pz = origin[2] + (k + 0.5) * resolution - X[2, 3]
                        x = X[0, 0] * px + X[1, 0] * py + X[2, 0] * pz
                        y = X[0, 1] * px + X[1, 1] * py + X[2, 1] * pz
                        z = X[0, 2] * px + X[1, 2] * py + X[2, 2] * pz
                        phi = _signed_distance_local(kind, a, b, c, x, y, z)
                        if not touched[cell]:
                            if phi <= touch_in:
                                touched[cell] = True
                            elif phi <= touch_out:
                                count = _record(ambiguous, count, s, cell, 0)
                        if need_inside:
                            if phi <= inside_in:
                                inside[cell] = True
                            elif phi <= inside_out:
                                count = _record(ambiguous, count, s, cell, 1)
    return count
