"""Numba kernel: the footprints of boxes at many poses (the voxelisation of Sec. V's pose samples).

A cell belongs to a box when its centre lies inside the box, boundary included
up to ``TOLERANCE`` (the rule of :func:`drake_belief.footprints.box_footprint`,
whose arithmetic this kernel repeats: the same candidate index range and the
same inside test, cell for cell). Private: :mod:`drake_belief.hypotheses`
validates the arguments and calls it.
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._jit import njit

TOLERANCE = 1e-9  # the tolerance of drake_belief.footprints


@njit
def axis_range(centre, radius, origin, resolution, count):
    """[begin, end) of the cells whose centres may lie in [centre - radius, centre + radius] on one axis.

    The arithmetic of VoxelGrid.index_range_of_box with the footprint's widening by TOLERANCE.
    """
    lower = centre - radius - TOLERANCE
    upper = centre + radius + TOLERANCE
    begin = math.ceil((lower - origin) / resolution - 0.5 - 1e-9)
    end = math.floor((upper - origin) / resolution - 0.5 + 1e-9) + 1.0
    begin = min(max(begin, 0.0), float(count))
    end = min(max(end, 0.0), float(count))
    return int(begin), int(end)


@njit
def grow_indices(indices, size, need):
    capacity = indices.shape[0]
    if need <= capacity:
        return indices
    while capacity < need:
        capacity *= 2
    grown = np.empty(capacity, dtype=np.int64)
    grown[:size] = indices[:size]
    return grown


@njit
def box_footprints_kernel(X_WBs, half, origin, resolution, shape):
    """Sorted flat cells of one box at each of N poses.

    The candidates are the cells of the box's world AABB (widened by
    TOLERANCE) and a candidate is inside when ``|R^T (c - t)| <= half + TOLERANCE``
    on every axis, in the arithmetic of ``box_footprint``. When the box's z axis
    is the world's (rotations about z only: the pose samples' case) the z test
    depends on the cell's k alone and is evaluated once per k, and the x and y
    tests once per (i, j), with the same expressions (the terms they drop are
    products with an exact zero). The cells come out in C order.

    Args:
        X_WBs: (N, 4, 4) float64 poses of the box in the world (rigid, validated).
        half: (3,) float64 half edge lengths.
        origin: (3,) float64 grid origin; resolution: cell edge length.
        shape: (3,) int64 grid shape.

    Returns:
        ``(indices, offsets)``: int64 flat C-order indices; pose n owns
        ``indices[offsets[n]:offsets[n + 1]]``.
    """
    count = X_WBs.shape[0]
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    hx, hy, hz = half[0], half[1], half[2]
    limit_x, limit_y, limit_z = hx + TOLERANCE, hy + TOLERANCE, hz + TOLERANCE
    offsets = np.zeros(count + 1, dtype=np.int64)
    # Sized for every pose's candidates as many as the first pose's (grown if a pose needs more).
    first = 1
    if count > 0:
        rx0 = abs(X_WBs[0, 0, 0]) * hx + abs(X_WBs[0, 0, 1]) * hy + abs(X_WBs[0, 0, 2]) * hz
        ry0 = abs(X_WBs[0, 1, 0]) * hx + abs(X_WBs[0, 1, 1]) * hy + abs(X_WBs[0, 1, 2]) * hz
        rz0 = abs(X_WBs[0, 2, 0]) * hx + abs(X_WBs[0, 2, 1]) * hy + abs(X_WBs[0, 2, 2]) * hz
        first = (
            (int(2.0 * rx0 / resolution) + 2) * (int(2.0 * ry0 / resolution) + 2) * (int(2.0 * rz0 / resolution) + 2)
        )
    indices = np.empty(max(1024, min(count * first, 1 << 24)), dtype=np.int64)
    size = 0
    for n in range(count):
        r00, r01, r02 = X_WBs[n, 0, 0], X_WBs[n, 0, 1], X_WBs[n, 0, 2]
        r10, r11, r12 = X_WBs[n, 1, 0], X_WBs[n, 1, 1], X_WBs[n, 1, 2]
        r20, r21, r22 = X_WBs[n, 2, 0], X_WBs[n, 2, 1], X_WBs[n, 2, 2]
        tx, ty, tz = X_WBs[n, 0, 3], X_WBs[n, 1, 3], X_WBs[n, 2, 3]
        rx = abs(r00) * hx + abs(r01) * hy + abs(r02) * hz
        ry = abs(r10) * hx + abs(r11) * hy + abs(r12) * hz
        rz = abs(r20) * hx + abs(r21) * hy + abs(r22) * hz
        bi, ei = axis_range(tx, rx, ox, resolution, nx)
        bj, ej = axis_range(ty, ry, oy, resolution, ny)
        bk, ek = axis_range(tz, rz, oz, resolution, nz)
        if ei > bi and ej > bj and ek > bk:
            indices = grow_indices(indices, size, size + (ei - bi) * (ej - bj) * (ek - bk))
            if r20 == 0.0 and r21 == 0.0 and r02 == 0.0 and r12 == 0.0:
                # z axis along the world's: the z test on k alone, a contiguous run (dz is monotonic in k).
                run_begin, run_end = ek, ek
                for k in range(bk, ek):
                    if abs((oz + (k + 0.5) * resolution - tz) * r22) <= limit_z:
                        if run_begin == ek:
                            run_begin = k
                        run_end = k + 1
                for i in range(bi, ei):
                    dx = ox + (i + 0.5) * resolution - tx
                    for j in range(bj, ej):
                        dy = oy + (j + 0.5) * resolution - ty
                        if abs(dx * r00 + dy * r10) > limit_x or abs(dx * r01 + dy * r11) > limit_y:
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
                            # body = R^T (c - t), the footprint's (centres - t) @ R
                            if abs(dx * r00 + dy * r10 + dz * r20) > limit_x:
                                continue
                            if abs(dx * r01 + dy * r11 + dz * r21) > limit_y:
                                continue
                            if abs(dx * r02 + dy * r12 + dz * r22) > limit_z:
                                continue
                            indices[size] = (i * ny + j) * nz + k
                            size += 1
        offsets[n + 1] = size
    return indices[:size], offsets


@njit
def merge_footprints_kernel(indices_a, offsets_a, indices_b, offsets_b):
    """Per pose n, the sorted union without duplicates of two footprint sets' n-th footprints."""
    count = offsets_a.shape[0] - 1
    offsets = np.zeros(count + 1, dtype=np.int64)
    indices = np.empty(indices_a.shape[0] + indices_b.shape[0], dtype=np.int64)
    size = 0
    for n in range(count):
        a, end_a = offsets_a[n], offsets_a[n + 1]
        b, end_b = offsets_b[n], offsets_b[n + 1]
        start = size
        if a < end_a and b < end_b and indices_b[end_b - 1] < indices_a[a]:
            # All of b first (a later box behind the first): two copies, no comparisons.
            for e in range(b, end_b):
                indices[size] = indices_b[e]
                size += 1
            b = end_b
        while a < end_a or b < end_b:
            if b >= end_b or (a < end_a and indices_a[a] <= indices_b[b]):
                value = indices_a[a]
                a += 1
            else:
                value = indices_b[b]
                b += 1
            if size == start or indices[size - 1] != value:
                indices[size] = value
                size += 1
        offsets[n + 1] = size
    return indices[:size], offsets
