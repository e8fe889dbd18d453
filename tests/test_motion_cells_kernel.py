"""The compiled shape kernel of motion cells against Drake: signed distances, and cells equal to the Drake path."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.planning import RobotDiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import VoxelGrid, _cell_sweep
from drake_belief import _shape_distance as kernel
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS

SHAPES = {
    "sphere": (Sphere(0.07), kernel.SPHERE, (0.07, 0.0, 0.0)),
    "cylinder": (Cylinder(0.05, 0.3), kernel.CYLINDER, (0.05, 0.3, 0.0)),
    "box": (Box(0.3, 0.1, 0.16), kernel.BOX, (0.15, 0.05, 0.08)),
    "capsule": (Capsule(0.04, 0.25), kernel.CAPSULE, (0.04, 0.25, 0.0)),
}


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_signed_distance_equals_drakes(name):
    """The kernel's closed form against ComputeSignedDistanceToPoint at random points, in and out, at random poses."""
    shape, kind, params = SHAPES[name]
    rng = np.random.default_rng(len(name))
    builder = RobotDiagramBuilder(0.0)
    plant = builder.plant()
    poses = [RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.5, 0.5, 3)) for _ in range(4)]
    for n, X_WG in enumerate(poses):
        plant.RegisterCollisionGeometry(plant.world_body(), X_WG, shape, f"{name}{n}", CoulombFriction())
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query_object = (
        diagram.scene_graph().get_query_output_port().Eval(diagram.scene_graph().GetMyContextFromRoot(context))
    )
    inspector = query_object.inspector()
    for X_WG in poses:
        # Points near and inside the shape (its scale is ~0.1 m) and a few far away.
        points = np.vstack([X_WG.translation() + rng.normal(0.0, 0.1, (300, 3)), rng.uniform(-1.5, 1.5, (30, 3))])
        ours = kernel.signed_distances(kind, np.array(params), X_WG.GetAsMatrix34(), points)
        assert np.any(ours < 0) and np.any(ours > 0)
        for point, distance in zip(points, ours):
            found = [
                d
                for d in query_object.ComputeSignedDistanceToPoint(point, 10.0)
                if np.allclose(query_object.GetPoseInWorld(d.id_G).GetAsMatrix34(), X_WG.GetAsMatrix34())
            ]
            assert len(found) == 1, inspector.GetName(found[0].id_G) if found else "none"
            assert abs(found[0].distance - distance) <= 1e-12


@pytest.fixture(scope="module")
def panda(panda_robot_diagram):
    return panda_robot_diagram


def both(diagram, instances, grid, **kwargs):
    return (
        RobotCellQuery(diagram, instances, grid, **kwargs),
        RobotCellQuery(diagram, instances, grid, method="drake", **kwargs),
    )


def test_panda_cells_equal_the_drake_path_at_random_configurations(panda):
    diagram, instance = panda
    grid = VoxelGrid((45, 45, 34), 0.04, (-0.9, -0.9, -0.15))
    fast, slow = both(diagram, [instance], grid)
    plant = diagram.plant()
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    rng = np.random.default_rng(3)
    for n in range(6):
        q = rng.uniform(lower, upper)
        threshold = None if n % 2 else float(rng.uniform(0.0, 0.05))
        touched, inside = fast.cells_at(q, threshold=threshold)
        expected_touched, expected_inside = slow.cells_at(q, threshold=threshold)
        assert touched.sum() > 50 and inside.sum() > 0
        np.testing.assert_array_equal(touched, expected_touched)
        np.testing.assert_array_equal(inside, expected_inside)


