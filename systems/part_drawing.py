"""How the visualiser draws an object part: a description of its shape, and the Meshcat call that draws it.

Boxes, cylinders, spheres and capsules are Drake shapes (``Meshcat.SetObject``);
a mesh part is sent as its own triangles (``Meshcat.SetTriangleMesh``), so a
:class:`~drake_belief.MeshPart` made from arrays, with no file behind it, draws too.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Capsule, Cylinder, Meshcat, Rgba, Sphere

from drake_belief.errors import InvalidTypeError
from drake_belief.part_cells import mesh_vertices
from drake_belief.parts import PART_TYPES, BoxPart, CapsulePart, CylinderPart, MeshPart, ObjectPart, SpherePart


def part_shape(part: ObjectPart) -> tuple:
    """The drawing's description of a part's shape (see :class:`BeliefDrawing`)."""
    if isinstance(part, BoxPart):
        return ("box", *(float(v) for v in part.size))
    if isinstance(part, CylinderPart):
        return ("cylinder", part.radius, part.length)
    if isinstance(part, SpherePart):
        return ("sphere", part.radius)
    if isinstance(part, CapsulePart):
        return ("capsule", part.radius, part.length)
    if isinstance(part, MeshPart):
        return ("mesh", part.path, mesh_vertices(part), np.asarray(part.triangles))
    raise InvalidTypeError(
        f"an object part must be one of {', '.join(t.__name__ for t in PART_TYPES)}, got {type(part).__name__}"
    )


def draw_part(meshcat: Meshcat, path: str, shape: tuple, rgba: Rgba) -> None:
    """Draws a :func:`part_shape` description at ``path``: a Drake shape, or a mesh's own triangles."""
    kind = shape[0]
    if kind == "mesh":
        # The part's own triangles (a MeshPart made from arrays has no file to load).
        vertices = np.asfortranarray(np.asarray(shape[2], dtype=np.float64).T)
        faces = np.asfortranarray(np.asarray(shape[3], dtype=np.int32).T)
        meshcat.SetTriangleMesh(path, vertices, faces, rgba)  # pyright: ignore[reportArgumentType]
        return
    if kind == "box":
        drawn = Box(*shape[1:])
    elif kind == "cylinder":
        drawn = Cylinder(*shape[1:])
    elif kind == "sphere":
        drawn = Sphere(shape[1])
    else:
        drawn = Capsule(*shape[1:])
    meshcat.SetObject(path, drawn, rgba)


__all__ = ["draw_part", "part_shape"]
