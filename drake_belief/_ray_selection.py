"""Which rays of a scan to cast (private; arrays in, ray indices out).

Duplicate endpoints are collapsed before casting (OctoMap's ``discretize``
idea, but without moving the points): rays are grouped by endpoint cell; a
cell with at most six rays casts them all, a crowded cell only its six
angularly extreme rays, and rays on the edge of the scan's coverage are always
cast. Hits never change, and a sparse cloud is cast exactly; see
:func:`select_rays` and the accuracy figures in :mod:`drake_belief.integration`.
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._jit import njit
from drake_belief._raycast import length3
from drake_belief._threads import scan_pool


@njit(inline="always")
def _perpendicular_basis(wx, wy, wz):  # pragma: no cover (compiled)
    """Unit vectors a, b with (w, a, b) orthonormal: a along w x (the grid axis least along w), b = w x a."""
    if abs(wx) <= abs(wy) and abs(wx) <= abs(wz):
        ax, ay, az = 0.0, wz, -wy
    elif abs(wy) <= abs(wz):
        ax, ay, az = -wz, 0.0, wx
    else:
        ax, ay, az = wy, -wx, 0.0
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / norm, ay / norm, az / norm
    return ax, ay, az, wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax


_KEY_BITS = 20  # per axis: endpoint cells within +-2**19 cells of the grid origin are grouped
# Lateral directions (cos, sin) in which a crowded endpoint cell keeps its angularly extreme rays: 3 -> 6 rays.
EXTREME_DIRECTIONS = np.array([[math.cos(a), math.sin(a)] for a in np.arange(3) * math.pi / 3])
EDGE_BIN_FACTOR = 3.0  # angular bins for finding the edge of the scan, in mean ray spacings


@njit(nogil=True)
def boundary_rays(origin, ends, bin_factor):
    """Rays on the edge of the scan's angular coverage (the image border, the rim of a hole).

    Ray directions are projected onto a plane across their mean direction (a
    virtual image) and binned at ``bin_factor`` times their mean spacing; a ray
    whose bin has an empty neighbour bin is on the edge. There the union of the
    rays is one-sided, so each of these rays may be the only one to cross some
    cells, and they are always cast. A sparse cloud is all edge.

    A wide scan (more than 1% of its rays, in a subsample of about 4096, over
    about 80 degrees from the mean direction: a rotating lidar, a panorama) is binned in azimuth and
    elevation instead (:func:`_spherical_edges`, azimuth wrapping around); then
    only rays within 10 degrees of straight up or down count as edge by angle.
    Otherwise rays more than about 80 degrees from the mean direction count as
    on the edge.
    """
    n = ends.shape[0]
    edge = np.zeros(n, dtype=np.bool_)
    if n < 16:
        edge[:] = True
        return edge
    ox, oy, oz = origin[0], origin[1], origin[2]
    mx, my, mz = 0.0, 0.0, 0.0
    for r in range(0, n, max(n // 4096, 1)):  # the mean direction of a subsample is enough
        rx, ry, rz = ends[r, 0] - ox, ends[r, 1] - oy, ends[r, 2] - oz
        norm = length3(rx, ry, rz)
        if norm > 0.0 and math.isfinite(norm):
            mx, my, mz = mx + rx / norm, my + ry / norm, mz + rz / norm
    norm = math.sqrt(mx * mx + my * my + mz * mz)
    if norm == 0.0:
        edge[:] = True
        return edge
    wx, wy, wz = mx / norm, my / norm, mz / norm
    ax, ay, az, bx, by, bz = _perpendicular_basis(wx, wy, wz)
    wide = 0
    sampled = 0
    for r in range(0, n, max(n // 4096, 1)):  # as is the share of rays beyond ~80 degrees
        rx, ry, rz = ends[r, 0] - ox, ends[r, 1] - oy, ends[r, 2] - oz
        sampled += 1
        if not rx * wx + ry * wy + rz * wz > 0.17 * length3(rx, ry, rz):
            wide += 1
    if wide > 0.01 * sampled:
        return _spherical_edges(origin, ends, bin_factor)
    u = np.empty(n)
    v = np.empty(n)
    low_u, low_v, high_u, high_v = np.inf, np.inf, -np.inf, -np.inf
    inside = 0
    for r in range(n):
        rx, ry, rz = ends[r, 0] - ox, ends[r, 1] - oy, ends[r, 2] - oz
        along = rx * wx + ry * wy + rz * wz
        if not along > 0.17 * length3(rx, ry, rz):  # beyond ~80 degrees (or overflowing)
            edge[r] = True
            continue
        inverse = 1.0 / along
        u[r] = (rx * ax + ry * ay + rz * az) * inverse
        v[r] = (rx * bx + ry * by + rz * bz) * inverse
        if not (math.isfinite(u[r]) and math.isfinite(v[r])):
            edge[r] = True
            continue
        low_u, high_u = min(low_u, u[r]), max(high_u, u[r])
        low_v, high_v = min(low_v, v[r]), max(high_v, v[r])
        inside += 1
    if inside < 16 or not (math.isfinite(high_u - low_u) and math.isfinite(high_v - low_v)):
        edge[:] = True
        return edge
    spacing = math.sqrt(max((high_u - low_u) * (high_v - low_v), 1e-300) / inside)
    size = bin_factor * max(spacing, 1e-12)
    # At most about 4 bins per ray (a wide, thin fan makes the mean spacing misleading), counting an axis the
    # rays do not spread along (a flat fan: all v equal) as one bin, so that neither axis alone can have more.
    while max((high_u - low_u) / size, 1.0) * max((high_v - low_v) / size, 1.0) > 4.0 * inside + 1024.0:
        size *= 1.5
    nu = int((high_u - low_u) / size) + 3
    nv = int((high_v - low_v) / size) + 3
    inverse_size = 1.0 / size
    count = np.zeros(nu * nv, dtype=np.int32)
    bin_of = np.empty(n, dtype=np.int64)
    for r in range(n):
        if not edge[r]:
            i = min(int((u[r] - low_u) * inverse_size) + 1, nu - 2)
            j = min(int((v[r] - low_v) * inverse_size) + 1, nv - 2)
            bin_of[r] = i * nv + j
            count[i * nv + j] += 1
    for r in range(n):
        if edge[r]:
            continue
        b = bin_of[r]
        if (
            count[b - nv - 1] == 0
            or count[b - nv] == 0
            or count[b - nv + 1] == 0
            or count[b - 1] == 0
            or count[b + 1] == 0
            or count[b + nv - 1] == 0
            or count[b + nv] == 0
            or count[b + nv + 1] == 0
        ):
            edge[r] = True
    return edge


@njit(inline="always")
def pseudo_azimuth(x, y):
    """A cheap stand-in for the azimuth ``atan2(y, x)`` (the "diamond angle"): in [0, 4), increasing with the
    angle, 0.5 to 1 unit per radian (no transcendental function)."""
    if y >= 0.0:
        return y / (x + y) if x >= 0.0 else 1.0 - x / (y - x)
    return 2.0 - y / (-x - y) if x < 0.0 else 3.0 + x / (x - y)


_AZIMUTH_COVERAGE_BINS = 360


@njit
def _spherical_edges(origin, ends, bin_factor):
    """:func:`boundary_rays` of a wide scan: directions binned in (azimuth, elevation), azimuth periodic.

    Cheap angles: :func:`pseudo_azimuth` and the tangent of the elevation.
    Bins are ``bin_factor`` times the mean spacing of the rays in these
    coordinates (over the azimuth range the scan covers, in 1-degree steps,
    times its elevation range); a ray whose bin has an empty neighbour (the azimuth wrapping
    around) is on the edge, and so are rays within 10 degrees of the poles,
    zero-length and overflowing rays.
    """
    n = ends.shape[0]
    edge = np.zeros(n, dtype=np.bool_)
    ox, oy, oz = origin[0], origin[1], origin[2]
    azimuth = np.empty(n)
    elevation = np.empty(n)
    low_e, high_e = np.inf, -np.inf
    covered = np.zeros(_AZIMUTH_COVERAGE_BINS, dtype=np.bool_)
    inside = 0
    pole = math.tan(math.radians(80.0))
    for r in range(n):
        rx, ry, rz = ends[r, 0] - ox, ends[r, 1] - oy, ends[r, 2] - oz
        if not (math.isfinite(rx) and math.isfinite(ry) and math.isfinite(rz)) or (rx == 0.0 and ry == 0.0):
            edge[r] = True
            continue
        a = pseudo_azimuth(rx, ry)
        e = rz / math.sqrt(rx * rx + ry * ry)  # tan(elevation) (inf over inf: NaN, an edge)
        if not (math.isfinite(a) and math.isfinite(e)) or abs(e) > pole:
            edge[r] = True
            continue
        azimuth[r], elevation[r] = a, e
        low_e, high_e = min(low_e, e), max(high_e, e)
        covered[min(int(a * 0.25 * _AZIMUTH_COVERAGE_BINS), _AZIMUTH_COVERAGE_BINS - 1)] = True
        inside += 1
    if inside < 16:
        edge[:] = True
        return edge
    span_a = 4.0 * np.count_nonzero(covered) / _AZIMUTH_COVERAGE_BINS
    spacing = math.sqrt(max(span_a * (high_e - low_e), 1e-300) / inside)
    size = bin_factor * max(spacing, 1e-12)
    # As in boundary_rays: a scan at one elevation (a planar lidar) counts its elevation axis as one bin.
    while max(4.0 / size, 1.0) * max((high_e - low_e) / size, 1.0) > 4.0 * inside + 1024.0:
        size *= 1.5
    nu = max(int(4.0 / size), 3)  # periodic: bins of 4 / nu, at least size wide
    nv = int((high_e - low_e) / size) + 3
    scale_u = nu / 4.0
    inverse_size = 1.0 / size
    count = np.zeros(nu * nv, dtype=np.int32)
    bin_of = np.empty(n, dtype=np.int64)
    for r in range(n):
        if not edge[r]:
            i = min(int(azimuth[r] * scale_u), nu - 1)
            j = min(int((elevation[r] - low_e) * inverse_size) + 1, nv - 2)
            bin_of[r] = i * nv + j
            count[i * nv + j] += 1
    for r in range(n):
        if edge[r]:
            continue
        i, j = bin_of[r] // nv, bin_of[r] % nv
        before = ((i + nu - 1) % nu) * nv
        here = i * nv
        after = ((i + 1) % nu) * nv
        if (
            count[before + j - 1] == 0
            or count[before + j] == 0
            or count[before + j + 1] == 0
            or count[here + j - 1] == 0
            or count[here + j + 1] == 0
            or count[after + j - 1] == 0
            or count[after + j] == 0
            or count[after + j + 1] == 0
        ):
            edge[r] = True
    return edge


# A scan of at least this many rays finds its edge rays in a second thread while it groups them.
MIN_RAYS_FOR_TWO_THREADS = 20_000


def select_rays(origin, ends, cut, collapse, directions, edge_bin_factor, threads=1):
    """Choose the rays to cast: all of them, or with ``collapse`` one set per crowded endpoint cell.

    Collapsing duplicate endpoints: rays are grouped by the cell of their end
    point (any cell, in the grid or not; rays cut at max range apart from the
    others). A group of at most ``2 * len(directions)`` rays casts them all,
    which is exact. A larger group casts only its angularly extreme rays: each
    ray's direction is given two angular coordinates across the group's first
    ray, and the rays with the least and greatest coordinate along each of the
    lateral ``directions`` are kept. The rays of one group are within a cell of
    each other at their ends and converge towards the sensor, so the extreme
    rays, with those of the neighbouring groups, cross nearly every cell that the
    group's other rays cross; where there are no neighbouring groups, on the edge
    of the scan, every ray is cast (:func:`boundary_rays`). Hits (the end cells)
    do not depend on the choice.

    With ``threads`` > 1, a scan of at least ``MIN_RAYS_FOR_TWO_THREADS`` rays
    finds its edge rays in a worker thread while this one groups them; the
    result is the same.

    Returns the indices of the rays to cast, in input order.
    """
    n = ends.shape[0]
    if not collapse:
        return np.arange(n)
    if threads > 1 and n >= MIN_RAYS_FOR_TWO_THREADS:
        future = scan_pool(1).submit(boundary_rays, origin, ends, edge_bin_factor)
        try:
            group_of, counts, extreme_ray = group_rays(origin, ends, cut, directions)
        finally:
            edge = future.result()
    else:
        group_of, counts, extreme_ray = group_rays(origin, ends, cut, directions)
        edge = boundary_rays(origin, ends, edge_bin_factor)
    return choose_rays(group_of, counts, extreme_ray, edge)


@njit(nogil=True)
def group_rays(origin, ends, cut, directions):
    """:func:`select_rays`' groups: (group of each ray, -1 alone; rays per group; each group's extreme rays)."""
    n = ends.shape[0]
    # Group by end cell: packed cell keys, then an open-addressing hash table from key to group id,
    # consulted only where the key changes (consecutive rays of a depth image often share their cell).
    half = 1 << (_KEY_BITS - 1)
    keys = np.empty(n, dtype=np.int64)
    runs = 0
    previous = -2
    for r in range(n):
        x = math.floor(ends[r, 0])
        y = math.floor(ends[r, 1])
        z = math.floor(ends[r, 2])
        far = not (-half <= x < half and -half <= y < half and -half <= z < half)
        if far or not math.isfinite(length3(ends[r, 0] - origin[0], ends[r, 1] - origin[1], ends[r, 2] - origin[2])):
            keys[r] = -1  # far away: a group of its own
        else:
            key = ((((int(x) + half) << _KEY_BITS) | (int(y) + half)) << _KEY_BITS | (int(z) + half)) << 1
            keys[r] = key | 1 if cut[r] else key
        if keys[r] != previous:
            runs += 1
            previous = keys[r]
    bits = 1
    while (1 << bits) < 2 * runs:
        bits += 1
    size = 1 << bits
    shift = np.uint64(64 - bits)
    table_key = np.full(size, -1, dtype=np.int64)
    table_group = np.empty(size, dtype=np.int64)
    group_of = np.empty(n, dtype=np.int64)
    num_groups = 0
    for r in range(n):
        key = keys[r]
        if key < 0:
            group_of[r] = -1
            continue
        if r > 0 and key == keys[r - 1]:
            group_of[r] = group_of[r - 1]
            continue
        slot = np.int64((np.uint64(key) * np.uint64(11400714819323198485)) >> shift)
        while True:
            stored = table_key[slot]
            if stored == key:
                group_of[r] = table_group[slot]
                break
            if stored == -1:
                table_key[slot] = key
                table_group[slot] = num_groups
                group_of[r] = num_groups
                num_groups += 1
                break
            slot = (slot + 1) & (size - 1)
    # Extremes are taken in angle around the sensor: each ray's direction as two angular coordinates in a
    # plane across the group's first ray, projected on each of the lateral ``directions`` (cos, sin).
    num_extremes = 2 * directions.shape[0]
    counts = np.zeros(num_groups, dtype=np.int64)
    extreme_ray = np.empty((num_groups, num_extremes), dtype=np.int64)
    extreme_value = np.empty((num_groups, num_extremes), dtype=np.float64)
    basis = np.empty((num_groups, 9), dtype=np.float64)
    for r in range(n):
        g = group_of[r]
        if g < 0:
            continue
        rx, ry, rz = ends[r, 0] - origin[0], ends[r, 1] - origin[1], ends[r, 2] - origin[2]
        first = counts[g] == 0
        if first:
            norm = length3(rx, ry, rz)
            if norm == 0.0:
                norm = 1.0
                rz = 1.0
            wx, wy, wz = rx / norm, ry / norm, rz / norm
            ax, ay, az, bx, by, bz = _perpendicular_basis(wx, wy, wz)
            basis[g, 0], basis[g, 1], basis[g, 2] = wx, wy, wz
            basis[g, 3], basis[g, 4], basis[g, 5] = ax, ay, az
            basis[g, 6], basis[g, 7], basis[g, 8] = bx, by, bz
        along = rx * basis[g, 0] + ry * basis[g, 1] + rz * basis[g, 2]
        if along <= 0.0:
            along = 1.0
        alpha = (rx * basis[g, 3] + ry * basis[g, 4] + rz * basis[g, 5]) / along
        beta = (rx * basis[g, 6] + ry * basis[g, 7] + rz * basis[g, 8]) / along
        for e in range(directions.shape[0]):
            value = directions[e, 0] * alpha + directions[e, 1] * beta
            if first or value < extreme_value[g, 2 * e]:
                extreme_value[g, 2 * e] = value
                extreme_ray[g, 2 * e] = r
            if first or value > extreme_value[g, 2 * e + 1]:
                extreme_value[g, 2 * e + 1] = value
                extreme_ray[g, 2 * e + 1] = r
        counts[g] += 1
    return group_of, counts, extreme_ray


@njit(nogil=True)
def choose_rays(group_of, counts, extreme_ray, edge):
    """:func:`select_rays`' choice: a ray alone, on the edge, in a small group, or one of its group's extremes."""
    n = group_of.shape[0]
    num_extremes = extreme_ray.shape[1]
    selected = np.empty(n, dtype=np.int64)
    num_selected = 0
    for r in range(n):
        g = group_of[r]
        keep = g < 0 or edge[r] or counts[g] <= num_extremes
        if not keep:
            for e in range(num_extremes):
                if extreme_ray[g, e] == r:
                    keep = True
                    break
        if keep:
            selected[num_selected] = r
            num_selected += 1
    return selected[:num_selected]
