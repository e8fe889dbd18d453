"""Object parts of every shape: validation, OBJ reading, and the compiled voxelisers against per-cell references.

The references are written for clarity, not speed: every cell of a small grid,
its centre tested against the shape in plain Python (``math``), at random
poses (any rotation, and rotations about z only, the pose samples' case).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_belief import (
    BoxPart,
    CapsulePart,
    CylinderPart,
    InvalidGeometryError,
    InvalidMeshError,
    InvalidParameterError,
    MeshPart,
    ObjectSpec,
    ObjectType,
    SpherePart,
    VoxelGrid,
    cylinder_footprint,
    read_obj,
    sphere_footprint,
    voxelise_boxes,
    voxelise_parts,
)
from drake_belief.objects import validate_object_specs
from drake_belief.poses import pose_to_matrix
from drake_belief.testing import random_rotation

GRID = VoxelGrid((18, 16, 14), 0.02, (-0.05, 0.02, 0.0))
TOL = 1e-9


def random_poses(rng, count, upright):
    """(count, 4, 4) poses with centres in and around GRID; rotations about z only when ``upright``."""
    centres = rng.uniform(GRID.origin - 0.05, GRID.upper + 0.05, (count, 3))
    if upright:
        return pose_to_matrix(np.column_stack([centres, rng.uniform(-np.pi, np.pi, count)]))
    poses = np.tile(np.eye(4), (count, 1, 1))
    for n in range(count):
        poses[n, :3, :3] = random_rotation(rng)
        poses[n, :3, 3] = centres[n]
    return poses


def random_part_pose(rng):
    X = np.eye(4)
    X[:3, :3] = random_rotation(rng)
    X[:3, 3] = rng.uniform(-0.03, 0.03, 3)
    return X


def inside_primitive(part, p):
    """Is the body-frame point p = (x, y, z) inside the part? (boundary + TOL, as the footprints)."""
    x, y, z = p
    if isinstance(part, BoxPart):
        return all(abs(c) <= s / 2 + TOL for c, s in zip(p, part.size))
    if isinstance(part, CylinderPart):
        return math.hypot(x, y) <= part.radius + TOL and abs(z) <= part.length / 2 + TOL
    if isinstance(part, SpherePart):
        return math.sqrt(x * x + y * y + z * z) <= part.radius + TOL
    if isinstance(part, CapsulePart):
        h = part.length / 2
        nearest = min(max(z, -h), h)
        return math.sqrt(x * x + y * y + (z - nearest) ** 2) <= part.radius + TOL
    raise AssertionError(part)


def reference_cells(grid, inside, X_WB):
    """Flat indices of every cell whose centre, in the body frame of X_WB, passes ``inside``."""
    cells = []
    R, t = X_WB[:3, :3], X_WB[:3, 3]
    for flat in range(grid.num_cells):
        i, j, k = np.unravel_index(flat, grid.shape)
        c = [grid.origin[a] + (index + 0.5) * grid.resolution for a, index in enumerate((i, j, k))]
        d = [c[a] - t[a] for a in range(3)]
        body = [sum(R[a, b] * d[a] for a in range(3)) for b in range(3)]
        if inside(body):
            cells.append(flat)
    return np.array(cells, dtype=np.int64)


def cells_at(grid, parts, X_WOs):
    indices, offsets = voxelise_parts(grid, parts, X_WOs)
    assert offsets.shape == (X_WOs.shape[0] + 1,) and offsets[-1] == indices.size
    return [indices[offsets[n] : offsets[n + 1]] for n in range(X_WOs.shape[0])]


PRIMITIVES = [
    CylinderPart(0.05, 0.12),
    CylinderPart(0.021, 0.2),
    SpherePart(0.06),
    SpherePart(0.013),
    CapsulePart(0.03, 0.1),
    CapsulePart(0.05, 0.01),
]


@pytest.mark.parametrize("upright", [True, False])
@pytest.mark.parametrize("part", PRIMITIVES, ids=lambda p: f"{type(p).__name__}")
def test_round_parts_match_the_per_cell_reference(part, upright):
    rng = np.random.default_rng(11 + upright)
    X_WOs = random_poses(rng, 4, upright)
    for n, found in enumerate(cells_at(GRID, [part], X_WOs)):
        expected = reference_cells(GRID, lambda p: inside_primitive(part, p), X_WOs[n] @ part.X_OB)
        np.testing.assert_array_equal(found, expected, err_msg=f"pose {n}")


def test_parts_at_poses_in_the_object_frame_match_the_reference():
    rng = np.random.default_rng(5)
    X_WOs = random_poses(rng, 3, upright=True)
    for part in (
        CylinderPart(0.04, 0.1, random_part_pose(rng)),
        CapsulePart(0.02, 0.08, random_part_pose(rng)),
        SpherePart(0.03, random_part_pose(rng)),
    ):
        for n, found in enumerate(cells_at(GRID, [part], X_WOs)):
            expected = reference_cells(GRID, lambda p, part=part: inside_primitive(part, p), X_WOs[n] @ part.X_OB)
            np.testing.assert_array_equal(found, expected)


def test_cylinder_and_sphere_cells_are_those_of_the_footprints():
    rng = np.random.default_rng(2)
    X_WOs = random_poses(rng, 10, upright=False)
    for n, found in enumerate(cells_at(GRID, [CylinderPart(0.04, 0.09)], X_WOs)):
        np.testing.assert_array_equal(found, cylinder_footprint(GRID, 0.04, 0.09, X_WOs[n]))
    for n, found in enumerate(cells_at(GRID, [SpherePart(0.05)], X_WOs)):
        np.testing.assert_array_equal(found, sphere_footprint(GRID, 0.05, X_WOs[n][:3, 3]))


def test_a_mixed_type_is_the_union_of_its_parts_and_voxelise_boxes_takes_it():
    rng = np.random.default_rng(8)
    parts = (CylinderPart(0.04, 0.1), BoxPart((0.02, 0.06, 0.05), pose_to_matrix([0.05, 0.0, 0.0, 0.0])))
    parts += (CapsulePart(0.01, 0.05, random_part_pose(rng)), SpherePart(0.02, pose_to_matrix([0, 0, 0.06, 0])))
    X_WOs = random_poses(rng, 5, upright=True)
    union = cells_at(GRID, parts, X_WOs)
    each = [cells_at(GRID, [part], X_WOs) for part in parts]
    for n in range(X_WOs.shape[0]):
        np.testing.assert_array_equal(union[n], np.unique(np.concatenate([cells[n] for cells in each])))
    indices, offsets = voxelise_boxes(GRID, parts, X_WOs)
    np.testing.assert_array_equal(indices, np.concatenate(union))


# ---- meshes ---------------------------------------------------------------------------------------------


def box_mesh(size, divisions=2):
    """A closed box of full edge lengths ``size`` centred at 0, each face split into divisions^2 quads."""
    vertices, faces, index = [], [], {}

    def vertex(p):
        key = tuple(np.round(p, 12))
        if key not in index:
            index[key] = len(vertices)
            vertices.append(p)
        return index[key]

    half = np.asarray(size) / 2
    steps = np.linspace(-1.0, 1.0, divisions + 1)
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            for a in range(divisions):
                for b in range(divisions):
                    corners = []
                    for da, db in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis], p[u], p[v] = sign, steps[a + da], steps[b + db]
                        corners.append(vertex(p * half))
                    faces.append(corners if sign > 0 else corners[::-1])
    return np.array(vertices), faces


OCTAHEDRON_VERTICES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
OCTAHEDRON_FACES = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]


def write_obj(path, vertices, faces, one_based=True):
    lines = ["# test mesh", "o thing"] + [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in vertices]
    lines += ["vn 0 0 1"]
    for face in faces:
        lines.append("f " + " ".join(f"{i + 1}//1" if one_based else str(i - len(vertices)) for i in face))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_read_obj_triangulates_polygons_and_reads_negative_and_slashed_indices(tmp_path):
    vertices, faces = box_mesh((1.0, 2.0, 3.0), divisions=1)
    v1, t1 = read_obj(write_obj(tmp_path / "a.obj", vertices, faces))
    v2, t2 = read_obj(write_obj(tmp_path / "b.obj", vertices, faces, one_based=False))
    np.testing.assert_array_equal(v1, vertices)
    assert t1.shape == (12, 3)
    np.testing.assert_array_equal(t1, t2)
    assert set(np.unique(t1)) == set(range(8))


def test_mesh_box_at_random_poses_matches_the_analytic_box(tmp_path):
    rng = np.random.default_rng(4)
    size = (0.071, 0.113, 0.052)
    vertices, faces = box_mesh(size, divisions=3)
    mesh = MeshPart(str(write_obj(tmp_path / "box.obj", vertices, faces)))
    box = BoxPart(size)
    for upright in (True, False):
        X_WOs = random_poses(rng, 4, upright)
        for n, found in enumerate(cells_at(GRID, [mesh], X_WOs)):
            expected = reference_cells(GRID, lambda p: inside_primitive(box, p), X_WOs[n])
            np.testing.assert_array_equal(found, expected, err_msg=f"pose {n}, upright {upright}")


def test_split_vertices_are_merged_so_a_closed_surface_reads_as_closed(tmp_path):
    """Each face with its own four corners (as exporters write meshes with per-face normals): 24 vertices
    merged into 8, and the cells those of the shared-vertex box."""
    size = (0.071, 0.113, 0.052)
    vertices, faces = box_mesh(size, divisions=1)
    split = np.array([vertices[i] for face in faces for i in face])
    split_faces = [[4 * f + k for k in range(4)] for f in range(len(faces))]
    mesh = MeshPart(write_obj(tmp_path / "split.obj", split, split_faces))
    assert mesh.vertices.shape == (8, 3) and mesh.triangles.shape == (12, 3)
    X_WOs = random_poses(np.random.default_rng(1), 3, upright=True)
    np.testing.assert_array_equal(
        voxelise_parts(GRID, [mesh], X_WOs)[0], voxelise_parts(GRID, [BoxPart(size)], X_WOs)[0]
    )


def test_mesh_octahedron_with_scale_and_pose_matches_the_analytic_octahedron(tmp_path):
    rng = np.random.default_rng(6)
    path = write_obj(tmp_path / "octahedron.obj", OCTAHEDRON_VERTICES, OCTAHEDRON_FACES)
    scale = (0.07, 0.05, 0.09)
    X_OB = random_part_pose(rng)
    mesh = MeshPart(path, X_OB, scale=scale)
    X_WOs = random_poses(rng, 4, upright=False)
    for n, found in enumerate(cells_at(GRID, [mesh], X_WOs)):
        expected = reference_cells(GRID, lambda p: sum(abs(c) / s for c, s in zip(p, scale)) <= 1.0, X_WOs[n] @ X_OB)
        np.testing.assert_array_equal(found, expected)


def torus_mesh(major, minor, around=10, tube=6):
    vertices = []
    for a in range(around):
        for b in range(tube):
            u, v = 2 * np.pi * a / around, 2 * np.pi * b / tube
            vertices.append(
                [(major + minor * np.cos(v)) * np.cos(u), (major + minor * np.cos(v)) * np.sin(u), minor * np.sin(v)]
            )
    faces = []
    for a in range(around):
        for b in range(tube):
            p, q = a * tube + b, ((a + 1) % around) * tube + b
            p2, q2 = a * tube + (b + 1) % tube, ((a + 1) % around) * tube + (b + 1) % tube
            faces += [[p, q, q2], [p, q2, p2]]
    return np.array(vertices), np.array(faces)


def winding_number(point, corners):
    """The generalised winding number of a closed triangle mesh about ``point`` (van Oosterom-Strackee):
    the solid angles of its (F, 3, 3) triangles ``corners`` seen from the point, over 4 pi."""
    a, b, c = (corners - point).transpose(1, 0, 2)
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    denominator = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb
    return float(np.sum(2.0 * np.arctan2(numerator, denominator)) / (4.0 * math.pi))


def test_a_non_convex_mesh_matches_the_winding_number_reference():
    vertices, triangles = torus_mesh(0.07, 0.03)
    mesh = MeshPart("torus", vertices=vertices, triangles=triangles)
    rng = np.random.default_rng(9)
    X_WOs = random_poses(rng, 2, upright=False)
    X_WOs[:, :3, 3] = GRID.origin + 0.5 * (GRID.upper - GRID.origin) + rng.uniform(-0.02, 0.02, (2, 3))
    for n, found in enumerate(cells_at(GRID, [mesh], X_WOs)):
        world = vertices @ X_WOs[n][:3, :3].T + X_WOs[n][:3, 3]
        corners = world[triangles]
        centres = GRID.cell_center(np.stack(np.unravel_index(np.arange(GRID.num_cells), GRID.shape), axis=1))
        low, high = world.min(axis=0), world.max(axis=0)
        expected = [
            flat
            for flat, c in enumerate(centres)
            if np.all(c >= low) and np.all(c <= high) and winding_number(c, corners) > 0.5
        ]
        assert len(expected) > 100
        np.testing.assert_array_equal(found, expected)


def test_centres_on_a_mesh_face_count_on_the_low_faces_only():
    """A box mesh whose faces lie exactly on cell centres (dyadic numbers: no rounding): n + 1 centres on
    an axis of n cells; the -x, -y, -z faces keep theirs and the +x, +y, +z faces do not, so it covers
    n cells per axis, whatever the triangles' orientation,"""
    grid = VoxelGrid((12, 12, 12), 0.25, (0.0, 0.0, 0.0))
    vertices, faces = box_mesh((1.0, 0.75, 0.5), divisions=2)
    triangles = np.array([[f[0], f[k], f[k + 1]] for f in faces for k in (1, 2)])
    flipped = triangles.copy()
    flipped[::3] = flipped[::3, ::-1]  # orientation does not matter for parity
    X_WO = np.eye(4)
    X_WO[:3, 3] = grid.cell_center([[6, 6, 6]])[0]
    for tris in (triangles, flipped):
        (found,) = cells_at(grid, [MeshPart("box", vertices=vertices, triangles=tris)], X_WO[None])
        ijk = np.stack(np.unravel_index(found, grid.shape), axis=1)
        assert found.size == 4 * 3 * 2
        np.testing.assert_array_equal(ijk.min(axis=0), [4, 5, 5])
        np.testing.assert_array_equal(ijk.max(axis=0), [7, 7, 6])


