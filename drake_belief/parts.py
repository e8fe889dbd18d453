"""The parts an object type is made of: boxes, cylinders, spheres, capsules and closed meshes.

Every part has a pose ``X_OB`` in the object frame O (a rigid 4x4 transform,
or anything with ``GetAsMatrix4()``, stored as a read-only array) and the
shape's own parameters in its frame B, with Drake's conventions: a box is
centred at B; a cylinder and a capsule have their axis along B's z and are
centred at B (a capsule's ``length`` is that of its cylinder, between the
centres of its two end balls, as Drake's ``Capsule``); a sphere is centred at
B; a mesh's vertices are in B, scaled by ``scale``.

A grid cell belongs to a part when the cell's centre lies inside it
(:mod:`drake_belief.part_cells` voxelises them): boundary included up to
1e-9 m for the primitive shapes (the rule of :mod:`drake_belief.footprints`);
for a mesh, a centre exactly on the surface (in floating point) counts as the
point moved by an infinitesimal (e, e^2, e^3) does, so an axis-aligned face
facing -x, -y or -z keeps the centres on it and one facing +x, +y or +z does
not (a centre within rounding of the surface may go either way).

A :class:`MeshPart` reads a Wavefront OBJ file (``v`` and ``f`` lines;
polygons are triangulated as fans; texture and normal indices are ignored)
and must be closed: every edge is shared by an even number of triangles (two
for a manifold), so that a ray from any point crosses the surface an odd
number of times exactly when the point is inside. Vertices at exactly the
same position are merged first (exporters split them at seams).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_belief._validation import validate_rigid_transform
from drake_belief.errors import InvalidGeometryError, InvalidMeshError


def _pose(part: str, X_OB: object) -> np.ndarray:
    pose = np.array(validate_rigid_transform(X_OB, f"{part}.X_OB", InvalidGeometryError))
    pose.setflags(write=False)
    return pose


def _positive(part: str, name: str, value: object) -> float:
    try:
        number = float(value)  # pyright: ignore[reportArgumentType]
    except (TypeError, ValueError):
        raise InvalidGeometryError(f"{part}.{name} must be a positive number, got {value!r}") from None
    if isinstance(value, bool) or not np.isfinite(number) or number <= 0:
        raise InvalidGeometryError(f"{part}.{name} must be a positive finite number, got {value!r}")
    return number


@dataclass(frozen=True)
class BoxPart:
    """One box of an object type: full edge lengths ``size`` at pose ``X_OB`` in the object frame.

    Args:
        size: three positive finite edge lengths (m).
        X_OB: a rigid 4x4 transform, or anything with ``GetAsMatrix4()`` (a
            pydrake ``RigidTransform``); stored as a read-only 4x4 array.

    Raises:
        InvalidGeometryError: a bad size, or an X_OB that is not a rigid
            transform (scaled, sheared, mirrored, not finite); names the field.
    """

    size: tuple[float, float, float]
    X_OB: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        try:
            size = np.asarray(self.size, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidGeometryError(f"BoxPart.size must be three positive numbers, got {self.size!r}") from None
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise InvalidGeometryError(f"BoxPart.size must be three positive finite numbers, got {self.size!r}")
        X_OB = _pose("BoxPart", self.X_OB)
        object.__setattr__(self, "size", tuple(float(v) for v in size))
        object.__setattr__(self, "X_OB", X_OB)


@dataclass(frozen=True)
class CylinderPart:
    """A cylinder of ``radius`` and ``length`` (m), its axis along z of its frame B at ``X_OB``, centred there.

    Raises:
        InvalidGeometryError: a radius or length that is not a positive finite
            number, an X_OB that is not a rigid transform; names the field.
    """

    radius: float
    length: float
    X_OB: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive("CylinderPart", "radius", self.radius))
        object.__setattr__(self, "length", _positive("CylinderPart", "length", self.length))
        object.__setattr__(self, "X_OB", _pose("CylinderPart", self.X_OB))


@dataclass(frozen=True)
class SpherePart:
    """A ball of ``radius`` (m) centred at the origin of its frame B at ``X_OB``.

    Raises:
        InvalidGeometryError: a radius that is not a positive finite number, an
            X_OB that is not a rigid transform; names the field.
    """

    radius: float
    X_OB: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive("SpherePart", "radius", self.radius))
        object.__setattr__(self, "X_OB", _pose("SpherePart", self.X_OB))


@dataclass(frozen=True)
class CapsulePart:
    """A capsule (Drake's ``Capsule``): the points within ``radius`` of the segment of ``length`` along B's z.

    The segment runs from ``-length / 2`` to ``length / 2`` on z of the frame
    B at ``X_OB``; the capsule's overall length is ``length + 2 radius``.

    Raises:
        InvalidGeometryError: a radius or length that is not a positive finite
            number, an X_OB that is not a rigid transform; names the field.
    """

    radius: float
    length: float
    X_OB: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive("CapsulePart", "radius", self.radius))
        object.__setattr__(self, "length", _positive("CapsulePart", "length", self.length))
        object.__setattr__(self, "X_OB", _pose("CapsulePart", self.X_OB))


def read_obj(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (V, 3) float64 and triangles (F, 3) int64 of a Wavefront OBJ file.

    Reads ``v x y z [w]`` and ``f a b c ...`` lines (``a``, ``a/t``, ``a//n``,
    ``a/t/n``; negative indices count back from the last vertex read); every
    other line is ignored. A polygon of n corners becomes n - 2 triangles (a
    fan from its first corner); triangles that repeat a vertex are dropped.

    Raises:
        InvalidMeshError: a file that cannot be read, a malformed ``v`` or
            ``f`` line, an index out of range, no triangles; names the file
            (and the line).
    """
    name = os.fspath(path)
    try:
        text = Path(name).read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        raise InvalidMeshError(f"mesh file {name!r} cannot be read: {error.strerror or error}") from None
    return parse_obj(text, name)


def write_obj(path: str | os.PathLike, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """Writes vertices (V, 3) and triangles (F, 3) (0-based) as a Wavefront OBJ file that :func:`read_obj` reads back.

    Coordinates are written with 17 significant digits, so the floats read back are the ones given.
    """
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(vertices, dtype=np.float64)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(triangles, dtype=np.int64)]
    Path(path).write_text("\n".join(lines) + "\n")


def prism_mesh(
    radius: float, length: float, sides: int = 32, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """A closed convex prism along z: a cylinder of ``radius`` and ``length`` tessellated with ``sides`` sides.

    Centred at ``offset``; vertices (2 sides, 3) (the bottom ring, then the top), triangles (4 sides - 4, 3)
    with outward normals (for :func:`write_obj`, or :class:`MeshPart` from arrays).
    """
    angles = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
    vertices = np.vstack([np.column_stack([ring, np.full(sides, z)]) for z in (-0.5 * length, 0.5 * length)])
    vertices += np.asarray(offset, dtype=np.float64)
    n = sides
    triangles = []
    for k in range(n):
        k1 = (k + 1) % n
        triangles += [(k, k1, n + k1), (k, n + k1, n + k)]
    for k in range(1, n - 1):
        triangles += [(0, k + 1, k), (n, n + k, n + k + 1)]
    return vertices, np.array(triangles, dtype=np.int64)


def parse_obj(text: str, name: str = "<OBJ text>") -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_obj` of the text of an OBJ file; ``name`` names it in messages.

    Raises:
        InvalidMeshError: as :func:`read_obj`.
    """
    vertices: list[list[float]] = []
    triangles: list[tuple[int, int, int]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if words[0] == "v":
            try:
                vertex = [float(w) for w in words[1:4]]
            except ValueError:
                vertex = []
            if len(vertex) != 3 or not all(np.isfinite(vertex)):
                raise InvalidMeshError(f"mesh file {name!r} line {number}: a vertex needs 3 finite numbers: {line!r}")
            vertices.append(vertex)
        elif words[0] == "f":
            corners = []
            for word in words[1:]:
                try:
                    index = int(word.split("/", 1)[0])
                except ValueError:
                    raise InvalidMeshError(f"mesh file {name!r} line {number}: bad face corner {word!r}") from None
                index = index - 1 if index > 0 else len(vertices) + index
                if not 0 <= index < len(vertices):
                    raise InvalidMeshError(
                        f"mesh file {name!r} line {number}: face corner {word!r} names no vertex read so far"
                    )
                corners.append(index)
            if len(corners) < 3:
                raise InvalidMeshError(f"mesh file {name!r} line {number}: a face needs at least 3 corners: {line!r}")
            for k in range(1, len(corners) - 1):
                triangle = (corners[0], corners[k], corners[k + 1])
                if len(set(triangle)) == 3:
                    triangles.append(triangle)
    if not triangles:
        raise InvalidMeshError(f"mesh file {name!r} has no faces")
    return np.array(vertices, dtype=np.float64).reshape(-1, 3), np.array(triangles, dtype=np.int64).reshape(-1, 3)


def merge_duplicate_vertices(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One vertex per distinct position (exactly equal coordinates), in order of first use, and the
    triangles renumbered, those that then repeat a vertex dropped.

    Exporters often split a vertex where faces meet (for normals or texture seams); merged, the
    faces share their edges again, so a closed surface reads as closed.
    """
    if vertices.shape[0] == 0:
        return vertices, triangles
    _, first, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    merged = rank[np.asarray(inverse).reshape(-1)][triangles]
    keep = (merged[:, 0] != merged[:, 1]) & (merged[:, 1] != merged[:, 2]) & (merged[:, 2] != merged[:, 0])
    return np.ascontiguousarray(vertices[first[order]]), np.ascontiguousarray(merged[keep])


def open_edges(triangles: np.ndarray) -> np.ndarray:
    """(E, 2) the undirected edges (vertex pairs, smaller index first) used by an odd number of triangles."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    edges = np.sort(edges, axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return unique[counts % 2 == 1]


@dataclass(frozen=True)
class MeshPart:
    """A closed triangle mesh: read from the OBJ file ``path``, scaled by ``scale``, at pose ``X_OB``.

    Args:
        path: the OBJ file (see :func:`read_obj`); with ``vertices`` and
            ``triangles`` given, only the name of the mesh in messages.
        X_OB: the pose of the mesh's frame in the object frame.
        scale: one positive number, or three (per axis of the mesh's frame).
        vertices: (V, 3) vertices in the mesh's frame instead of the file's
            (before ``scale``); triangles: (F, 3) their vertex indices.

    Attributes:
        vertices, triangles: read-only arrays (the vertices before ``scale``).

    Raises:
        InvalidMeshError: the file cannot be read or parsed, or the mesh is
            not closed (some edge is used by an odd number of triangles: an
            open mesh); names the file (and an open edge).
        InvalidGeometryError: a bad scale or X_OB, vertices that are not
            finite (V, 3) numbers, triangles that are not (F, 3) indices of them.
    """

    path: str
    X_OB: np.ndarray = field(default_factory=lambda: np.eye(4))
    scale: tuple[float, ...] | float = 1.0
    vertices: np.ndarray | None = field(default=None, repr=False, compare=False)
    triangles: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        name = os.fspath(self.path) if isinstance(self.path, (str, os.PathLike)) else None
        if not name:
            raise InvalidGeometryError(f"MeshPart.path must be a file path (str), got {self.path!r}")
        X_OB = _pose("MeshPart", self.X_OB)
        try:
            scale = np.broadcast_to(np.asarray(self.scale, dtype=np.float64).reshape(-1), (3,))
        except (TypeError, ValueError):
            raise InvalidGeometryError(f"MeshPart.scale must be 1 or 3 positive numbers, got {self.scale!r}") from None
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise InvalidGeometryError(f"MeshPart.scale must be 1 or 3 positive finite numbers, got {self.scale!r}")
        if self.vertices is None and self.triangles is None:
            vertices, triangles = read_obj(name)
        elif self.vertices is None or self.triangles is None:
            raise InvalidGeometryError(f"MeshPart {name!r}: give both vertices and triangles, or neither")
        else:
            try:
                vertices = np.array(self.vertices, dtype=np.float64)
                triangles = np.array(self.triangles)
            except (TypeError, ValueError):
                raise InvalidGeometryError(f"MeshPart {name!r}: vertices and triangles must be arrays") from None
            if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
                raise InvalidGeometryError(
                    f"MeshPart {name!r}: vertices must be finite (V, 3) numbers, got shape {vertices.shape}"
                )
            if (
                triangles.ndim != 2
                or triangles.shape[1] != 3
                or triangles.shape[0] == 0
                or not np.issubdtype(triangles.dtype, np.integer)
                or triangles.min() < 0
                or triangles.max() >= vertices.shape[0]
            ):
                raise InvalidGeometryError(
                    f"MeshPart {name!r}: triangles must be (F, 3) integer indices of its {vertices.shape[0]} "
                    f"vertices, got shape {triangles.shape}"
                )
            triangles = triangles.astype(np.int64)
        vertices, triangles = merge_duplicate_vertices(vertices, triangles)
        if triangles.shape[0] < 4:
            raise InvalidMeshError(
                f"mesh {name!r} is not closed: {triangles.shape[0]} triangles cannot enclose a volume; "
                "an object mesh must be watertight"
            )
        edges = open_edges(triangles)
        if edges.shape[0]:
            raise InvalidMeshError(
                f"mesh {name!r} is not closed: {edges.shape[0]} edges are not shared by an even number of "
                f"triangles, for example edge {edges[0].tolist()} (0-based vertex indices); an object mesh must "
                "be watertight"
            )
        vertices.setflags(write=False)
        triangles.setflags(write=False)
        object.__setattr__(self, "path", name)
        object.__setattr__(self, "X_OB", X_OB)
        object.__setattr__(self, "scale", tuple(float(v) for v in scale))
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "triangles", triangles)


ObjectPart = BoxPart | CylinderPart | SpherePart | CapsulePart | MeshPart
"""Any object part."""

PART_TYPES = (BoxPart, CylinderPart, SpherePart, CapsulePart, MeshPart)
"""The classes of object parts, for ``isinstance`` checks."""


__all__ = [
    "PART_TYPES",
    "BoxPart",
    "CapsulePart",
    "CylinderPart",
    "MeshPart",
    "ObjectPart",
    "SpherePart",
    "merge_duplicate_vertices",
    "open_edges",
    "parse_obj",
    "prism_mesh",
    "read_obj",
    "write_obj",
]
