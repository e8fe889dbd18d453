"""The shape kernel's sweep (runs of cells per row, per-row bounds) against testing every cell at every sample."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw

from drake_belief import VoxelGrid, prism_mesh, write_obj
from drake_belief import _shape_distance as kernel
from drake_belief._convex_distance import convex_signed_distances
from drake_belief.systems.kernel_shapes import compile_shapes, kernel_shape


@pytest.fixture(scope="module")
def shape_set(tmp_path_factory):
    """One of every kernel kind (a convex prism among them), as (kinds, params, X_GS, hulls)."""
    path = tmp_path_factory.mktemp("prism") / "prism.obj"
    write_obj(str(path), *prism_mesh(0.05, 0.2, 7, (0.01, -0.02, 0.0)))
    shapes = [Sphere(0.06), Cylinder(0.045, 0.22), Box(0.16, 0.07, 0.1), Capsule(0.04, 0.18), Convex(str(path), 1.2)]
    compiled = [kernel_shape(shape)[0] for shape in shapes]
    assert all(c is not None for c in compiled)
    return compile_shapes(compiled)  # pyright: ignore[reportArgumentType]


def every_cell(grid, X_WG, kinds, params, hulls, take, threshold):
    """(marked, undecided) flat masks by the signed distance at every cell centre, for every sample and shape."""
    centres = grid.flat_cell_center(np.arange(grid.num_cells))
    phi = np.full((X_WG.shape[0], grid.num_cells), np.inf)
    for s in np.flatnonzero(take):
        for g, kind in enumerate(kinds):
            if kind == kernel.CONVEX:
                values = convex_signed_distances(*hulls.arrays(), int(params[g, 0]), X_WG[s, g], centres)
            else:
                values = kernel.signed_distances(int(kind), params[g], X_WG[s, g], centres)
            phi[s] = np.minimum(phi[s], values)
    marked = np.any(phi <= threshold - kernel.AMBIGUITY, axis=0)
    undecided = ~marked & np.any(np.abs(phi - threshold) <= kernel.AMBIGUITY, axis=0)
    return marked, undecided


def sweep(grid, X_WG, kinds, params, hulls, take, touch_threshold, inside_threshold):
    """The kernel's (touched, inside, undecided touched cells, undecided inside cells)."""
    touched = np.zeros(grid.num_cells, dtype=bool)
    inside = np.zeros(grid.num_cells, dtype=bool)
    every = (np.arange(kinds.size), kinds, params)
    room = 16
    while True:
        ambiguous = np.zeros((room, 3), dtype=np.int64)
        touched[:] = False
        inside[:] = False
        count = kernel.sweep_cells(
            X_WG,
            *every,
            *every,
            np.asarray(grid.shape, dtype=np.int64),
            np.asarray(grid.origin, dtype=np.float64),
            float(grid.resolution),
            touch_threshold,
            inside_threshold,
            take,
            touched,
            inside,
            ambiguous,
            *hulls.arrays(),
        )
        if count <= room:
            break
        room = count
    rows = ambiguous[:count]
    open_touched = np.zeros(grid.num_cells, dtype=bool)
    open_inside = np.zeros(grid.num_cells, dtype=bool)
    open_touched[rows[rows[:, 2] == 0, 1]] = True
    open_inside[rows[rows[:, 2] == 1, 1]] = True
    return touched, inside, open_touched & ~touched, open_inside & ~inside


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sweep_equals_every_cell_at_every_sample(shape_set, seed):
    """Shapes moving by a fraction of a cell per sample (overlapping runs, as along a motion) and jumping."""
    kinds, params, X_GS, hulls = shape_set
    grid = VoxelGrid((34, 30, 26), 0.02, (-0.34, -0.3, -0.26))
    rng = np.random.default_rng(seed)
    samples = 7
    X_WG = np.empty((samples, kinds.size, 3, 4))
    for g in range(kinds.size):
        rpy, p = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.2, 0.2, 3)
        for s in range(samples):
            if s == 4:  # a jump: runs that neither overlap nor meet the earlier ones
                rpy, p = rpy + rng.uniform(-1.0, 1.0, 3), p + rng.uniform(-0.1, 0.1, 3)
            X = RigidTransform(RollPitchYaw(rpy + 0.05 * s), p + 0.006 * s * np.array([1.0, -0.5, 0.3])).GetAsMatrix34()
            X_WG[s, g, :, :3] = X[:, :3] @ X_GS[g, :, :3]
            X_WG[s, g, :, 3] = X[:, :3] @ X_GS[g, :, 3] + X[:, 3]
    take = np.array([True, False, True, True, False, True, True])
    for touch_threshold, inside_threshold in ((0.02, -0.0173), (0.0, -0.005), (-0.01, -0.03)):
        touched, inside, open_touched, open_inside = sweep(
            grid, X_WG, kinds, params, hulls, take, touch_threshold, inside_threshold
        )
        expected_touched, expected_open_touched = every_cell(
            grid, X_WG, kinds, params, hulls, np.ones(samples, dtype=bool), touch_threshold
        )
        expected_inside, expected_open_inside = every_cell(grid, X_WG, kinds, params, hulls, take, inside_threshold)
        assert expected_inside.sum() > 100
        np.testing.assert_array_equal(touched, expected_touched)
        np.testing.assert_array_equal(inside, expected_inside)
        np.testing.assert_array_equal(open_touched, expected_open_touched)
        np.testing.assert_array_equal(open_inside, expected_open_inside)


def test_cells_at_the_threshold_are_left_undecided_inside_runs():
    """Balls on cell centres whose shells of cells sit at the threshold (to rounding): every one is reported."""
    grid = VoxelGrid((21, 19, 23), 0.01, (-0.1, -0.09, -0.11))
    kinds = np.array([kernel.SPHERE, kernel.SPHERE])
    params = np.array([[0.035, 0.0, 0.0], [0.045, 0.0, 0.0]])
    hulls = compile_shapes([])[3]
    X_WG = np.zeros((3, 2, 3, 4))
    X_WG[..., :3] = np.eye(3)
    for s in range(3):
        X_WG[s, 0, :, 3] = grid.flat_cell_center(np.array([grid.num_cells // 2 + s]))[0]
        X_WG[s, 1, :, 3] = X_WG[s, 0, :, 3] + [0.02, -0.01 * s, 0.0]
    take = np.ones(3, dtype=bool)
    # Cells 5 and 6 cells from a centre lie at 0.015 outside / inside a ball of radius 0.035 / 0.045.
    touched, inside, open_touched, open_inside = sweep(grid, X_WG, kinds, params, hulls, take, 0.015, -0.015)
    expected_touched, expected_open_touched = every_cell(grid, X_WG, kinds, params, hulls, take, 0.015)
    expected_inside, expected_open_inside = every_cell(grid, X_WG, kinds, params, hulls, take, -0.015)
    assert expected_open_touched.sum() > 0 and expected_open_inside.sum() > 0
    np.testing.assert_array_equal(touched, expected_touched)
    np.testing.assert_array_equal(inside, expected_inside)
    np.testing.assert_array_equal(open_touched, expected_open_touched)
    np.testing.assert_array_equal(open_inside, expected_open_inside)
