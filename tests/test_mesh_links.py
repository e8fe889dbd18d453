"""Convex and mesh collision geometry in the compiled kernel, against Drake's point queries."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from pydrake.geometry import Convex, Cylinder, Mesh
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import FixedOffsetFrame, RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.planning import RobotDiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import VoxelGrid, prism_mesh, write_obj
from drake_belief import _shape_distance as kernel
from drake_belief._convex_distance import convex_signed_distances
from drake_belief.systems import kernel_shapes
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.robot_geometry import cells_inside, points_within_distance, robot_geometry_ids


def write_cylinder_obj(path, radius, length, segments=24, offset=(0.0, 0.0, 0.0)):
    """A closed convex prism (a tessellated cylinder along z), outward triangles."""
    write_obj(path, *prism_mesh(radius, length, segments, offset))
    return str(path)


def write_l_obj(path):
    """A closed non-convex mesh: an L-shaped polygon extruded 5 cm."""
    polygon = [(0, 0), (0.2, 0), (0.2, 0.05), (0.05, 0.05), (0.05, 0.2), (0, 0.2)]
    n = len(polygon)
    lines = [f"v {x} {y} {z}" for z in (0.0, 0.05) for x, y in polygon]
    for k in range(n):
        k1 = (k + 1) % n
        lines += [f"f {k + 1} {k1 + 1} {n + k1 + 1}", f"f {k + 1} {n + k1 + 1} {n + k + 1}"]
    lines += ["f 1 3 2", "f 1 4 3", "f 1 6 5", "f 1 5 4"]
    lines += [f"f {n + 1} {n + 2} {n + 3}", f"f {n + 1} {n + 3} {n + 4}", f"f {n + 1} {n + 5} {n + 6}"]
    lines += [f"f {n + 1} {n + 4} {n + 5}"]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def arm(links):
    """Revolute links in a chain, each carrying one shape at a tilted pose."""
    builder = RobotDiagramBuilder(0.0)
    plant = builder.plant()
    instance = plant.AddModelInstance("arm")
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.1))
    parent, X_PJ = plant.world_body(), RigidTransform()
    for n, shape in enumerate(links):
        body = plant.AddRigidBody(f"link{n}", instance, inertia)
        axis = np.array([0.0, 0.0, 1.0]) if n == 0 else np.array([0.0, 1.0, 0.2]) / np.hypot(1.0, 0.2)
        frame = plant.AddFrame(FixedOffsetFrame(f"mount{n}", parent.body_frame(), X_PJ))
        plant.AddJoint(RevoluteJoint(f"joint{n}", frame, body.body_frame(), axis))
        X_BG = RigidTransform(RollPitchYaw(0.2 * n, np.pi / 2 - 0.1, 0.0), [0.13, 0.0, 0.02])
        plant.RegisterCollisionGeometry(body, X_BG, shape, f"g{n}", CoulombFriction())
        parent, X_PJ = body, RigidTransform([0.26, 0.0, 0.0])
    plant.Finalize()
    return builder.Build(), instance


@pytest.fixture(scope="module")
def obj_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    return {
        "cylinder": write_cylinder_obj(folder / "cylinder.obj", 0.05, 0.26),
        "offset": write_cylinder_obj(folder / "offset.obj", 0.04, 0.2, segments=16, offset=(0.01, -0.02, 0.03)),
        "l": write_l_obj(folder / "l.obj"),
    }


def query_object_of(diagram, q=None):
    context = diagram.CreateDefaultContext()
    if q is not None:
        diagram.plant().SetPositions(diagram.plant().GetMyMutableContextFromRoot(context), q)
    return diagram.scene_graph().get_query_output_port().Eval(diagram.scene_graph().GetMyContextFromRoot(context))


def test_polytope_distances_equal_drakes(obj_files):
    """Convex, convex Mesh, and scaled ones: the kernel's signed distance equals Drake's, in and out."""
    shapes = [
        Convex(obj_files["cylinder"]),
        Mesh(obj_files["cylinder"]),
        Convex(obj_files["offset"], 1.7),
        Mesh(obj_files["offset"], [1.2, 0.8, 1.5]),
        Convex(obj_files["l"]),  # Drake's hull of a non-convex mesh
    ]
    diagram, _ = arm(shapes)
    plant = diagram.plant()
    rng = np.random.default_rng(2)
    query_object = query_object_of(diagram, rng.uniform(-2.0, 2.0, plant.num_positions()))
    inspector = query_object.inspector()
    for geometry_id in robot_geometry_ids(plant, [plant.GetModelInstanceByName("arm")]):
        compiled, reason = kernel_shapes.kernel_shape(inspector.GetShape(geometry_id))
        assert compiled is not None, reason
        _, _, X_GS, hulls = kernel_shapes.compile_shapes([compiled])
        X_WG = query_object.GetPoseInWorld(geometry_id).GetAsMatrix34()
        X_WS = np.hstack([X_WG[:, :3] @ X_GS[0, :, :3], X_WG[:, :3] @ X_GS[0, :, 3:] + X_WG[:, 3:]])
        points = X_WG[:, 3] + rng.normal(0.0, 0.1, (400, 3))
        ours = convex_signed_distances(*hulls.arrays(), 0, X_WS, points)
        assert np.any(ours < 0.0) and np.any(ours > 0.0)
        for point, distance in zip(points, ours):
            found = [d.distance for d in query_object.ComputeSignedDistanceToPoint(point, 1.0) if d.id_G == geometry_id]
            assert len(found) == 1 and abs(found[0] - distance) <= 1e-12


def test_a_non_convex_mesh_is_not_compiled_and_is_named_once(obj_files, caplog, monkeypatch):
    monkeypatch.setattr(kernel_shapes, "_warned", set())
    compiled, reason = kernel_shapes.kernel_shape(Mesh(obj_files["l"]))
    assert compiled is None and "not convex" in reason
    diagram, instance = arm([Mesh(obj_files["l"]), Mesh(obj_files["l"]), Cylinder(0.04, 0.2)])
    grid = VoxelGrid((20, 20, 12), 0.03, (-0.3, -0.3, -0.18))
    with caplog.at_level(logging.WARNING, logger=kernel_shapes.__name__):
        fast = RobotCellQuery(diagram, [instance], grid)
    warnings = [r.getMessage() for r in caplog.records if r.name == kernel_shapes.__name__]
    assert len(warnings) == 1 and "'arm::g0'" in warnings[0] and "(Mesh)" in warnings[0] and "not convex" in warnings[0]
    slow = RobotCellQuery(diagram, [instance], grid, method="drake")
    q = np.array([0.3, -0.4, 0.8])
    for mine, reference in zip(fast.cells_at(q), slow.cells_at(q)):
        np.testing.assert_array_equal(mine, reference)


@pytest.mark.parametrize("kind", ["convex", "mesh"])
def test_motion_cells_of_polytope_links_equal_the_drake_path(obj_files, kind):
    make = Convex if kind == "convex" else Mesh
    diagram, instance = arm([make(obj_files["cylinder"]), make(obj_files["offset"], 1.3), make(obj_files["cylinder"])])
    grid = VoxelGrid((28, 28, 20), 0.03, (-0.42, -0.42, -0.3))
    fast = RobotCellQuery(diagram, [instance], grid)
    slow = RobotCellQuery(diagram, [instance], grid, method="drake")
    assert fast._slow.size == 0 and set(fast._kinds.tolist()) == {kernel.CONVEX}
    rng = np.random.default_rng(7 if kind == "convex" else 8)
    for n in range(4):
        q = rng.uniform(-np.pi, np.pi, 3)
        threshold = None if n % 2 else float(rng.uniform(0.0, 0.04))
        touched, inside = fast.cells_at(q, threshold=threshold)
        expected_touched, expected_inside = slow.cells_at(q, threshold=threshold)
        assert touched.sum() > 50 and inside.sum() > 0
        np.testing.assert_array_equal(touched, expected_touched)
        np.testing.assert_array_equal(inside, expected_inside)
    trajectory = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 1.2], [-0.3, 0.5], [0.4, -0.6]]))
    cells, reference = fast.motion_cells(trajectory), slow.motion_cells(trajectory)
    assert cells.touched.sum() > 100 and cells.inside.sum() > 10
    np.testing.assert_array_equal(cells.touched, reference.touched)
    np.testing.assert_array_equal(cells.inside, reference.inside)


def brute_force_min_distance(query_object, ids, points, threshold):
    """Drake's point signed distance at every point, least over ``ids`` (inf beyond ``threshold``)."""
    wanted = set(ids)
    values = np.full(points.shape[0], np.inf)
    for n, point in enumerate(points):
        for found in query_object.ComputeSignedDistanceToPoint(point, threshold):
            if found.id_G in wanted:
                values[n] = min(values[n], found.distance)
    return values


