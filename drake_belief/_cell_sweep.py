"""The grid cells near shapes posed at the samples of a motion, compiled with numba.

The robot's cells along a motion (``drake_belief.systems.motion``) and now
(``cells_inside``) are the cells whose centre lies at signed distance at most
a threshold from some of the robot's shapes (``drake_belief._shape_distance``:
the closed forms and polytopes, their bounds). :func:`sweep_cells` visits
only the cells of each posed shape's world-aligned bounding box.

Within that box it works row by row (a row: the cells of one (i, j), along z),
each row clipped to the z interval of the line within the shape's bounding
capsule. A convex shape's signed distance is convex along a line, so the
row's cells with phi <= t are one run: the kernel tests cells from the row's
two ends inwards until each end meets one at phi <= t, and marks the run
between those two untested (every cell in it is at most the larger of their
values, so at most t; rounding moves that bound by ulps, far inside
``AMBIGUITY``, so Drake's answer for those cells is the same). Cells already
marked are skipped, and so is one run per row known to be marked (the union
of the runs met there), so along a motion, where a shape moves by about half
a cell per sample, a row costs its interval and a test or two at its ends
rather than a test per cell.

This module imports no pydrake.
"""

from __future__ import annotations

import numpy as np

from drake_belief._jit import njit
from drake_belief._shape_distance import AMBIGUITY, CONVEX, shape_bounds, shape_phi, signed_distance_local
from drake_belief._threads import run_shared

# Rows of cells share one z interval in blocks of this many by this many (see ``_mark``).
_ROW_BLOCK = 4


@njit
def _record(ambiguous: np.ndarray, count: int, sample: int, cell: int, test: int) -> int:
    if count < ambiguous.shape[0]:
        ambiguous[count, 0] = sample
        ambiguous[count, 1] = cell
        ambiguous[count, 2] = test
    return count + 1


@njit
def _axis_constants(ux: float, uy: float, uz: float) -> tuple:
    """(1 / uz, or 0 for an axis across z; |B|^2 for B = e_z - uz u; 1 / |B|^2, or 0 for an axis along z).

    What ``_row_interval`` needs of a posed capsule's axis u, computed once per pose.
    """
    inv_uz = 1.0 / uz if abs(uz) > 1e-12 else 0.0
    bx, by, bz = -uz * ux, -uz * uy, 1.0 - uz * uz
    bb = bx * bx + by * by + bz * bz
    inv_bb = 1.0 / bb if bb > 1e-18 else 0.0
    return inv_uz, bb, inv_bb


@njit
def _row_interval(
    wx: float,
    wy: float,
    wz: float,
    ux: float,
    uy: float,
    uz: float,
    s: float,
    radius: float,
    inv_uz: float,
    bb: float,
    inv_bb: float,
) -> tuple:
    """World z interval (lo, hi; empty when lo > hi) of the line w + z e_z within ``radius`` of the segment [-s u, s u].

    The points within a distance of a segment (a capsule) form a convex set, so
    its intersection with the line is the hull of the line's intersections with
    the two end balls and with the finite cylinder between them. ``inv_uz``,
    ``bb`` and ``inv_bb``: ``_axis_constants(ux, uy, uz)``.
    """
    lo = np.inf
    hi = -np.inf
    r2 = radius * radius
    for sign in (-1.0, 1.0):
        dx = wx - sign * s * ux
        dy = wy - sign * s * uy
        rest = r2 - dx * dx - dy * dy
        if rest >= 0.0:
            root = np.sqrt(rest)
            centre = sign * s * uz - wz
            lo = min(lo, centre - root)
            hi = max(hi, centre + root)
        if s == 0.0:
            return lo, hi  # a ball: its two ends are one
    wu = wx * ux + wy * uy + wz * uz
    # Axial: -s <= wu + z uz <= s.
    if inv_uz != 0.0:
        z0 = (-s - wu) * inv_uz
        z1 = (s - wu) * inv_uz
        axial_lo, axial_hi = min(z0, z1), max(z0, z1)
    elif abs(wu) <= s:
        axial_lo, axial_hi = -np.inf, np.inf
    else:
        axial_lo, axial_hi = np.inf, -np.inf
    # Radial: |A + z B|^2 <= r^2 with A = w - (w.u) u, B = e_z - u_z u.
    ax, ay, az = wx - wu * ux, wy - wu * uy, wz - wu * uz
    bx, by, bz = -uz * ux, -uz * uy, 1.0 - uz * uz
    ab = ax * bx + ay * by + az * bz
    aa = ax * ax + ay * ay + az * az
    if inv_bb != 0.0:
        disc = ab * ab - bb * (aa - r2)
        if disc >= 0.0:
            root = np.sqrt(disc)
            radial_lo, radial_hi = (-ab - root) * inv_bb, (-ab + root) * inv_bb
        else:
            radial_lo, radial_hi = np.inf, -np.inf
    elif aa <= r2:
        radial_lo, radial_hi = -np.inf, np.inf
    else:
        radial_lo, radial_hi = np.inf, -np.inf
    part_lo, part_hi = max(axial_lo, radial_lo), min(axial_hi, radial_hi)
    if part_lo <= part_hi:
        lo = min(lo, part_lo)
        hi = max(hi, part_hi)
    return lo, hi


