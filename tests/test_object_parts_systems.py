"""Object parts in the Drake systems: ObjectTypeFromBody, and the visualiser drawing every part shape."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Meshcat, MeshcatParams, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from drake_belief import VoxelGrid, voxelise_parts
from drake_belief.errors import InvalidMeshError, InvalidParameterError, UnsupportedShapeError
from drake_belief.systems import (
    BoxPart,
    CapsulePart,
    CylinderPart,
    MeshcatBeliefVisualizer,
    MeshPart,
    ObjectSpec,
    ObjectType,
    ObjectTypeFromBody,
    SpherePart,
    VisualizerOptions,
)
from drake_belief.systems.messages import ObjectPosteriorMessage

CUBE_OBJ = """v -1 -1 -1
v 1 -1 -1
v 1 1 -1
v -1 1 -1
v -1 -1 1
v 1 -1 1
v 1 1 1
v -1 1 1
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
"""


def pose(rpy, xyz):
    return RigidTransform(RollPitchYaw(rpy), xyz)


SHAPES = [
    (Box(0.05, 0.03, 0.02), pose([0.1, 0.2, 0.3], [0.01, 0.0, 0.0])),
    (Cylinder(0.02, 0.06), pose([0.5, 0.0, 0.0], [0.0, 0.03, 0.01])),
    (Sphere(0.015), pose([0.0, 0.0, 0.0], [-0.03, 0.0, 0.02])),
    (Capsule(0.01, 0.04), pose([0.0, 1.2, 0.3], [0.0, -0.03, 0.0])),
]


def build(shapes):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("thing", SpatialInertia.SolidBoxWithMass(0.1, 0.05, 0.05, 0.05))
    for k, (shape, X_BG) in enumerate(shapes):
        plant.RegisterCollisionGeometry(body, X_BG, shape, f"g{k}", CoulombFriction(0.5, 0.5))
    plant.Finalize()
    diagram = builder.Build()
    return plant, scene_graph, body, diagram


def test_each_primitive_becomes_its_part_at_its_pose_in_the_body_frame():
    plant, scene_graph, body, _ = build(SHAPES)
    object_type = ObjectTypeFromBody(plant, body, "thing", scene_graph)
    assert object_type.name == "thing"
    assert [type(p) for p in object_type.parts] == [BoxPart, CylinderPart, SpherePart, CapsulePart]
    box, cylinder, sphere, capsule = object_type.parts
    assert box.size == (0.05, 0.03, 0.02)
    assert (cylinder.radius, cylinder.length) == (0.02, 0.06)
    assert sphere.radius == 0.015 and (capsule.radius, capsule.length) == (0.01, 0.04)
    for part, (_, X_BG) in zip(object_type.parts, SHAPES):
        np.testing.assert_allclose(part.X_OB, X_BG.GetAsMatrix4(), atol=1e-15)


def test_the_type_covers_the_cells_drake_finds_inside_the_body():
    """The type's cells at a body pose are the cell centres at which Drake's signed distance to the body's
    geometries is negative (ComputeSignedDistanceToPoint)."""
    plant, scene_graph, body, diagram = build(SHAPES)
    object_type = ObjectTypeFromBody(plant, body, "thing", scene_graph)
    context = diagram.CreateDefaultContext()
    X_WB = pose([0.3, -0.2, 0.9], [0.101, 0.097, 0.103])
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(context), body, X_WB)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    grid = VoxelGrid((20, 20, 20), 0.01, (0.0, 0.0, 0.0))
    centres = grid.cell_center(np.stack(np.unravel_index(np.arange(grid.num_cells), grid.shape), axis=1))
    inside = []
    for flat, centre in enumerate(centres):
        if query.ComputeSignedDistanceToPoint(centre, 0.0):
            inside.append(flat)
    indices, _ = voxelise_parts(grid, object_type.parts, X_WB.GetAsMatrix4()[None])
    assert len(inside) > 50
    np.testing.assert_array_equal(indices, inside)


def test_meshes_from_a_file_and_convex_hulls(tmp_path):
    path = tmp_path / "cube.obj"
    path.write_text(CUBE_OBJ)
    shapes = [(Mesh(str(path), 0.02), RigidTransform([0.0, 0.0, 0.05])), (Convex(str(path), 0.01), RigidTransform())]
    plant, scene_graph, body, _ = build(shapes)
    mesh, hull = ObjectTypeFromBody(plant, body, "cubes", scene_graph).parts
    assert isinstance(mesh, MeshPart) and mesh.path == str(path) and mesh.scale == (0.02, 0.02, 0.02)
    np.testing.assert_allclose(mesh.X_OB[:3, 3], [0.0, 0.0, 0.05])
    assert isinstance(hull, MeshPart) and "convex hull of collision geometry 'g1'" in hull.path
    np.testing.assert_allclose(np.abs(hull.vertices).max(axis=0), [0.01] * 3)
    grid = VoxelGrid((10, 10, 10), 0.004, (-0.021, -0.021, -0.021))  # no centre on a face
    cells, _ = voxelise_parts(grid, [hull], np.eye(4)[None])
    assert cells.size == 5**3  # the cube of edge 0.02 m: 5 cells of 0.004 m per axis


def test_an_in_memory_obj_mesh_is_read_from_memory():
    from pydrake.common import MemoryFile
    from pydrake.geometry import InMemoryMesh

    shape = Mesh(InMemoryMesh(mesh_file=MemoryFile(CUBE_OBJ, ".obj", "cube")), 0.01)
    plant, scene_graph, body, _ = build([(shape, RigidTransform())])
    (mesh,) = ObjectTypeFromBody(plant, body, "cube", scene_graph).parts
    assert isinstance(mesh, MeshPart) and "in-memory mesh cube" in mesh.path
    assert mesh.scale == (0.01, 0.01, 0.01) and mesh.triangles.shape == (12, 3)


def test_unsupported_and_open_shapes_are_named(tmp_path):
    plant, scene_graph, body, _ = build([(Ellipsoid(0.01, 0.02, 0.03), RigidTransform())])
    with pytest.raises(UnsupportedShapeError, match="collision geometry 'g0' of body 'thing' is a Ellipsoid"):
        ObjectTypeFromBody(plant, body, "egg", scene_graph)
    open_path = tmp_path / "open.obj"
    open_path.write_text("\n".join(CUBE_OBJ.splitlines()[:-1]) + "\n")
    plant, scene_graph, body, _ = build([(Mesh(str(open_path)), RigidTransform())])
    with pytest.raises(InvalidMeshError, match=r"open\.obj.* is not closed"):
        ObjectTypeFromBody(plant, body, "open", scene_graph)
    with pytest.raises(InvalidParameterError, match="give scene_graph="):
        ObjectTypeFromBody(plant, body, "open")
    with pytest.raises(InvalidParameterError, match="is not a body of the plant"):
        ObjectTypeFromBody(plant, 99, "open", scene_graph)
    plant, scene_graph, _, _ = build([])
    with pytest.raises(InvalidParameterError, match="has no collision geometry"):
        ObjectTypeFromBody(plant, plant.world_body(), "nothing", scene_graph)


def test_the_plant_context_gives_the_inspector_too():
    plant, _, body, diagram = build(SHAPES[:2])
    context = diagram.CreateDefaultContext()
    object_type = ObjectTypeFromBody(plant, body.index(), "two", plant_context=plant.GetMyContextFromRoot(context))
    assert [type(p) for p in object_type.parts] == [BoxPart, CylinderPart]


def test_the_visualiser_draws_every_part_shape():
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    octahedron = MeshPart(
        "octahedron",
        vertices=0.02 * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float),
        triangles=[[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]],
    )
    mug = ObjectType("mug", (CylinderPart(0.04, 0.1), CapsulePart(0.008, 0.05, RigidTransform([0.05, 0, 0]))))
    other = ObjectType("other", (SpherePart(0.03), octahedron, BoxPart((0.01, 0.01, 0.3))))
    spec = ObjectSpec("cup", (mug, other), (0.5, 0.5))
    dut = MeshcatBeliefVisualizer(meshcat, [spec], options=VisualizerOptions(prefix="parts"))
    context = dut.CreateDefaultContext()
    poses = np.array([[0.1, 0.0, 0.05, 0.0], [0.1, 0.0, 0.05, 0.0]])
    message = ObjectPosteriorMessage(
        names=("cup",),
        type_probabilities=[np.array([0.6, 0.4])],
        sample_poses=[poses],
        sample_types=[np.array([0, 1])],
        sample_weights=[np.array([0.6, 0.4])],
        mean_poses=[poses[0]],
    )
    dut.GetInputPort("object_posterior").FixValue(context, AbstractValue.Make(message))
    dut.ForcedPublish(context)
    drawing = dut.CalcDrawing(context)
    assert [part[3][0] for part in drawing.parts] == ["cylinder", "capsule", "sphere", "mesh", "box"]
    assert drawing.boxes is drawing.parts
    for type_path, k in (("mug", 0), ("mug", 1), ("other", 0), ("other", 1), ("other", 2)):
        assert meshcat.HasPath(f"/parts/current/objects/cup/{type_path}/part{k}")
    # The labels sit above the tallest part: the 0.3 m box on the object at z = 0.05.
    label_heights = [label[3][2, 3] for label in drawing.labels]
    assert min(label_heights) > 0.05 + 0.15


@pytest.mark.parametrize("dense", [False, True], ids=["sampled", "dense"])
def test_belief_fusion_settles_a_mug_or_a_bottle_from_free_space(dense):
    """BeliefFusion, sampled and with dense_objects, on the core test's mug-or-bottle cases."""
    from test_object_parts_fusion import BOTTLE, COVARIANCE, GRID, MEAN, MUG, free_space

    from drake_belief.systems import BeliefFusion, DensePoseOptions
    from drake_belief.systems.messages import ObjectBeliefMessage, OccupancyMessage

    spec = ObjectSpec("cup", (MUG, BOTTLE), (0.5, 0.5), initial_pose=tuple(MEAN), initial_covariance=COVARIANCE)
    options = {"dense_objects": {"cup": DensePoseOptions(yaw_bins=8)}} if dense else {"num_samples": 200}
    dut = BeliefFusion([spec], GRID, **options)
    belief = ObjectBeliefMessage(
        (spec,), [np.array([0.5, 0.5])], [np.tile(MEAN, (2, 1))], [np.tile(COVARIANCE, (2, 1, 1))], np.ones(1, int)
    )
    for truth, expected in (("mug", 0), ("bottle", 1)):
        context = dut.CreateDefaultContext()
        dut.get_object_belief_input_port().FixValue(context, belief)
        occupancy = OccupancyMessage(free_space(truth), np.zeros(GRID.shape, dtype=bool))
        dut.get_occupancy_input_port().FixValue(context, occupancy)
        probabilities = dut.get_object_posterior_output_port().Eval(context).type_probabilities[0]
        assert probabilities[expected] > 0.99, (truth, probabilities)
