"""The binned least signed distance of points against the plain loop over every shape, bit for bit.

Points are drawn where the bins could go wrong: exactly on the faces of every
shape's grown box and one ulp either side, exactly on the edges between bins,
on and just outside the union of the boxes, far outside it, and non-finite.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Sphere
from pydrake.math import RollPitchYaw

from drake_belief import prism_mesh, write_obj
from drake_belief._point_distance import MAX_BINS, binned_min_signed_distances, bins_for, points_within_threshold
from drake_belief._shape_distance import grown_world_boxes, min_signed_distances
from drake_belief.systems import kernel_shapes
from drake_belief.systems.robot_geometry import (
    drake_points_within_distance,
    points_within_distance,
    robot_geometry_ids,
)

INNER, CUTOFF = 0.02 - 1e-9, 0.02 + 1e-9


@pytest.fixture(scope="module")
def posed_shapes(tmp_path_factory):
    """(X_WS (G, 3, 4), kinds, params, hull arrays): every kernel kind, at random poses, some overlapping."""
    path = tmp_path_factory.mktemp("hull") / "prism.obj"
    write_obj(path, *prism_mesh(0.05, 0.12, sides=7, offset=(0.01, -0.02, 0.03)))
    shapes = [Sphere(0.05), Cylinder(0.04, 0.2), Box(0.1, 0.06, 0.3), Capsule(0.03, 0.15), Convex(str(path))]
    compiled = []
    for shape in shapes * 3:
        found, reason = kernel_shapes.kernel_shape(shape)
        assert found is not None, reason
        compiled.append(found)
    kinds, params, X_GS, hulls = kernel_shapes.compile_shapes(compiled)
    rng = np.random.default_rng(5)
    X_WS = np.empty_like(X_GS)
    for g in range(kinds.shape[0]):
        R = RollPitchYaw(*rng.uniform(-np.pi, np.pi, 3)).ToRotationMatrix().matrix()
        p = rng.uniform(-0.3, 0.3, 3)
        X_WS[g, :, :3] = R @ X_GS[g, :, :3]
        X_WS[g, :, 3] = R @ X_GS[g, :, 3] + p
    return X_WS, kinds, params, hulls.arrays()


def awkward_points(lower, upper, usable, bins, rng):
    """Points on and one ulp either side of every box face and bin edge, in and around the union, and non-finite."""
    low, high = lower[usable].min(axis=0), upper[usable].max(axis=0)
    edges = [np.linspace(low[a], high[a], bins + 1) for a in range(3)]
    edges = [np.r_[e, low[a] + np.arange(bins + 1) * ((high[a] - low[a]) / bins)] for a, e in enumerate(edges)]
    faces = [np.r_[lower[usable, a], upper[usable, a]] for a in range(3)]
    values = [np.unique(np.r_[e, f]) for e, f in zip(edges, faces)]
    values = [np.unique(np.r_[v, np.nextafter(v, -np.inf), np.nextafter(v, np.inf)]) for v in values]
    points = [rng.uniform(low - 0.05, high + 0.05, (3000, 3))]
    for axis in range(3):  # each awkward coordinate with the other two random inside the union
        block = rng.uniform(low, high, (values[axis].shape[0], 3))
        block[:, axis] = values[axis]
        points.append(block)
    for pick in itertools.product((lower, upper), repeat=3):  # every corner of every box
        points.append(np.stack([pick[axis][usable, axis] for axis in range(3)], axis=1))
    points.append(rng.uniform(-50.0, 50.0, (200, 3)))
    special = np.array([[np.nan, 0.0, 0.0], [0.0, np.nan, 0.0], [0.0, 0.0, np.inf], [-np.inf, 0.0, 0.0]])
    points.append(np.r_[special, np.full((1, 3), np.nan), low[None], high[None]])
    return np.ascontiguousarray(np.vstack(points))


def plain(points, X_WS, kinds, params, hulls, inner=INNER, cutoff=CUTOFF):
    """The plain loop on the finite points, NaN at the others."""
    finite = np.all(np.isfinite(points), axis=1)
    result = np.full(points.shape[0], np.nan)
    result[finite] = min_signed_distances(points[finite], X_WS, kinds, params, inner, cutoff, *hulls)
    return result


@pytest.mark.parametrize("bins", [1, 2, 5, 16, 33])
def test_binned_equals_the_plain_loop_bit_for_bit(posed_shapes, bins):
    X_WS, kinds, params, hulls = posed_shapes
    lower, upper, usable = grown_world_boxes(X_WS, kinds, params, CUTOFF, hulls[0])
    points = awkward_points(lower, upper, usable, bins, np.random.default_rng(bins))
    expected = plain(points, X_WS, kinds, params, hulls)
    assert np.sum(expected <= INNER) > 100 and np.sum(np.isinf(expected)) > 100
    ours = binned_min_signed_distances(points, X_WS, kinds, params, INNER, CUTOFF, -np.inf, bins, *hulls)
    np.testing.assert_array_equal(ours.view(np.int64), expected.view(np.int64))


def test_stopping_below_a_value_only_changes_values_below_it(posed_shapes):
    X_WS, kinds, params, hulls = posed_shapes
    lower, upper, usable = grown_world_boxes(X_WS, kinds, params, CUTOFF, hulls[0])
    points = awkward_points(lower, upper, usable, 16, np.random.default_rng(0))
    expected = plain(points, X_WS, kinds, params, hulls)
    stop = 0.0
    ours = binned_min_signed_distances(points, X_WS, kinds, params, INNER, CUTOFF, stop, 16, *hulls)
    below = expected < stop
    assert below.sum() > 50
    assert np.all((ours[below] >= expected[below]) & (ours[below] < stop))
    np.testing.assert_array_equal(ours[~below].view(np.int64), expected[~below].view(np.int64))


@pytest.mark.parametrize("threshold, ambiguity", [(0.02, 1e-9), (0.0, 1e-9), (-0.01, 1e-9), (0.02, 0.005)])
def test_within_and_undecided_are_the_plain_loops_decisions(posed_shapes, threshold, ambiguity):
    X_WS, kinds, params, hulls = posed_shapes
    inner, cutoff = threshold - ambiguity, threshold + ambiguity
    lower, upper, usable = grown_world_boxes(X_WS, kinds, params, cutoff, hulls[0])
    points = awkward_points(lower, upper, usable, 16, np.random.default_rng(3))
    expected = plain(points, X_WS, kinds, params, hulls, inner, cutoff)
    within, undecided = points_within_threshold(points, X_WS, kinds, params, threshold, ambiguity, 16, *hulls)
    np.testing.assert_array_equal(within, expected <= inner)
    np.testing.assert_array_equal(undecided, np.flatnonzero(np.abs(expected - threshold) <= ambiguity))
    assert within.sum() > 20 and (ambiguity < 1e-6 or undecided.size > 10)


@pytest.mark.parametrize("cutoff", [np.inf, -1.0])
def test_unbounded_and_empty_boxes(posed_shapes, cutoff):
    """Boxes grown without bound (every finite point visits every shape) or shrunk to nothing (none)."""
    X_WS, kinds, params, hulls = posed_shapes
    rng = np.random.default_rng(1)
    points = np.r_[rng.uniform(-1.0, 1.0, (500, 3)), [[np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0]]]
    expected = plain(points, X_WS, kinds, params, hulls, -np.inf, cutoff)
    ours = binned_min_signed_distances(points, X_WS, kinds, params, -np.inf, cutoff, -np.inf, 16, *hulls)
    np.testing.assert_array_equal(ours.view(np.int64), expected.view(np.int64))
    assert np.all(np.isfinite(ours[:500])) if cutoff == np.inf else np.all(np.isinf(ours[:500]))


def test_bins_for_grows_with_the_points_up_to_the_most():
    assert bins_for(0) == 1 and bins_for(10) == 1
    assert bins_for(10_000) < MAX_BINS <= bins_for(10**6) == MAX_BINS


def test_points_within_distance_on_awkward_points_equals_drakes(panda):
    plant, instance = panda.plant, panda.instance
    ids = robot_geometry_ids(plant, [instance])
    query_object = panda.query_at(np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.7, 0.02, 0.02]))
    compiled = kernel_shapes.compiled_shapes(query_object.inspector(), ids)
    X_WS, hulls = compiled.world_poses(query_object), compiled.hulls.arrays()
    for margin in (0.0, 0.02):
        lower, upper, usable = grown_world_boxes(X_WS, compiled.kinds, compiled.params, margin + 1e-9, hulls[0])
        bins = 8
        for _ in range(3):  # the bins points_within_distance will take for these points
            points = awkward_points(lower, upper, usable, bins, np.random.default_rng(7))
            bins = bins_for(points.shape[0])
        assert bins_for(points.shape[0]) == bins
        within = points_within_distance(query_object, ids, points, margin)
        np.testing.assert_array_equal(within, drake_points_within_distance(query_object, ids, points, margin))
        assert within.sum() > 30 and not within[~np.all(np.isfinite(points), axis=1)].any()
        strided = np.hstack([points, points])[:, :3]  # not C-contiguous
        np.testing.assert_array_equal(points_within_distance(query_object, ids, strided, margin), within)