@njit
def _extent(X, hx, hy, hz, origin, resolution, shape, axis) -> tuple:
    """(begin, end): the grid indices along ``axis`` of the cell centres in the box (hx, hy, hz) posed at X."""
    half = abs(X[axis, 0]) * hx + abs(X[axis, 1]) * hy + abs(X[axis, 2]) * hz + 1e-6
    begin = max(0, int(np.ceil((X[axis, 3] - half - origin[axis]) / resolution - 0.5 - 1e-9)))
    end = min(shape[axis], int(np.floor((X[axis, 3] + half - origin[axis]) / resolution - 0.5 + 1e-9)) + 1)
    return begin, end


@njit(inline="always")  # (inlined: no call, so no reference counting of the arrays per cell)
def _row_cell_phi(X, kind, a, b, c, hulls, x0, y0, z0, origin, resolution, k, inner, outer):
    """phi of cell k's centre of a row whose shape-frame point at world z = 0 is (x0, y0, z0)."""
    pz = origin[2] + (k + 0.5) * resolution - X[2, 3]
    x, y, z = x0 + X[2, 0] * pz, y0 + X[2, 1] * pz, z0 + X[2, 2] * pz
    if kind != CONVEX:
        return signed_distance_local(kind, a, b, c, x, y, z)
    return shape_phi(kind, a, b, c, hulls, x, y, z, inner, outer)


