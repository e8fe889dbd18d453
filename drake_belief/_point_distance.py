"""The least signed distance from many points to a few posed shapes, through a bin grid over their boxes.

``drake_belief._shape_distance.min_signed_distances`` tests every point
against every shape's grown box before it computes a distance; a depth image
of a scene with a robot in it has most of its points (table, floor, walls)
far from every shape, and pays G box tests for each. Here the union of the
shapes' grown boxes is cut into a coarse grid of bins, each listing the shapes
whose grown box overlaps it (compressed rows): a point outside the union costs
a few comparisons, one inside visits only its bin's shapes, in increasing
order, with the same box test and the same distance as the plain loop. The
result therefore equals ``min_signed_distances`` bit for bit at every finite
point (a shape left out of a point's bin is one whose box the plain loop
would also have skipped: the bin of a coordinate is a monotone function of
it, so a point inside a box has its bin between those of the box's corners).
A caller that only asks whether the least is below a value may let each
point stop at the first shape that puts it below (``stop``), and
:func:`points_within_threshold` returns the decisions themselves (a bool per
point and the few undecided points) instead of an array of distances.

One loop (``_scan``) serves both: a compiled helper called once per point
with the bins' arrays costs more than the whole test (numba counts the
references of every array argument at every call).

This module imports no pydrake.
"""

from __future__ import annotations

import numpy as np

from drake_belief._jit import njit
from drake_belief._shape_distance import grown_world_boxes, world_phi

# The most bins along an axis of the grid over the shapes' boxes (on a robot arm's 39 shapes and a depth
# image's points, 8 to 24 bins per axis cost the same, 64 more: the bins' lists outgrow the cache).
MAX_BINS = 16


@njit
def _bin(value: float, start: float, scale: float, bins: int) -> int:
    """The bin (0..bins - 1) of a coordinate at or above ``start`` (monotone in ``value``)."""
    if scale == 0.0:
        return 0
    k = int((value - start) * scale)
    return min(max(k, 0), bins - 1)


@njit
def _bin_grid(lower: np.ndarray, upper: np.ndarray, usable: np.ndarray, bins: int) -> tuple:
    """(union (6,): x0, x1, y0, y1, z0, z1; scale (3,); bins; first; members): the bins over the usable boxes.

    Bin b lists the shapes ``members[first[b]:first[b + 1]]``, in increasing order. With no usable shape or
    a non-finite box, one bin over all space lists every usable shape (the plain loop).
    """
    shapes = lower.shape[0]
    bins = max(bins, 1)
    low = np.full(3, np.inf)
    high = np.full(3, -np.inf)
    for g in range(shapes):
        if usable[g]:
            for axis in range(3):
                low[axis] = min(low[axis], lower[g, axis])
                high[axis] = max(high[axis], upper[g, axis])
    scale = np.zeros(3)
    for axis in range(3):
        if not (np.isfinite(low[axis]) and np.isfinite(high[axis])):
            low[:] = -np.inf
            high[:] = np.inf
            scale[:] = 0.0
            bins = 1
            break
        if high[axis] > low[axis]:
            scale[axis] = bins / (high[axis] - low[axis])
    first = np.zeros(bins * bins * bins + 1, dtype=np.int64)
    span = np.zeros((shapes, 6), dtype=np.int64)
    for g in range(shapes):
        if not usable[g]:
            continue
        for axis in range(3):
            span[g, 2 * axis] = _bin(lower[g, axis], low[axis], scale[axis], bins)
            span[g, 2 * axis + 1] = _bin(upper[g, axis], low[axis], scale[axis], bins)
        for i in range(span[g, 0], span[g, 1] + 1):
            for j in range(span[g, 2], span[g, 3] + 1):
                for k in range(span[g, 4], span[g, 5] + 1):
                    first[(i * bins + j) * bins + k + 1] += 1
    for b in range(bins * bins * bins):
        first[b + 1] += first[b]
    members = np.empty(first[-1], dtype=np.int64)
    filled = first[:-1].copy()
    for g in range(shapes):
        if not usable[g]:
            continue
        for i in range(span[g, 0], span[g, 1] + 1):
            for j in range(span[g, 2], span[g, 3] + 1):
                for k in range(span[g, 4], span[g, 5] + 1):
                    b = (i * bins + j) * bins + k
                    members[filled[b]] = g
                    filled[b] += 1
    union = np.array([low[0], high[0], low[1], high[1], low[2], high[2]])
    return union, scale, bins, first, members