# ---- validation -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: CylinderPart(0.0, 1.0), "CylinderPart.radius must be a positive finite number, got 0.0"),
        (lambda: CylinderPart(1.0, float("nan")), "CylinderPart.length"),
        (lambda: CylinderPart("a", 1.0), "CylinderPart.radius must be a positive number, got 'a'"),
        (lambda: SpherePart(-1.0), "SpherePart.radius"),
        (lambda: SpherePart(True), "SpherePart.radius"),
        (lambda: CapsulePart(1.0, -2.0), "CapsulePart.length"),
        (lambda: CapsulePart(1.0, 1.0, np.diag([2.0, 1, 1, 1])), "CapsulePart.X_OB"),
        (lambda: CylinderPart(1.0, 1.0, np.eye(3)), "CylinderPart.X_OB"),
        (lambda: MeshPart("m", scale=0.0, vertices=OCTAHEDRON_VERTICES, triangles=OCTAHEDRON_FACES), "scale"),
        (lambda: MeshPart("m", vertices=OCTAHEDRON_VERTICES), "give both vertices and triangles"),
        (lambda: MeshPart("m", vertices=OCTAHEDRON_VERTICES, triangles=[[0, 1, 9]] * 4), "triangles must be"),
        (lambda: MeshPart(3), "MeshPart.path must be a file path"),
    ],
)
def test_bad_parts_raise_named_errors(make, match):
    with pytest.raises(InvalidGeometryError, match=match):
        make()