@njit
def _mark(
    X,
    kind,
    a,
    b,
    c,
    hulls,
    offset,
    threshold,
    origin,
    resolution,
    shape,
    mask,
    solid,
    footprint,
    ambiguous,
    count,
    sample,
    test,
):
    """Set mask[cell] for the cells of one posed shape with phi <= threshold - AMBIGUITY; record the undecided."""
    # Every point with phi <= threshold + AMBIGUITY lies in the shape's box grown by ``offset`` and in its
    # bounding capsule for that offset (widened by a micrometre against rounding).
    hx, hy, hz, s, radius = shape_bounds(kind, a, b, c, offset, hulls[0])
    if hx < 0.0 or hy < 0.0 or hz < 0.0 or radius < 0.0:
        return count
    radius += 1e-6
    begin_x, end_x = _extent(X, hx, hy, hz, origin, resolution, shape, 0)
    begin_y, end_y = _extent(X, hx, hy, hz, origin, resolution, shape, 1)
    begin_z, end_z = _extent(X, hx, hy, hz, origin, resolution, shape, 2)
    if end_x <= begin_x or end_y <= begin_y or end_z <= begin_z:
        return count
    ny, nz = shape[1], shape[2]
    inner = threshold - AMBIGUITY
    outer = threshold + AMBIGUITY
    ux, uy, uz = X[0, 2], X[1, 2], X[2, 2]
    inv_uz, bb, inv_bb = _axis_constants(ux, uy, uz)
    inv_res = 1.0 / resolution
    # Rows (along z) in blocks of B x B: every row's line lies within (B - 1) res / sqrt(2) of the
    # block's centre line, so one z interval, of the capsule widened by that much, holds all their cells.
    block_radius = radius + (_ROW_BLOCK - 1) * 0.7072 * resolution
    for i0 in range(begin_x, end_x, _ROW_BLOCK):
        bx = origin[0] + (i0 + 0.5 * _ROW_BLOCK) * resolution - X[0, 3]
        for j0 in range(begin_y, end_y, _ROW_BLOCK):
            by = origin[1] + (j0 + 0.5 * _ROW_BLOCK) * resolution - X[1, 3]
            lo, hi = _row_interval(bx, by, -X[2, 3], ux, uy, uz, s, block_radius, inv_uz, bb, inv_bb)
            if lo > hi:
                continue
            k_begin = max(begin_z, int(np.ceil((lo - origin[2]) / resolution - 0.5 - 1e-9)))
            k_end = min(end_z, int(np.floor((hi - origin[2]) / resolution - 0.5 + 1e-9)) + 1)
            for i in range(i0, min(i0 + _ROW_BLOCK, end_x)):
                px = origin[0] + (i + 0.5) * resolution - X[0, 3]
                for j in range(j0, min(j0 + _ROW_BLOCK, end_y)):
                    py = origin[1] + (j + 0.5) * resolution - X[1, 3]
                    r = (i - footprint[0]) * footprint[1] + j - footprint[2]
                    # A row whose known run covers the block's interval has nothing left to mark.
                    if solid[r, 0] <= k_begin and solid[r, 1] >= k_end - 1:
                        continue
                    # The row's own interval, inside the block's.
                    row_lo, row_hi = _row_interval(px, py, -X[2, 3], ux, uy, uz, s, radius, inv_uz, bb, inv_bb)
                    if row_lo > row_hi:
                        continue
                    row_begin = max(k_begin, int(np.ceil((row_lo - origin[2]) * inv_res - 0.5 - 1e-9)))
                    row_end = min(k_end, int(np.floor((row_hi - origin[2]) * inv_res - 0.5 + 1e-9)) + 1)
                    row = (i * ny + j) * nz
                    x0 = X[0, 0] * px + X[1, 0] * py
                    y0 = X[0, 1] * px + X[1, 1] * py
                    z0 = X[0, 2] * px + X[1, 2] * py
                    # The row's cells with phi <= inner are one run (phi is convex along a line): find its
                    # first and last cells from the two ends, then mark the run between them untested.
                    # Cells already marked are skipped, as their answer cannot change; so is the row's
                    # known run of marked cells, solid[r] (empty when its start exceeds its end).
                    run_lo, run_hi = solid[r, 0], solid[r, 1]
                    first = -1
                    k = row_begin
                    while k < row_end:
                        if run_lo <= k <= run_hi:
                            k = run_hi + 1
                            continue
                        cell = row + k
                        if not mask[cell]:
                            phi = _row_cell_phi(
                                X, kind, a, b, c, hulls, x0, y0, z0, origin, resolution, k, inner, outer
                            )
                            if phi <= inner:
                                first = k
                                break
                            if phi <= outer:
                                count = _record(ambiguous, count, sample, cell, test)
                        k += 1
                    if first < 0:
                        continue
                    last = first
                    k = row_end - 1
                    while k > first:
                        if run_lo <= k <= run_hi:
                            k = run_lo - 1
                            continue
                        cell = row + k
                        if not mask[cell]:
                            phi = _row_cell_phi(
                                X, kind, a, b, c, hulls, x0, y0, z0, origin, resolution, k, inner, outer
                            )
                            if phi <= inner:
                                last = k
                                break
                            if phi <= outer:
                                count = _record(ambiguous, count, sample, cell, test)
                        k -= 1
                    # (the known run is marked already)
                    for k in range(first, min(last, run_lo - 1) + 1):
                        mask[row + k] = True
                    for k in range(max(first, run_hi + 1), last + 1):
                        mask[row + k] = True
                    # The union of two runs that overlap or meet is one run; else keep the longer.
                    if (
                        run_lo > run_hi
                        or (first <= run_hi + 1 and last >= run_lo - 1)
                        or last - first > run_hi - run_lo
                    ):
                        if run_lo <= run_hi and first <= run_hi + 1 and last >= run_lo - 1:
                            first, last = min(first, run_lo), max(last, run_hi)
                        solid[r, 0], solid[r, 1] = first, last
    return count


