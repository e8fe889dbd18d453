"""An object type from a body's collision geometry: :func:`ObjectTypeFromBody`.

Each collision geometry of the body becomes one part at its pose in the body
frame (so the body frame is the object frame O): ``Box`` -> :class:`BoxPart`,
``Cylinder`` -> :class:`CylinderPart`, ``Sphere`` -> :class:`SpherePart`,
``Capsule`` -> :class:`CapsulePart`, ``Mesh`` (an OBJ, from a file or from
memory) -> :class:`MeshPart` of the mesh itself (it must be closed), and
``Convex`` -> :class:`MeshPart` of its convex hull (what Drake's proximity
queries use for it). Any other shape (``Ellipsoid``, ``HalfSpace``, a ``Mesh``
that is not an OBJ) raises :class:`~drake_belief.errors.UnsupportedShapeError`
naming the shape and the geometry.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, SceneGraph, Sphere
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, RigidBody
from pydrake.systems.framework import Context

from drake_belief.errors import InvalidParameterError, InvalidTypeError, UnsupportedShapeError
from drake_belief.objects import ObjectType
from drake_belief.parts import BoxPart, CapsulePart, CylinderPart, MeshPart, ObjectPart, SpherePart, parse_obj


def _hull_part(shape: Convex, X_BG: np.ndarray, where: str) -> MeshPart:
    hull = shape.GetConvexHull()
    vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())], dtype=np.float64)
    data = list(hull.face_data())
    triangles, at = [], 0
    while at < len(data):
        count = int(data[at])
        corners = data[at + 1 : at + 1 + count]
        triangles += [(corners[0], corners[k], corners[k + 1]) for k in range(1, count - 1)]
        at += 1 + count
    # The hull's vertices are already scaled.
    return MeshPart(f"convex hull of {where}", X_BG, vertices=vertices, triangles=np.array(triangles, dtype=np.int64))


def _mesh_part(shape: Mesh, X_BG: np.ndarray, where: str) -> MeshPart:
    source = shape.source()
    if shape.extension().lower() != ".obj":
        raise UnsupportedShapeError(
            f"{where} is a Mesh of a {shape.extension()!r} file ({source.description()}); an object part "
            "needs an OBJ mesh"
        )
    scale = tuple(float(v) for v in shape.scale3())
    if source.is_path():
        return MeshPart(str(source.path()), X_BG, scale=scale)
    contents = source.in_memory().mesh_file.contents()
    text = contents.decode("utf-8", errors="replace") if isinstance(contents, bytes) else str(contents)
    name = f"in-memory mesh {source.description()} of {where}"
    vertices, triangles = parse_obj(text, name)
    return MeshPart(name, X_BG, scale=scale, vertices=vertices, triangles=triangles)


def part_from_shape(shape: object, X_BG: np.ndarray, where: str = "geometry") -> ObjectPart:
    """The object part of one Drake shape at pose ``X_BG`` (a 4x4) in the object frame.

    Raises:
        UnsupportedShapeError: a shape with no part (the message names it and ``where``).
        InvalidMeshError: a Mesh that is not closed (names the file).
    """
    if isinstance(shape, Box):
        return BoxPart((shape.width(), shape.depth(), shape.height()), X_BG)
    if isinstance(shape, Cylinder):
        return CylinderPart(shape.radius(), shape.length(), X_BG)
    if isinstance(shape, Sphere):
        return SpherePart(shape.radius(), X_BG)
    if isinstance(shape, Capsule):
        return CapsulePart(shape.radius(), shape.length(), X_BG)
    if isinstance(shape, Convex):
        return _hull_part(shape, X_BG, where)
    if isinstance(shape, Mesh):
        return _mesh_part(shape, X_BG, where)
    raise UnsupportedShapeError(
        f"{where} is a {type(shape).__name__}, which has no object part (Box, Cylinder, Sphere, Capsule, "
        "Mesh (OBJ) and Convex do)"
    )


def ObjectTypeFromBody(
    plant: MultibodyPlant,
    body: RigidBody | BodyIndex | int,
    name: str,
    scene_graph: SceneGraph | None = None,
    *,
    plant_context: Context | None = None,
) -> ObjectType:
    """An :class:`~drake_belief.ObjectType` named ``name`` from a body's collision geometries.

    The object frame is the body frame: each part sits at its geometry's pose
    in the body frame (see the module docstring for the shape of each part).

    Args:
        plant: the MultibodyPlant of the body (registered with a SceneGraph).
        body: the body, or its BodyIndex.
        name: the type's name.
        scene_graph: the SceneGraph the plant registered its geometry with
            (its model inspector is read); or give ``plant_context``.
        plant_context: the plant's context in a built diagram (the inspector
            is then ``plant.EvalSceneGraphInspector(plant_context)``).

    Raises:
        InvalidTypeError: a plant that is not a MultibodyPlant, a body that is
            neither a RigidBody nor a BodyIndex, a name that is not a str.
        InvalidParameterError: a body the plant does not have, a body with no
            collision geometry, neither ``scene_graph`` nor ``plant_context``.
        UnsupportedShapeError: a collision geometry of a shape with no part
            (names the shape and the geometry).
        InvalidMeshError: a Mesh that is not a closed OBJ (names the file).
    """
    if not isinstance(plant, MultibodyPlant):
        raise InvalidTypeError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
    if not isinstance(name, str) or not name:
        raise InvalidTypeError(f"name must be a non-empty str, got {name!r}")
    if isinstance(body, RigidBody):
        index = int(body.index())
    elif isinstance(body, BodyIndex) or (isinstance(body, (int, np.integer)) and not isinstance(body, bool)):
        index = int(body)
    else:
        raise InvalidTypeError(f"body must be a RigidBody or a BodyIndex, got {type(body).__name__} {body!r}")
    if not 0 <= index < plant.num_bodies():
        raise InvalidParameterError(f"body {body!r} is not a body of the plant ({plant.num_bodies()} bodies)")
    the_body = plant.get_body(BodyIndex(index))
    if isinstance(body, RigidBody) and (body.name(), body.model_instance()) != (
        the_body.name(),
        the_body.model_instance(),
    ):
        raise InvalidParameterError(f"body {body.name()!r} is not a body of the plant")
    if scene_graph is not None:
        if not isinstance(scene_graph, SceneGraph):
            raise InvalidTypeError(f"scene_graph must be a SceneGraph, got {type(scene_graph).__name__}")
        inspector = scene_graph.model_inspector()
    elif plant_context is not None:
        inspector = plant.EvalSceneGraphInspector(plant_context)
    else:
        raise InvalidParameterError(
            "ObjectTypeFromBody needs the plant's geometry: give scene_graph= (the SceneGraph the plant "
            "registered with) or plant_context= (the plant's context in a built diagram)"
        )
    geometry_ids = plant.GetCollisionGeometriesForBody(the_body)
    if not geometry_ids:
        raise InvalidParameterError(f"body {the_body.name()!r} has no collision geometry to make type {name!r} from")
    parts = []
    for geometry_id in geometry_ids:
        where = f"collision geometry {inspector.GetName(geometry_id)!r} of body {the_body.name()!r}"
        X_BG = np.array(inspector.GetPoseInFrame(geometry_id).GetAsMatrix4(), dtype=np.float64)
        parts.append(part_from_shape(inspector.GetShape(geometry_id), X_BG, where))
    return ObjectType(name, tuple(parts))


__all__ = ["ObjectTypeFromBody", "part_from_shape"]
