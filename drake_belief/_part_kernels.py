"""Numba kernels: the footprints of cylinders, spheres, capsules and closed meshes at many poses.

The companions of :func:`drake_belief._voxelise.box_footprints_kernel` for the
other part shapes (:mod:`drake_belief.parts`). A cell belongs to a part when
its centre lies inside it: for the round shapes boundary included up to
``TOLERANCE`` (the rule of :mod:`drake_belief.footprints`); for a mesh by ray
parity along the world's +z through the cell centre, with the ties (a centre
on an edge's or a face's plane) broken as for the centre moved by an
infinitesimal (e, e^2, e^3), so each crossing of a closed surface is counted
exactly once. Private: :mod:`drake_belief.part_cells` validates the arguments
and calls them.
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._jit import njit
from drake_belief._voxelise import TOLERANCE, axis_range, grow_indices

CYLINDER = 0
SPHERE = 1
CAPSULE = 2


@njit
def round_footprints_kernel(X_WBs, kind, radius, half_length, origin, resolution, shape):
    """Sorted flat cells of one cylinder, sphere or capsule (``kind``) at each of N poses.

    The candidates are the cells of the shape's world AABB (widened by
    TOLERANCE); a candidate is inside when its centre's body coordinates
    ``b = R^T (c - t)`` pass the shape's test: cylinder ``b_x^2 + b_y^2 <= r^2``
    and ``|b_z| <= h``; sphere ``|c - t|^2 <= r^2``; capsule: the squared
    distance from b to the segment ``[-h, h]`` on z at most r^2 (each limit r
    or h + TOLERANCE). When
    the body's z axis is the world's (rotations about z) the cylinder's z test
    is evaluated once per k and its radial test once per (i, j), with the same
    expressions (the terms dropped are products with an exact zero).

    Args:
        X_WBs: (N, 4, 4) float64 rigid poses of the shape in the world.
        kind: CYLINDER, SPHERE or CAPSULE.
        radius: the radius; half_length: half the length of the cylinder or
            of the capsule's segment (unused for a sphere).
        origin, resolution, shape: the grid.

    Returns:
        ``(indices, offsets)``: int64 flat C-order indices; pose n owns
        ``indices[offsets[n]:offsets[n + 1]]``.
    """
    count = X_WBs.shape[0]
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    limit_r = radius + TOLERANCE
    limit_r2 = limit_r * limit_r  # squared distances: no square roots in the loops
    limit_h = half_length + TOLERANCE
    offsets = np.zeros(count + 1, dtype=np.int64)
    # Sized for every pose's candidates as many as a yawed shape's (grown if a pose needs more).
    across = int(2.0 * (radius + half_length) / resolution) + 3
    first = across * across * (int(2.0 * (radius + half_length) / resolution) + 3)
    if kind == CYLINDER or kind == CAPSULE:
        side = int(2.0 * radius / resolution) + 3
        first = side * side * (int(2.0 * (half_length + radius) / resolution) + 3)
    indices = np.empty(max(1024, min(count * first, 1 << 24)), dtype=np.int64)
    size = 0
    for n in range(count):
        r00, r01, r02 = X_WBs[n, 0, 0], X_WBs[n, 0, 1], X_WBs[n, 0, 2]
        r10, r11, r12 = X_WBs[n, 1, 0], X_WBs[n, 1, 1], X_WBs[n, 1, 2]
        r20, r21, r22 = X_WBs[n, 2, 0], X_WBs[n, 2, 1], X_WBs[n, 2, 2]
        tx, ty, tz = X_WBs[n, 0, 3], X_WBs[n, 1, 3], X_WBs[n, 2, 3]
        if kind == SPHERE:
            ex, ey, ez = radius, radius, radius
        elif kind == CYLINDER:
            ex = half_length * abs(r02) + radius * math.sqrt(max(0.0, 1.0 - r02 * r02))
            ey = half_length * abs(r12) + radius * math.sqrt(max(0.0, 1.0 - r12 * r12))
            ez = half_length * abs(r22) + radius * math.sqrt(max(0.0, 1.0 - r22 * r22))
        else:
            ex = half_length * abs(r02) + radius
            ey = half_length * abs(r12) + radius
            ez = half_length * abs(r22) + radius
        # One more TOLERANCE: the extents' own rounding must not drop a centre the inside test accepts.
        bi, ei = axis_range(tx, ex + TOLERANCE, ox, resolution, nx)
        bj, ej = axis_range(ty, ey + TOLERANCE, oy, resolution, ny)
        bk, ek = axis_range(tz, ez + TOLERANCE, oz, resolution, nz)
        if ei > bi and ej > bj and ek > bk:
            indices = grow_indices(indices, size, size + (ei - bi) * (ej - bj) * (ek - bk))
            upright = r20 == 0.0 and r21 == 0.0 and r02 == 0.0 and r12 == 0.0
            if kind == CYLINDER and upright:
                run_begin, run_end = ek, ek
                for k in range(bk, ek):
                    if abs((oz + (k + 0.5) * resolution - tz) * r22) <= limit_h:
                        if run_begin == ek:
                            run_begin = k
                        run_end = k + 1
                for i in range(bi, ei):
                    dx = ox + (i + 0.5) * resolution - tx
                    for j in range(bj, ej):
                        dy = oy + (j + 0.5) * resolution - ty
                        bx = dx * r00 + dy * r10
                        by = dx * r01 + dy * r11
                        if bx * bx + by * by > limit_r2:
                            continue
                        base = (i * ny + j) * nz
                        for k in range(run_begin, run_end):
                            indices[size] = base + k
                            size += 1
            else:
                for i in range(bi, ei):
                    dx = ox + (i + 0.5) * resolution - tx
                    for j in range(bj, ej):
                        dy = oy + (j + 0.5) * resolution - ty
                        for k in range(bk, ek):
                            dz = oz + (k + 0.5) * resolution - tz
                            if kind == SPHERE:
                                if dx * dx + dy * dy + dz * dz > limit_r2:
                                    continue
                            else:
                                bx = dx * r00 + dy * r10 + dz * r20
                                by = dx * r01 + dy * r11 + dz * r21
                                bz = dx * r02 + dy * r12 + dz * r22
                                if kind == CYLINDER:
                                    if abs(bz) > limit_h or bx * bx + by * by > limit_r2:
                                        continue
                                else:
                                    along = bz - min(max(bz, -half_length), half_length)
                                    if bx * bx + by * by + along * along > limit_r2:
                                        continue
                            indices[size] = (i * ny + j) * nz + k
                            size += 1
        offsets[n + 1] = size
    return indices[:size], offsets


@njit
def _bounds_range(lower, upper, origin, resolution, count):
    """[begin, end) of the cells whose centres may lie in [lower, upper] on one axis, clipped to the grid.

    Widened by 1e-9 cells, so that rounding never drops a centre on the bound (the exact tests decide).
    """
    begin = math.ceil((lower - origin) / resolution - 0.5 - 1e-9)
    end = math.floor((upper - origin) / resolution - 0.5 + 1e-9) + 1.0
    begin = min(max(begin, 0.0), float(count))
    end = min(max(end, 0.0), float(count))
    return int(begin), int(end)


@njit
def _edge(xs, ys, u, v, px, py):
    """The 2-D edge function of the projected edge u -> v at (px, py), and its sign with ties broken.

    Evaluated in the edge's canonical direction (smaller vertex index first), so the two
    triangles sharing an edge get the same number, negated; a zero takes the sign it has at
    (px + e, py + e^2).
    """
    lo, hi = (u, v) if u < v else (v, u)
    ux, uy = xs[lo], ys[lo]
    wx, wy = xs[hi] - ux, ys[hi] - uy
    value = wx * (py - uy) - wy * (px - ux)
    if value > 0.0:
        sign = 1
    elif value < 0.0:
        sign = -1
    elif wy != 0.0:
        sign = 1 if -wy > 0.0 else -1
    elif wx != 0.0:
        sign = 1 if wx > 0.0 else -1
    else:
        sign = 0
    if u > v:
        return -value, -sign
    return value, sign


@njit
def mesh_footprints_kernel(X_WBs, vertices, triangles, origin, resolution, shape):
    """Sorted flat cells whose centres lie inside a closed triangle mesh, at each of N poses.

    Per pose, the mesh's world vertices bound the candidates; each triangle's
    projection on the xy plane meets the vertical lines through the centres of
    the columns under it, where it records the crossing's z (and how a centre
    at that very z counts); a centre is inside when an odd number of the
    surface's crossings lie above it (the +z ray from it crosses the surface an
    odd number of times).

    Args:
        X_WBs: (N, 4, 4) float64 rigid poses of the mesh's frame in the world.
        vertices: (V, 3) float64 vertices in the mesh's frame (scaled).
        triangles: (F, 3) int64 vertex indices of a closed mesh.
        origin, resolution, shape: the grid.

    Returns:
        ``(indices, offsets)``: int64 flat C-order indices; pose n owns
        ``indices[offsets[n]:offsets[n + 1]]``.
    """
    count = X_WBs.shape[0]
    nv, nf = vertices.shape[0], triangles.shape[0]
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    xs, ys, zs = np.empty(nv), np.empty(nv), np.empty(nv)
    offsets = np.zeros(count + 1, dtype=np.int64)
    indices = np.empty(1024, dtype=np.int64)
    size = 0
    capacity = max(64, 4 * nf)
    cross_column = np.empty(capacity, dtype=np.int64)
    cross_z = np.empty(capacity)
    cross_up = np.empty(capacity, dtype=np.bool_)
    for n in range(count):
        for v in range(nv):
            p0, p1, p2 = vertices[v, 0], vertices[v, 1], vertices[v, 2]
            xs[v] = X_WBs[n, 0, 0] * p0 + X_WBs[n, 0, 1] * p1 + X_WBs[n, 0, 2] * p2 + X_WBs[n, 0, 3]
            ys[v] = X_WBs[n, 1, 0] * p0 + X_WBs[n, 1, 1] * p1 + X_WBs[n, 1, 2] * p2 + X_WBs[n, 1, 3]
            zs[v] = X_WBs[n, 2, 0] * p0 + X_WBs[n, 2, 1] * p1 + X_WBs[n, 2, 2] * p2 + X_WBs[n, 2, 3]
        bi, ei = _bounds_range(xs.min(), xs.max(), ox, resolution, nx)
        bj, ej = _bounds_range(ys.min(), ys.max(), oy, resolution, ny)
        bk, ek = _bounds_range(zs.min(), zs.max(), oz, resolution, nz)
        if not (ei > bi and ej > bj and ek > bk):
            offsets[n + 1] = size
            continue
        cj = ej - bj
        columns = (ei - bi) * cj
        found = 0
        for f in range(nf):
            a, b, c = triangles[f, 0], triangles[f, 1], triangles[f, 2]
            i0, i1 = _bounds_range(min(xs[a], xs[b], xs[c]), max(xs[a], xs[b], xs[c]), ox, resolution, nx)
            j0, j1 = _bounds_range(min(ys[a], ys[b], ys[c]), max(ys[a], ys[b], ys[c]), oy, resolution, ny)
            if i1 <= i0 or j1 <= j0:
                continue
            # How a centre exactly at the crossing's z counts: as the centre moved by (e, e^2, e^3) does.
            ex1, ey1, ez1 = xs[b] - xs[a], ys[b] - ys[a], zs[b] - zs[a]
            ex2, ey2, ez2 = xs[c] - xs[a], ys[c] - ys[a], zs[c] - zs[a]
            normal_x = ey1 * ez2 - ez1 * ey2
            normal_y = ez1 * ex2 - ex1 * ez2
            normal_z = ex1 * ey2 - ey1 * ex2
            if normal_z == 0.0:
                continue  # a vertical triangle: no vertical line crosses it (ties included)
            slope_x, slope_y = -normal_x / normal_z, -normal_y / normal_z
            up = slope_x > 0.0 or (slope_x == 0.0 and slope_y > 0.0)
            for i in range(max(i0, bi), min(i1, ei)):
                px = ox + (i + 0.5) * resolution
                for j in range(max(j0, bj), min(j1, ej)):
                    py = oy + (j + 0.5) * resolution
                    w_c, s_c = _edge(xs, ys, a, b, px, py)
                    if s_c == 0:
                        continue
                    w_a, s_a = _edge(xs, ys, b, c, px, py)
                    if s_a != s_c:
                        continue
                    w_b, s_b = _edge(xs, ys, c, a, px, py)
                    if s_b != s_c:
                        continue
                    total = w_a + w_b + w_c
                    if total == 0.0:
                        continue
                    if found == capacity:
                        capacity *= 2
                        grown_column = np.empty(capacity, dtype=np.int64)
                        grown_z = np.empty(capacity)
                        grown_up = np.empty(capacity, dtype=np.bool_)
                        grown_column[:found] = cross_column[:found]
                        grown_z[:found] = cross_z[:found]
                        grown_up[:found] = cross_up[:found]
                        cross_column, cross_z, cross_up = grown_column, grown_z, grown_up
                    cross_column[found] = (i - bi) * cj + (j - bj)
                    # From vertex a, so that a horizontal triangle's crossings are its exact z.
                    cross_z[found] = zs[a] + (w_b * ez1 + w_c * ez2) / total
                    cross_up[found] = up
                    found += 1
        # The crossings by column (a counting sort), then by z within each column.
        starts = np.zeros(columns + 1, dtype=np.int64)
        for e in range(found):
            starts[cross_column[e] + 1] += 1
        for q in range(columns):
            starts[q + 1] += starts[q]
        fill = starts[:-1].copy()
        sorted_z = np.empty(found)
        sorted_up = np.empty(found, dtype=np.bool_)
        for e in range(found):
            q = cross_column[e]
            sorted_z[fill[q]] = cross_z[e]
            sorted_up[fill[q]] = cross_up[e]
            fill[q] += 1
        for q in range(columns):
            for e in range(starts[q] + 1, starts[q + 1]):  # insertion sort: a column holds few crossings
                z_value, up_value = sorted_z[e], sorted_up[e]
                m = e - 1
                while m >= starts[q] and sorted_z[m] > z_value:
                    sorted_z[m + 1] = sorted_z[m]
                    sorted_up[m + 1] = sorted_up[m]
                    m -= 1
                sorted_z[m + 1] = z_value
                sorted_up[m + 1] = up_value
        indices = grow_indices(indices, size, size + found // 2 * (ek - bk) + 1)
        for i in range(bi, ei):
            for j in range(bj, ej):
                q = (i - bi) * cj + (j - bj)
                first, last = starts[q], starts[q + 1]
                if last - first < 2:
                    continue
                below = first  # crossings below the current centre
                base = (i * ny + j) * nz
                for k in range(bk, ek):
                    cz = oz + (k + 0.5) * resolution
                    while below < last and sorted_z[below] < cz:
                        below += 1
                    if below == last:
                        break
                    above = 0
                    m = below
                    while m < last and sorted_z[m] == cz:
                        if sorted_up[m]:
                            above += 1
                        m += 1
                    above += last - m
                    if above % 2 == 1:
                        indices[size] = base + k
                        size += 1
        offsets[n + 1] = size
    return indices[:size], offsets