@pytest.mark.parametrize("kind", ["convex", "mesh", "mixed"])
def test_cells_inside_and_points_within_distance_equal_drakes(obj_files, kind):
    """Every cell centre and random points near the links, against a query per point."""
    links = {
        "convex": [Convex(obj_files["cylinder"]), Convex(obj_files["offset"], 1.3), Convex(obj_files["l"])],
        "mesh": [Mesh(obj_files["cylinder"]), Mesh(obj_files["offset"], [1.1, 1.3, 0.9]), Mesh(obj_files["cylinder"])],
        "mixed": [Mesh(obj_files["l"]), Convex(obj_files["offset"], 1.3), Cylinder(0.05, 0.26)],
    }[kind]
    diagram, instance = arm(links)
    plant = diagram.plant()
    ids = robot_geometry_ids(plant, [instance])
    grid = VoxelGrid((36, 36, 24), 0.02, (-0.36, -0.36, -0.24))
    rng = np.random.default_rng({"convex": 11, "mesh": 12, "mixed": 13}[kind])
    depth = -np.sqrt(3.0) / 2.0 * grid.resolution
    for _ in range(2):
        query_object = query_object_of(diagram, rng.uniform(-np.pi, np.pi, 3))
        mask = cells_inside(query_object, grid, ids)
        centres = grid.cell_center(np.argwhere(np.ones(grid.shape, dtype=bool)))
        expected = (brute_force_min_distance(query_object, ids, centres, 0.0) <= depth).reshape(grid.shape)
        assert mask.sum() > 20
        np.testing.assert_array_equal(mask, expected)
        centres_W = np.array([query_object.GetPoseInWorld(g).translation() for g in ids])
        points = (centres_W[:, None, :] + rng.normal(0.0, 0.08, (len(ids), 300, 3))).reshape(-1, 3)
        points[::97] = np.nan
        for distance in (0.02, 0.0, -0.01):
            within = points_within_distance(query_object, ids, points, distance)
            reference = brute_force_min_distance(query_object, ids, points, max(distance, 0.0) + 0.01) <= distance
            reference[::97] = False  # non-finite points are never within
            assert 0 < within.sum() < within.size
            np.testing.assert_array_equal(within, reference)