def test_an_open_or_unreadable_mesh_is_refused_naming_the_file(tmp_path):
    vertices, faces = box_mesh((1.0, 1.0, 1.0), divisions=1)
    path = write_obj(tmp_path / "open_box.obj", vertices, faces[:-1])
    with pytest.raises(InvalidMeshError, match=r"open_box\.obj.* is not closed: 4 edges"):
        MeshPart(str(path))
    with pytest.raises(InvalidMeshError, match=r"missing\.obj.* cannot be read"):
        MeshPart(str(tmp_path / "missing.obj"))
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    with pytest.raises(InvalidMeshError, match=r"bad\.obj.* line 4: face corner '7'"):
        MeshPart(str(bad))
    (tmp_path / "empty.obj").write_text("v 0 0 0\n")
    with pytest.raises(InvalidMeshError, match="has no faces"):
        MeshPart(str(tmp_path / "empty.obj"))


def test_mesh_part_arrays_are_read_only_and_types_mix_parts():
    mesh = MeshPart("octahedron", vertices=OCTAHEDRON_VERTICES * 0.05, triangles=OCTAHEDRON_FACES)
    assert not mesh.vertices.flags.writeable and not mesh.triangles.flags.writeable
    mixed = ObjectType("mixed", (BoxPart((0.1, 0.1, 0.1)), CylinderPart(0.02, 0.1), mesh, SpherePart(0.01)))
    (spec,) = validate_object_specs([ObjectSpec("thing", (mixed,), (1.0,))])
    assert spec.types[0] is mixed
    with pytest.raises(InvalidParameterError, match="must be BoxPart, CylinderPart, SpherePart, CapsulePart"):
        validate_object_specs([ObjectSpec("thing", (ObjectType("bad", ("box",)),), (1.0,))])
    with pytest.raises(InvalidParameterError, match="must be a tuple of parts, got CylinderPart"):
        validate_object_specs([ObjectSpec("thing", (ObjectType("bad", CylinderPart(1, 1)),), (1.0,))])  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="has no parts"):
        validate_object_specs([ObjectSpec("thing", (ObjectType("none", ()),), (1.0,))])


def test_prism_mesh_is_a_closed_convex_mesh_that_round_trips_through_obj(tmp_path):
    """prism_mesh + write_obj: read_obj gives the same arrays back, and the mesh is closed (a MeshPart takes it)."""
    from drake_belief.parts import open_edges, prism_mesh, read_obj, write_obj

    vertices, triangles = prism_mesh(0.04, 0.2, 16, offset=(0.01, -0.02, 0.03))
    assert vertices.shape == (32, 3) and triangles.shape == (60, 3)
    np.testing.assert_allclose(vertices[:, 2], np.repeat([-0.07, 0.13], 16), atol=1e-15)
    np.testing.assert_allclose(np.hypot(vertices[:, 0] - 0.01, vertices[:, 1] + 0.02), 0.04, rtol=1e-12)
    write_obj(tmp_path / "prism.obj", vertices, triangles)
    read_vertices, read_triangles = read_obj(tmp_path / "prism.obj")
    np.testing.assert_array_equal(read_vertices, vertices)
    np.testing.assert_array_equal(read_triangles, triangles)
    assert len(open_edges(triangles)) == 0