@njit
def _footprint(
    X_WG,
    touch_shapes,
    touch_kinds,
    touch_params,
    inside_shapes,
    inside_kinds,
    inside_params,
    touch_offset,
    inside_offset,
    take_inside,
    origin,
    resolution,
    shape,
    hull_info,
) -> np.ndarray:
    """(first i, rows in j, first j, rows in i): the grid rows (i, j) that some shape's box reaches at some sample."""
    lo_i, hi_i, lo_j, hi_j = shape[0], 0, shape[1], 0
    for test in range(2):
        shapes = touch_shapes if test == 0 else inside_shapes
        kinds = touch_kinds if test == 0 else inside_kinds
        params = touch_params if test == 0 else inside_params
        offset = touch_offset if test == 0 else inside_offset
        for g in range(kinds.shape[0]):
            hx, hy, hz, _, radius = shape_bounds(kinds[g], params[g, 0], params[g, 1], params[g, 2], offset, hull_info)
            if hx < 0.0 or hy < 0.0 or hz < 0.0 or radius < 0.0:
                continue
            for s in range(X_WG.shape[0]):
                if test == 1 and not take_inside[s]:
                    continue
                X = X_WG[s, shapes[g]]
                begin_x, end_x = _extent(X, hx, hy, hz, origin, resolution, shape, 0)
                begin_y, end_y = _extent(X, hx, hy, hz, origin, resolution, shape, 1)
                if end_x > begin_x and end_y > begin_y:
                    lo_i, hi_i = min(lo_i, begin_x), max(hi_i, end_x)
                    lo_j, hi_j = min(lo_j, begin_y), max(hi_j, end_y)
    result = np.zeros(4, dtype=np.int64)
    if hi_i > lo_i and hi_j > lo_j:
        result[0], result[1], result[2], result[3] = lo_i, hi_j - lo_j, lo_j, hi_i - lo_i
    return result


@njit(nogil=True)
def sweep_cells(
    X_WG: np.ndarray,
    touch_shapes: np.ndarray,
    touch_kinds: np.ndarray,
    touch_params: np.ndarray,
    inside_shapes: np.ndarray,
    inside_kinds: np.ndarray,
    inside_params: np.ndarray,
    shape: np.ndarray,
    origin: np.ndarray,
    resolution: float,
    touch_threshold: float,
    inside_threshold: float,
    take_inside: np.ndarray,
    touched: np.ndarray,
    inside: np.ndarray,
    ambiguous: np.ndarray,
    hull_info: np.ndarray,
    hull_planes: np.ndarray,
    hull_loop_start: np.ndarray,
    hull_loops: np.ndarray,
) -> int:
    """Mark the cells near shapes posed at every sample; return how many undecided (sample, cell, test) there were.

    For every sample s and touch shape g, the cells whose centre may lie at
    signed distance at most ``touch_threshold`` + AMBIGUITY from g (those in
    g's world bounding box and bounding capsule grown by that much) are
    tested: ``touched[cell]`` is set when phi_g(centre) <= touch_threshold -
    AMBIGUITY. At samples with ``take_inside[s]``, likewise ``inside[cell]``
    for the inside shapes when phi_g(centre) <= inside_threshold - AMBIGUITY
    (among the cells of the bounds shrunk by -inside_threshold). A distance
    within AMBIGUITY of a threshold is written to ``ambiguous`` as a row (s,
    flat cell, 0 for touched / 1 for inside) while rows remain (the count
    returned counts them all, so a count above ``ambiguous.shape[0]`` asks for
    a rerun with more room). The masks, with the ambiguous rows decided,
    therefore equal testing every cell centre at every sample (the cells of a
    row's run between its two ends are marked untested, see the module
    docstring; the order of the work changes which undecided rows are met
    while their cell is still unmarked, never the masks or the set of cells
    left unmarked that have one).

    Args:
        X_WG: (S, P, 3, 4) world poses at each sample (rotation | translation).
        touch_shapes, inside_shapes: (G,) the pose (index into P) of each shape of the two tests.
        touch_kinds, inside_kinds: (G,) shape kinds (``SPHERE``, ``CYLINDER``, ``BOX``, ``CAPSULE``, ``CONVEX``).
        touch_params, inside_params: (G, 3) shape parameters (see the module docstring).
        shape: (3,) the grid's cells per axis; origin: (3,) its lowest corner; resolution: the cell edge.
        touch_threshold, inside_threshold: the two distance thresholds.
        take_inside: (S,) bool, the samples at which inside cells are taken.
        touched, inside: flat (C-order) bool masks of the grid, updated in place.
        ambiguous: (K, 3) int64 room for the undecided rows.
        hull_info, hull_planes, hull_loop_start, hull_loops: the ``CONVEX`` shapes' polytopes
            (``drake_belief._convex_distance.PackedHulls.arrays()``; empty arrays when there are none).
    """
    hulls = (hull_info, hull_planes, hull_loop_start, hull_loops)
    count = 0
    # Per row (i, j) of each mask, a run of cells known to be marked (see ``_mark``); none yet. Only the
    # rows of the shapes' footprints: i in [footprint[0], + rows), j in [footprint[2], + footprint[1]).
    footprint = _footprint(
        X_WG,
        touch_shapes,
        touch_kinds,
        touch_params,
        inside_shapes,
        inside_kinds,
        inside_params,
        touch_threshold + AMBIGUITY,
        inside_threshold + AMBIGUITY,
        take_inside,
        origin,
        resolution,
        shape,
        hull_info,
    )
    solid_touched = np.empty((footprint[3] * footprint[1], 2), dtype=np.int64)
    solid_touched[:, 0] = 1
    solid_touched[:, 1] = 0
    solid_inside = solid_touched.copy()
    for s in range(X_WG.shape[0]):
        for g in range(touch_kinds.shape[0]):
            count = _mark(
                X_WG[s, touch_shapes[g]],
                touch_kinds[g],
                touch_params[g, 0],
                touch_params[g, 1],
                touch_params[g, 2],
                hulls,
                touch_threshold + AMBIGUITY,
                touch_threshold,
                origin,
                resolution,
                shape,
                touched,
                solid_touched,
                footprint,
                ambiguous,
                count,
                s,
                0,
            )
        if take_inside[s]:
            for g in range(inside_kinds.shape[0]):
                count = _mark(
                    X_WG[s, inside_shapes[g]],
                    inside_kinds[g],
                    inside_params[g, 0],
                    inside_params[g, 1],
                    inside_params[g, 2],
                    hulls,
                    inside_threshold + AMBIGUITY,
                    inside_threshold,
                    origin,
                    resolution,
                    shape,
                    inside,
                    solid_inside,
                    footprint,
                    ambiguous,
                    count,
                    s,
                    1,
                )
    return count