def test_panda_motion_cells_equal_the_drake_path(panda):
    diagram, instance = panda
    grid = VoxelGrid((15, 20, 20), 0.04, (0.1, -0.4, 0.0))
    fast, slow = both(diagram, [instance], grid)
    middle = PANDA_HOME_POSITIONS.copy()
    middle[[0, 1, 3]] += [0.5, 0.2, 0.1]
    end = PANDA_HOME_POSITIONS.copy()
    end[[0, 1, 3]] += [0.1, 0.4, 0.5]
    knots = np.column_stack([PANDA_HOME_POSITIONS, middle, end])
    for trajectory in (
        PiecewisePolynomial.FirstOrderHold([0.0, 1.0], knots[:, [0, 2]]),
        PiecewisePolynomial.CubicShapePreserving([0.0, 0.5, 1.0], knots),
    ):
        cells = fast.motion_cells(trajectory)
        reference = slow.motion_cells(trajectory)
        np.testing.assert_array_equal(cells.configurations, reference.configurations)
        assert cells.threshold == reference.threshold
        assert cells.touched.sum() > 100 and cells.inside.sum() > 10
        np.testing.assert_array_equal(cells.touched, reference.touched)
        np.testing.assert_array_equal(cells.inside, reference.inside)


def toy_robot(shapes):
    """Revolute links in a chain, each carrying the given shapes (a list per link of (shape, X_BG))."""
    builder = RobotDiagramBuilder(0.0)
    plant = builder.plant()
    instance = plant.AddModelInstance("toy")
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.1))
    parent = plant.world_body()
    for n, link_shapes in enumerate(shapes):
        body = plant.AddRigidBody(f"link{n}", instance, inertia)
        axis = np.array([0.0, 0.0, 1.0]) if n == 0 else np.array([0.0, 1.0, 0.3]) / np.hypot(1.0, 0.3)
        plant.AddJoint(RevoluteJoint(f"joint{n}", parent.body_frame(), body.body_frame(), axis))
        for k, (shape, X_BG) in enumerate(link_shapes):
            plant.RegisterCollisionGeometry(body, X_BG, shape, f"g{n}_{k}", CoulombFriction())
        parent = body
    plant.Finalize()
    return builder.Build(), instance


def test_boxes_capsules_and_drake_only_shapes_equal_the_drake_path():
    """Box and capsule by the kernel, an ellipsoid (not the kernel's) by Drake's queries, mixed in one robot."""
    tilt = RigidTransform(RollPitchYaw(0.3, -0.5, 0.2), [0.25, 0.05, 0.0])
    diagram, instance = toy_robot(
        [
            [(Box(0.3, 0.12, 0.08), tilt), (Capsule(0.05, 0.2), RigidTransform([0.0, 0.1, 0.1]))],
            [
                (Ellipsoid(0.1, 0.06, 0.05), RigidTransform([0.1, 0.3, 0.0])),
                (Box(0.05, 0.05, 0.4), RigidTransform(RollPitchYaw(0.7, 0.0, 0.0), [0.0, 0.4, 0.1])),
            ],
        ]
    )
    grid = VoxelGrid((30, 30, 25), 0.03, (-0.45, -0.45, -0.1))
    fast, slow = both(diagram, [instance], grid)
    assert fast._slow.size == 1 and fast._fast.size == 3  # the ellipsoid goes to Drake
    trajectory = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 2.5], [-0.4, 0.9]]))
    cells = fast.motion_cells(trajectory)
    reference = slow.motion_cells(trajectory)
    assert cells.touched.sum() > 100 and cells.inside.sum() > 10
    np.testing.assert_array_equal(cells.touched, reference.touched)
    np.testing.assert_array_equal(cells.inside, reference.inside)