def test_polytope_bounds_keep_every_decision(obj_files):
    """With thresholds, the kernel's value is exact between them and on the right side of each outside them."""
    from drake_belief._convex_distance import convex_signed_distance

    for shape in (Convex(obj_files["cylinder"]), Convex(obj_files["l"]), Mesh(obj_files["offset"], [1.2, 0.8, 1.5])):
        compiled, _ = kernel_shapes.kernel_shape(shape)
        assert compiled is not None
        _, _, _, hulls = kernel_shapes.compile_shapes([compiled])
        arrays = hulls.arrays()
        assert arrays[0][0, 7] > 0.0  # an inner cylinder was found
        rng = np.random.default_rng(4)
        points = rng.normal(0.0, 0.08, (3000, 3))
        exact = convex_signed_distances(*arrays, 0, np.eye(4)[:3], points)
        for point, value in zip(points, exact):
            inner, cutoff = np.sort(rng.uniform(-0.03, 0.03, 2))
            got = convex_signed_distance(*arrays, 0, point[0], point[1], point[2], cutoff, inner)
            if inner < value <= cutoff:
                assert abs(got - value) <= 1e-15
            elif value <= inner:
                assert got <= inner and got >= value - 1e-15
            else:
                assert got > cutoff and got <= value + 1e-15