# A sweep in several threads cuts its shapes into this many parts per thread (by pose: a robot's links in runs).
PARTS_PER_THREAD = 2


def sweep_cells_shared(X_WG, touch, inside, arguments, touched, inside_mask, hulls, threads, room) -> np.ndarray:
    """:func:`sweep_cells` with the shapes in parts by pose, swept in ``threads`` threads at once; its undecided rows.

    The parts are about equal runs of the poses (a robot's links), each swept
    with all its shapes at every sample, shared out as the threads go
    (:func:`drake_belief._threads.run_shared`). The marks are stores of True
    and a cell marked meanwhile needs no undecided row, so the masks, and the
    set of cells left unmarked that have an undecided row, do not depend on
    the parts or their order. (Parts by sample would mark the same cells from
    both threads, which is slower.) A part whose rows overflow ``room`` is
    swept again with room for all, the masks as they are.

    Args:
        X_WG: (S, P, 3, 4) as for :func:`sweep_cells`.
        touch, inside: (shapes, kinds, params) of the touch and the inside test.
        arguments: (shape, origin, resolution, touch_threshold, inside_threshold, take_inside).
        touched, inside_mask: the flat masks, updated in place.
        hulls: the ``CONVEX`` shapes' packed arrays (``PackedHulls.arrays()``).
        threads: at most this many threads (at most one per pose).
        room: the undecided rows each part has room for at first.

    Returns:
        (K, 3) int64: every part's undecided rows (sample, flat cell, 0 touched / 1 inside).
    """
    poses = X_WG.shape[1]
    threads = max(1, min(threads, poses))
    num_parts = min(poses, threads * PARTS_PER_THREAD) if threads > 1 else 1
    bounds = [poses * p // num_parts for p in range(num_parts + 1)]
    found = [np.empty((0, 3), dtype=np.int64)] * num_parts

    grid_shape, origin, resolution, touch_threshold, inside_threshold, take_inside = arguments

    def sweep(p: int) -> None:
        touch_part = (touch[0] >= bounds[p]) & (touch[0] < bounds[p + 1])
        inside_part = (inside[0] >= bounds[p]) & (inside[0] < bounds[p + 1])
        touch_shapes, touch_kinds, touch_params = (array[touch_part] for array in touch)
        inside_shapes, inside_kinds, inside_params = (array[inside_part] for array in inside)
        size = room
        while True:
            ambiguous = np.empty((size, 3), dtype=np.int64)
            count = sweep_cells(
                X_WG,
                touch_shapes,
                touch_kinds,
                touch_params,
                inside_shapes,
                inside_kinds,
                inside_params,
                grid_shape,
                origin,
                resolution,
                touch_threshold,
                inside_threshold,
                take_inside,
                touched,
                inside_mask,
                ambiguous,
                *hulls,
            )
            if count <= size:
                break
            size = count
        found[p] = ambiguous[:count]

    if num_parts == 1:
        sweep(0)
    else:
        run_shared(num_parts, threads, sweep)
    return np.concatenate(found)


__all__ = ["PARTS_PER_THREAD", "sweep_cells", "sweep_cells_shared"]