def test_distances_at_the_threshold_are_decided_by_drake():
    """Cell centres exactly at the threshold (a ball centred on a cell): the kernel leaves them to Drake."""
    diagram, instance = toy_robot([[(Sphere(0.05), RigidTransform())]])
    # The ball's centre (the origin) is the centre of a cell, its neighbours' centres are 0.1 m away.
    grid = VoxelGrid((5, 5, 5), 0.1, (-0.25, -0.25, -0.25))
    fast, slow = both(diagram, [instance], grid)
    rows = []
    for threshold in (0.05, 0.05 + 1e-12, 0.05 - 1e-12, 0.0, -0.05):
        touched, inside = fast.cells_at([0.0], threshold=threshold)
        expected_touched, expected_inside = slow.cells_at([0.0], threshold=threshold)
        np.testing.assert_array_equal(touched, expected_touched)
        np.testing.assert_array_equal(inside, expected_inside)
        rows.append(int(touched.sum()))
    assert rows[1] == 7 and rows[2] == 1  # the six face neighbours sit at 0.05 (to rounding)
    touched = np.zeros(grid.num_cells, dtype=bool)
    inside = np.zeros(grid.num_cells, dtype=bool)
    ambiguous = np.zeros((16, 3), dtype=np.int64)
    X_WG = np.zeros((1, 1, 3, 4))
    X_WG[0, 0, :, :3] = np.eye(3)
    one = (np.zeros(1, dtype=np.int64), np.array([kernel.SPHERE]), np.array([[0.05, 0.0, 0.0]]))
    no_hulls = (np.zeros((0, 9)), np.zeros((0, 4)), np.zeros(1, dtype=np.int64), np.zeros((0, 3)))
    count = _cell_sweep.sweep_cells(
        X_WG,
        *one,
        *one,
        np.array(grid.shape),
        np.asarray(grid.origin),
        0.1,
        0.05,
        -0.5,
        np.ones(1, dtype=bool),
        touched,
        inside,
        ambiguous,
        *no_hulls,
    )
    assert count == 6 and touched.sum() == 1 and np.all(ambiguous[:6, 2] == 0)


def test_motion_cells_do_not_depend_on_the_thread_count(panda):
    """The shapes swept in parts by several threads at once: the Panda and a second robot (boxes, a capsule, a
    ball, an ellipsoid left to Drake) give Drake's cells in any thread count."""
    diagram, instance = panda
    grid = VoxelGrid((15, 20, 20), 0.04, (0.1, -0.4, 0.0))
    end = PANDA_HOME_POSITIONS.copy()
    end[[0, 1, 3]] += [0.5, 0.4, 0.5]
    panda_motion = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.column_stack([PANDA_HOME_POSITIONS, end]))
    toy, toy_instance = toy_robot(
        [
            [(Box(0.3, 0.12, 0.08), RigidTransform([0.25, 0.05, 0.0])), (Capsule(0.05, 0.2), RigidTransform())],
            [
                (Ellipsoid(0.1, 0.06, 0.05), RigidTransform([0.1, 0.3, 0.0])),
                (Box(0.05, 0.05, 0.4), RigidTransform(RollPitchYaw(0.7, 0.0, 0.0), [0.0, 0.4, 0.1])),
                (Sphere(0.05), RigidTransform([0.0, 0.5, 0.0])),
            ],
        ]
    )
    toy_grid = VoxelGrid((30, 30, 25), 0.03, (-0.45, -0.45, -0.1))
    toy_motion = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 2.5], [-0.4, 0.9]]))
    for robot, instances, robot_grid, trajectory in (
        (diagram, [instance], grid, panda_motion),
        (toy, [toy_instance], toy_grid, toy_motion),
    ):
        reference = RobotCellQuery(robot, instances, robot_grid, method="drake").motion_cells(trajectory)
        assert reference.touched.sum() > 100 and reference.inside.sum() > 10
        for threads in (1, 2, 3, 64):
            cells = RobotCellQuery(robot, instances, robot_grid, threads=threads).motion_cells(trajectory)
            np.testing.assert_array_equal(cells.touched, reference.touched, err_msg=f"{threads} threads")
            np.testing.assert_array_equal(cells.inside, reference.inside, err_msg=f"{threads} threads")


