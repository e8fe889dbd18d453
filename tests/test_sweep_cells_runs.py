"""The shape kernel's sweep (runs of cells per row, per-row bounds) against testing every cell at every sample,
and a second robot's cells (capped cylinders, a box, a ball) against Drake's point queries."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import FixedOffsetFrame, RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.planning import RobotDiagramBuilder

from drake_belief import VoxelGrid, _cell_sweep, prism_mesh, write_obj
from drake_belief import _shape_distance as kernel
from drake_belief._convex_distance import convex_signed_distances
from drake_belief.systems.kernel_shapes import compile_shapes, kernel_shape
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.robot_geometry import cells_inside, drake_cells_inside, robot_geometry_ids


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
        count = _cell_sweep.sweep_cells(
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


def capped_arm():
    """A second robot: three revolute links of capped cylinders (a cylinder and a ball at each end, as the
    Panda's links are: one capsule for the touch test), a box and a lone ball, along different axes."""
    builder = RobotDiagramBuilder(0.0)
    plant = builder.plant()
    instance = plant.AddModelInstance("capped")
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.1))
    parent, X_PJ = plant.world_body(), RigidTransform()
    axes = ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.2])
    for n, axis in enumerate(axes):
        body = plant.AddRigidBody(f"link{n}", instance, inertia)
        frame = plant.AddFrame(FixedOffsetFrame(f"mount{n}", parent.body_frame(), X_PJ))
        plant.AddJoint(RevoluteJoint(f"joint{n}", frame, body.body_frame(), np.array(axis) / np.linalg.norm(axis)))
        X_BG = RigidTransform(RollPitchYaw(0.0, np.pi / 2, 0.1 * n), [0.12, 0.0, 0.0])
        radius = 0.05 - 0.01 * n
        shapes = [(Cylinder(radius, 0.24), X_BG)]
        shapes += [(Sphere(radius), RigidTransform([x, 0.0, 0.0])) for x in (0.0, 0.24)]
        if n == 1:
            shapes.append((Box(0.08, 0.05, 0.12), RigidTransform(RollPitchYaw(0.4, 0.2, 0.0), [0.12, 0.07, 0.0])))
        if n == 2:
            shapes.append((Sphere(0.045), RigidTransform([0.3, 0.0, 0.03])))
        for k, (shape, X) in enumerate(shapes):
            plant.RegisterCollisionGeometry(body, X, shape, f"g{n}_{k}", CoulombFriction())
        parent, X_PJ = body, RigidTransform([0.24, 0.0, 0.0])
    plant.Finalize()
    return builder.Build(), instance


def test_a_second_robots_motion_and_cells_inside_equal_drakes():
    """The capped-cylinder arm along a motion (kernel against Drake's point queries), and its cells now."""
    diagram, instance = capped_arm()
    grid = VoxelGrid((40, 40, 22), 0.02, (-0.4, -0.4, -0.22))
    fast = RobotCellQuery(diagram, [instance], grid)
    slow = RobotCellQuery(diagram, [instance], grid, method="drake")
    motion = np.array([[0.0, 0.3, -0.5], [0.6, -0.2, 0.4]])
    cells = fast.motion_cells(motion)
    reference = slow.motion_cells(motion)
    assert cells.touched.sum() > 500 and cells.inside.sum() > 50
    np.testing.assert_array_equal(cells.touched, reference.touched)
    np.testing.assert_array_equal(cells.inside, reference.inside)
    plant = diagram.plant()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), motion[1])
    scene_graph = diagram.scene_graph()
    query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    ids = robot_geometry_ids(plant, [instance])
    now = cells_inside(query_object, grid, ids)
    assert now.sum() > 20
    np.testing.assert_array_equal(now, drake_cells_inside(query_object, grid, ids))
