"""Numba kernel: the footprints of boxes at many poses (the voxelisation of Sec. V's pose samples).

A cell belongs to a box when its centre lies inside the box, boundary included
up to ``TOLERANCE`` (the rule of :func:`drake_belief.footprints.box_footprint`,
whose arithmetic this kernel repeats: the same candidate index range and the
same inside test, cell for cell). Private: :mod:`drake_belief.hypotheses`
validates the arguments and calls it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

TOLERANCE = 1e-9  # the tolerance of drake_belief.footprints


@numba.njit(cache=True)
def _axis_range(centre, radius, origin, resolution, count):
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


@numba.njit(cache=True)
def boxes_footprints_kernel(X_WBs, halves, origin, resolution, shape):
    """Sorted, duplicate-free flat cells of the union of P boxes at each of N poses.

    Args:
        X_WBs: (P, N, 4, 4) float64 pose of box p in the world for pose n (rigid, validated).
        halves: (P, 3) float64 half edge lengths of each box.
        origin: (3,) float64 grid origin; resolution: cell edge length.
        shape: (3,) int64 grid shape.

    Returns:
        ``(indices, offsets)``: int64 flat C-order indices; pose n owns
        ``indices[offsets[n]:offsets[n + 1]]``.
    """
    num_parts = X_WBs.shape[0]
    count = X_WBs.shape[1]
    nx, ny, nz = shape[0], shape[1], shape[2]
    offsets = np.zeros(count + 1, dtype=np.int64)
    capacity = 1024
    indices = np.empty(capacity, dtype=np.int64)
    size = 0
    for n in range(count):
        start = size
        for p in range(num_parts):
            hx, hy, hz = halves[p, 0], halves[p, 1], halves[p, 2]
            X = X_WBs[p, n]
            tx, ty, tz = X[0, 3], X[1, 3], X[2, 3]
            rx = abs(X[0, 0]) * hx + abs(X[0, 1]) * hy + abs(X[0, 2]) * hz
            ry = abs(X[1, 0]) * hx + abs(X[1, 1]) * hy + abs(X[1, 2]) * hz
            rz = abs(X[2, 0]) * hx + abs(X[2, 1]) * hy + abs(X[2, 2]) * hz
            bi, ei = _axis_range(tx, rx, origin[0], resolution, nx)
            bj, ej = _axis_range(ty, ry, origin[1], resolution, ny)
            bk, ek = _axis_range(tz, rz, origin[2], resolution, nz)
            if ei <= bi or ej <= bj or ek <= bk:
                continue
            need = size + (ei - bi) * (ej - bj) * (ek - bk)
            if need > capacity:
                while capacity < need:
                    capacity *= 2
                grown = np.empty(capacity, dtype=np.int64)
                grown[:size] = indices[:size]
                indices = grown
            limit_x, limit_y, limit_z = hx + TOLERANCE, hy + TOLERANCE, hz + TOLERANCE
            for i in range(bi, ei):
                dx = origin[0] + (i + 0.5) * resolution - tx
                for j in range(bj, ej):
                    dy = origin[1] + (j + 0.5) * resolution - ty
                    for k in range(bk, ek):
                        dz = origin[2] + (k + 0.5) * resolution - tz
                        # body = R^T (c - t), the footprint's (centres - t) @ R
                        if abs(dx * X[0, 0] + dy * X[1, 0] + dz * X[2, 0]) > limit_x:
                            continue
                        if abs(dx * X[0, 1] + dy * X[1, 1] + dz * X[2, 1]) > limit_y:
                            continue
                        if abs(dx * X[0, 2] + dy * X[1, 2] + dz * X[2, 2]) > limit_z:
                            continue
                        indices[size] = (i * ny + j) * nz + k
                        size += 1
        if num_parts > 1 and size - start > 1:
            # Several boxes: sort this pose's cells and drop the ones two boxes share.
            block = np.sort(indices[start:size])
            kept = start
            for m in range(block.shape[0]):
                if m == 0 or block[m] != block[m - 1]:
                    indices[kept] = block[m]
                    kept += 1
            size = kept
        offsets[n + 1] = size
    return indices[:size].copy(), offsets