@pytest.mark.parametrize("room", [4096, 1])
def test_undecided_cells_in_several_threads_are_decided_by_drake(monkeypatch, room):
    """Three balls centred on cells, their face neighbours' centres at the threshold, swept in three threads:
    Drake decides every undecided cell, also when the rows overflow their first room (each part swept again
    with the masks as the threads left them)."""
    from drake_belief.systems import motion

    monkeypatch.setattr(motion, "_AMBIGUOUS_ROOM", room)
    diagram, instance = toy_robot(
        [[(Sphere(0.05), RigidTransform(p)) for p in ([0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0])]]
    )
    grid = VoxelGrid((7, 7, 5), 0.1, (-0.25, -0.25, -0.25))
    slow = RobotCellQuery(diagram, [instance], grid, method="drake")
    counts = []
    for threshold in (0.05, 0.05 + 1e-12, 0.05 - 1e-12):
        expected_touched, expected_inside = slow.cells_at([0.0], threshold=threshold)
        counts.append(int(expected_touched.sum()))
        for threads in (1, 3):
            fast = RobotCellQuery(diagram, [instance], grid, threads=threads)
            touched, inside = fast.cells_at([0.0], threshold=threshold)
            np.testing.assert_array_equal(touched, expected_touched, err_msg=f"{threshold}, {threads} threads")
            np.testing.assert_array_equal(inside, expected_inside, err_msg=f"{threshold}, {threads} threads")
    assert counts[1:] == [19, 3]  # 7 and 1 cells per ball (two face neighbours shared)


def test_a_bad_method_is_named(panda):
    diagram, instance = panda
    from drake_belief import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="method must be one of .* got 'fast'"):
        RobotCellQuery(diagram, [instance], VoxelGrid((2, 2, 2), 0.1), method="fast")
    for threads in (0, 65, 1.5, True, "2"):
        with pytest.raises(
            InvalidParameterError, match=f"threads must be an int from 1 to 64 or None, got {threads!r}"
        ):
            RobotCellQuery(diagram, [instance], VoxelGrid((2, 2, 2), 0.1), threads=threads)
    query = RobotCellQuery(diagram, [instance], VoxelGrid((2, 2, 2), 0.1))
    with pytest.raises(InvalidParameterError, match="threshold must be finite, got nan"):
        query.cells_at(PANDA_HOME_POSITIONS, threshold=float("nan"))


def test_lever_arm_steps_bound_how_far_geometry_moves(panda):
    """The configuration-dependent step bound of ``sample`` covers the travel of every OBB corner along a piece."""
    diagram, instance = panda
    query = RobotCellQuery(diagram, [instance], VoxelGrid((2, 2, 2), 0.1))
    plant = diagram.plant()
    context = plant.CreateDefaultContext()
    inspector = diagram.scene_graph().model_inspector()
    ids = [g for g in inspector.GetAllGeometryIds() if inspector.GetProximityProperties(g) is not None]

    def corners(q):
        plant.SetPositions(context, q)
        result = []
        for g in ids:
            X_WB = plant.EvalBodyPoseInWorld(context, plant.GetBodyFromFrameId(inspector.GetFrameId(g)))
            obb = inspector.GetObbInGeometryFrame(g)
            X_WO = X_WB.multiply(inspector.GetPoseInFrame(g)).multiply(obb.pose())
            for corner in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T:
                result.append(X_WO.multiply(corner * obb.half_width()))
        return np.array(result)

    rng = np.random.default_rng(5)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    ratios = []
    for _ in range(20):
        q = rng.uniform(lower, upper)
        dq = rng.normal(size=q.shape) * 0.02
        pair = np.stack([q, q + dq])
        bound = query._steps(pair, query._lever_arms(query._body_poses(pair)))[0]
        # The corners' path length along the straight piece (finely subdivided).
        path = np.array([corners(q + f * dq) for f in np.linspace(0.0, 1.0, 21)])
        travelled = np.linalg.norm(np.diff(path, axis=0), axis=2).sum(axis=0).max()
        assert travelled <= bound + 1e-12
        ratios.append(bound / (np.abs(dq) @ query.displacement_bounds))
    assert max(ratios) <= 1.0 and np.mean(ratios) < 0.9  # never looser, usually tighter than L_k