@njit
def _scan(points_W, X_WG, kinds, params, hulls, cutoff, stop, bins, threshold, ambiguity, values, within, undecided):
    """The least phi of every point over its bin's shapes; return how many points were undecided.

    With ``values`` of N entries, write each point's least there (NaN for a non-finite point, +inf outside
    the union of the boxes); otherwise ``within[i]`` = least <= threshold - ambiguity and the points with
    |least - threshold| <= ambiguity listed in ``undecided``. Distances are exact in (threshold - ambiguity,
    cutoff]. One loop over the points for both, so no array changes hands per point.
    """
    inner = threshold - ambiguity
    lower, upper, usable = grown_world_boxes(X_WG, kinds, params, cutoff, hulls[0])
    union, scale, bins, first, members = _bin_grid(lower, upper, usable, bins)
    x0, x1, y0, y1, z0, z1 = union[0], union[1], union[2], union[3], union[4], union[5]
    sx, sy, sz = scale[0], scale[1], scale[2]
    write_values = values.shape[0] == points_W.shape[0]
    count = 0
    for i in range(points_W.shape[0]):
        px, py, pz = points_W[i, 0], points_W[i, 1], points_W[i, 2]
        if not (np.isfinite(px) and np.isfinite(py) and np.isfinite(pz)):
            best = np.nan
        elif not (px >= x0 and px <= x1 and py >= y0 and py <= y1 and pz >= z0 and pz <= z1):
            best = np.inf  # outside the union: outside every shape's box
        else:
            b = (_bin(px, x0, sx, bins) * bins + _bin(py, y0, sy, bins)) * bins + _bin(pz, z0, sz, bins)
            best = np.inf
            for m in range(first[b], first[b + 1]):
                g = members[m]
                if (
                    px < lower[g, 0]
                    or px > upper[g, 0]
                    or py < lower[g, 1]
                    or py > upper[g, 1]
                    or pz < lower[g, 2]
                    or pz > upper[g, 2]
                ):
                    continue
                phi = world_phi(X_WG[g], kinds[g], params[g], hulls, px, py, pz, inner, cutoff)
                if phi < best:
                    best = phi
                    if best < stop:
                        break
        if write_values:
            values[i] = best
        else:
            if best <= inner:
                within[i] = True
            if abs(best - threshold) <= ambiguity:
                undecided[count] = i
                count += 1
    return count


@njit
def binned_min_signed_distances(
    points_W: np.ndarray,
    X_WG: np.ndarray,
    kinds: np.ndarray,
    params: np.ndarray,
    inner: float,
    cutoff: float,
    stop: float,
    bins: int,
    hull_info: np.ndarray,
    hull_planes: np.ndarray,
    hull_loop_start: np.ndarray,
    hull_loops: np.ndarray,
) -> np.ndarray:
    """``min_signed_distances`` of every point (NaN where a coordinate is not finite), by a grid of bins.

    Args:
        points_W: (N, 3) world points, any of them non-finite (NaN is never at most, nor near, a threshold).
        stop: a point's shapes are visited only until one gives a value below ``stop`` (then the result,
            below ``stop``, is an upper bound of the least); -inf visits them all.
        bins: bins along each axis of the grid over the union of the shapes' boxes grown by ``cutoff``
            (at least 1; 1 visits every shape, as the plain loop does).
        The others: as ``drake_belief._shape_distance.min_signed_distances``.
    """
    hulls = (hull_info, hull_planes, hull_loop_start, hull_loops)
    values = np.empty(points_W.shape[0])
    none = np.zeros(0, dtype=np.bool_)
    _scan(points_W, X_WG, kinds, params, hulls, cutoff, stop, bins, inner, 0.0, values, none, np.zeros(0, np.int64))
    return values


@njit
def points_within_threshold(
    points_W: np.ndarray,
    X_WG: np.ndarray,
    kinds: np.ndarray,
    params: np.ndarray,
    threshold: float,
    ambiguity: float,
    bins: int,
    hull_info: np.ndarray,
    hull_planes: np.ndarray,
    hull_loop_start: np.ndarray,
    hull_loops: np.ndarray,
) -> tuple:
    """(within (N,) bool, undecided (K,) int64): the least phi of each point against ``threshold``.

    ``within[i]`` is phi_i <= threshold - ambiguity and ``undecided`` lists the points with
    |phi_i - threshold| <= ambiguity, for phi the values of :func:`binned_min_signed_distances` with
    inner = threshold - ambiguity and cutoff = threshold + ambiguity (the plain loop's decisions exactly):
    a point stops at the first shape that puts it below threshold - 3 ambiguity, where both tests
    answer as they would for the least. Non-finite points are neither.
    """
    hulls = (hull_info, hull_planes, hull_loop_start, hull_loops)
    n = points_W.shape[0]
    within = np.zeros(n, dtype=np.bool_)
    undecided = np.empty(n, dtype=np.int64)  # pages never written are never touched
    count = _scan(
        points_W,
        X_WG,
        kinds,
        params,
        hulls,
        threshold + ambiguity,
        threshold - 3.0 * ambiguity,
        bins,
        threshold,
        ambiguity,
        np.empty(0),
        within,
        undecided,
    )
    return within, undecided[:count].copy()


def bins_for(points: int) -> int:
    """Bins along each axis for ``points`` points: about one bin per 16 points, at most ``MAX_BINS`` per axis."""
    return int(min(MAX_BINS, max(1, round((points / 16.0) ** (1.0 / 3.0)))))
