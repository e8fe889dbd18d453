"""What the belief looks like in Meshcat: the palette, cell categories, the voxel mesh, free space, the camera.

The drawing pieces that :class:`~drake_belief.systems.MeshcatBeliefVisualizer`
and :class:`~drake_belief.systems.BeliefReplayRecorder` share (both draw with
:class:`~drake_belief.systems.VisualizerOptions`):

- the palette (``FREE_COLOR``, ``OCCUPIED_COLOR``, ``ROBOT_COLOR``,
  :func:`type_color`, :func:`category_colors`) and each cell's category
  (:func:`cell_categories`);
- the coloured voxel mesh (:func:`voxel_surface_mesh`: only faces between
  cells of different colours);
- observed free space drawn so that it hides nothing
  (``VisualizerOptions.free_style``): a translucent surface
  (:func:`free_surface_mesh`), an outline (:func:`region_outline_segments`)
  or solid cells;
- a camera that frames the grid from outside (:func:`framing_camera_pose`,
  :func:`frame_grid`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import Meshcat, Rgba

from drake_belief.errors import InvalidParameterError
from drake_belief.systems.messages import OccupancyPosteriorMessage
from drake_belief.systems.options import FREE_STYLES

# Cell categories of the voxel mesh (0 is "not drawn").
HIDDEN = 0
OBSERVED_FREE = 1
OBSERVED_OCCUPIED = 2
ROBOT = 3
FIRST_TYPE = 4  # object type t of any object has category FIRST_TYPE + t


# The belief's palette (RGB in [0, 1]), the one home of these colours: the live drawing, the HTML replay and
# the examples' top-down pictures all take them from here.
FREE_COLOR = (1.0, 0.85, 0.1)  # yellow: observed free (or swept)
OCCUPIED_COLOR = (0.05, 0.05, 0.05)  # black: observed occupied
ROBOT_COLOR = (0.85, 0.1, 0.1)  # red: inside the robot
TYPE_COLORS = (  # object type t of any object: TYPE_COLORS[t % 6]
    (0.1, 0.3, 0.95),  # blue
    (0.1, 0.7, 0.2),  # green
    (0.6, 0.2, 0.8),  # purple
    (1.0, 0.5, 0.0),  # orange
    (0.0, 0.75, 0.8),  # cyan
    (0.9, 0.3, 0.6),  # pink
)


def type_color(type_index: int) -> tuple[float, float, float]:
    """Colour of an object's type ``type_index`` (the same for voxels, boxes and labels)."""
    return TYPE_COLORS[int(type_index) % len(TYPE_COLORS)]


def category_colors(num_types: int) -> np.ndarray:
    """The palette indexed by cell category, as :func:`voxel_surface_mesh` takes it.

    Returns:
        (FIRST_TYPE + max(num_types, 1), 3) float64 RGB: HIDDEN (black, never
        drawn), OBSERVED_FREE, OBSERVED_OCCUPIED, ROBOT, then one colour per
        object type (:func:`type_color`).
    """
    colors = [(0.0, 0.0, 0.0), FREE_COLOR, OCCUPIED_COLOR, ROBOT_COLOR]
    colors += [type_color(t) for t in range(max(int(num_types), 1))]
    return np.array(colors, dtype=np.float64)


def cell_categories(
    posterior: OccupancyPosteriorMessage,
    *,
    object_threshold: float = 0.5,
    occupied_threshold: float = 0.5,
    draw_free: bool = True,
) -> np.ndarray:
    """Category of every cell (int16 array of the grid's shape), by priority.

    Robot cells are ROBOT; else a cell with P(m_j = object i) >= object_threshold
    for some object gets FIRST_TYPE + t, t the object's type most likely to cover
    it; else an observed cell with the grid's own p_j >= occupied_threshold is
    OBSERVED_OCCUPIED, and an observed cell below it OBSERVED_FREE (when
    ``draw_free``); every other cell (unobserved) is HIDDEN. A cell swept by the
    robot (``posterior.swept``) counts as observed free.
    """
    shape = np.shape(posterior.occupied)
    categories = np.zeros(shape, dtype=np.int16)
    observed = np.asarray(posterior.observed, dtype=bool)
    grid_probabilities = np.asarray(posterior.grid_probabilities)
    # Swept cells are not "observed" by a sensor but count as seen free (the message's ``swept``).
    swept = np.asarray(posterior.swept, dtype=bool)
    observed = observed | swept
    grid_probabilities = np.where(swept, 0.0, grid_probabilities)
    if draw_free:
        categories[observed & (grid_probabilities < occupied_threshold)] = OBSERVED_FREE
    categories[observed & (grid_probabilities >= occupied_threshold)] = OBSERVED_OCCUPIED
    object_cells = np.asarray(posterior.object_cells)
    if object_cells.size:
        best_object = np.argmax(object_cells, axis=0)
        best_value = np.take_along_axis(object_cells, best_object[None], axis=0)[0]
        for i, type_cells in enumerate(posterior.object_type_cells):
            type_cells = np.asarray(type_cells)
            if type_cells.shape[0] == 0:
                continue
            mask = (best_object == i) & (best_value >= object_threshold)
            if np.any(mask):
                categories[mask] = FIRST_TYPE + np.argmax(type_cells, axis=0)[mask]
    categories[np.asarray(posterior.robot_cells, dtype=bool)] = ROBOT
    return categories


# Per axis a: the two tangent unit vectors (u, v) with u x v = +e_a, so a quad
# p, p+u, p+u+v, p+v is counter-clockwise (front-facing) seen from +e_a.
_TANGENTS = {0: (1, 2), 1: (2, 0), 2: (0, 1)}


def voxel_surface_mesh(
    categories: np.ndarray, colors: np.ndarray, resolution: float, origin: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boundary quads of the drawn cells, as a triangle mesh with per-vertex colours.

    A cell's face is emitted when the cell is drawn (category > 0) and its
    neighbour across that face has another category (or lies outside the grid):
    faces shared by two cells of one colour are culled.

    Args:
        categories: integer array (nx, ny, nz), 0 = not drawn.
        colors: (num_categories, 3) RGB in [0, 1], indexed by category.
        resolution: cell edge length.
        origin: lowest corner of cell (0, 0, 0).

    Returns:
        ``(vertices, faces, vertex_colors)``: 3xN float64, 3xM int32 and 3xN
        float64, Fortran-ordered as ``Meshcat.SetTriangleColorMesh`` wants them
        (four vertices and two triangles per quad). Quads share no vertices on
        purpose: Meshcat computes the missing normals per vertex, so shared
        corners would shade the cubes as smooth blobs.
    """
    categories = np.asarray(categories)
    origin_array = np.asarray(origin, dtype=np.float64)
    corner_chunks, color_chunks = [], []
    for axis in range(3):
        u_axis, v_axis = _TANGENTS[axis]
        for direction in (1, -1):
            padded = np.pad(categories, [(1, 1) if a == axis else (0, 0) for a in range(3)])
            neighbour = np.roll(padded, -direction, axis=axis)
            neighbour = np.take(neighbour, np.arange(1, categories.shape[axis] + 1), axis=axis)
            face = (categories > 0) & (categories != neighbour)
            ijk = np.argwhere(face)
            if ijk.shape[0] == 0:
                continue
            base = ijk.astype(np.float64)
            if direction == 1:
                base[:, axis] += 1.0
                u, v = np.eye(3)[u_axis], np.eye(3)[v_axis]
            else:
                u, v = np.eye(3)[v_axis], np.eye(3)[u_axis]
            quad = np.stack([base, base + u, base + u + v, base + v], axis=1)  # (F, 4, 3)
            corner_chunks.append(quad.reshape(-1, 3))
            color_chunks.append(np.repeat(colors[categories[face]], 4, axis=0))
    if not corner_chunks:
        return np.zeros((3, 0), order="F"), np.zeros((3, 0), dtype=np.int32, order="F"), np.zeros((3, 0), order="F")
    vertices = origin_array + np.concatenate(corner_chunks) * float(resolution)
    vertex_colors = np.concatenate(color_chunks)
    first = np.arange(0, vertices.shape[0], 4, dtype=np.int32)
    faces = np.concatenate(
        [np.stack([first, first + 1, first + 2], axis=1), np.stack([first, first + 2, first + 3], axis=1)]
    )
    return (
        np.asfortranarray(vertices.T),
        np.asfortranarray(faces.T.astype(np.int32)),
        np.asfortranarray(vertex_colors.T),
    )


def free_surface_mesh(
    categories: np.ndarray, resolution: float, origin: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The surface of the OBSERVED_FREE cells (``free_style="translucent"``), as one single-colour mesh.

    The quads of :func:`voxel_surface_mesh` where a free cell meets a cell that
    is not free (or the grid's boundary), facing out of the free region: drawn
    translucent and front side only, a ray from the viewer crosses the free
    region's near surface once, and what lies inside the region (an object's
    cells, occupied cells, the robot) shows through it.

    Returns:
        ``(vertices, faces)``, 3xN float64 and 3xM int32, Fortran-ordered for
        ``Meshcat.SetTriangleMesh``.
    """
    free = (np.asarray(categories) == OBSERVED_FREE).astype(np.int16)
    vertices, faces, _ = voxel_surface_mesh(free, np.array([(0.0, 0.0, 0.0), FREE_COLOR]), resolution, origin)
    return vertices, faces


def _shifted(mask: np.ndarray, axis: int, step: int) -> np.ndarray:
    """``out[c] = mask[c + step * e_axis]`` (False where that lies outside the grid); ``step`` is +1 or -1."""
    out = np.zeros_like(mask)
    count = mask.shape[axis]
    source, target = [slice(None)] * 3, [slice(None)] * 3
    ahead, behind = slice(1, count), slice(0, count - 1)
    source[axis], target[axis] = (ahead, behind) if step > 0 else (behind, ahead)
    out[tuple(target)] = mask[tuple(source)]
    return out


def region_outline_segments(
    mask: np.ndarray, resolution: float, origin: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The outline of a region of cells (``free_style="outline"``): the borders of its flat faces.

    The region's surface is made of cell faces (a face where a cell of ``mask``
    meets a cell outside it or the grid's boundary); a face's edge is drawn
    where the neighbouring cell along that edge has no face of the same
    orientation, so a flat stretch of surface shows only its border, and every
    convex or concave crease of the region appears once.

    Returns:
        ``(start, end)``: 3xN float64 arrays (Fortran-ordered) for ``Meshcat.SetLineSegments``.
    """
    mask = np.asarray(mask, dtype=bool)
    edges = []  # (E, 2, 3) integer corner coordinates
    for axis in range(3):
        tangents = [a for a in range(3) if a != axis]
        for direction in (1, -1):
            face = mask & ~_shifted(mask, axis, direction)
            if not np.any(face):
                continue
            for side_axis in tangents:
                (along,) = [a for a in tangents if a != side_axis]
                for side in (1, -1):
                    border = face & ~_shifted(face, side_axis, side)
                    ijk = np.argwhere(border)
                    if ijk.shape[0] == 0:
                        continue
                    start = ijk.copy()
                    start[:, axis] += int(direction == 1)
                    start[:, side_axis] += int(side == 1)
                    end = start.copy()
                    end[:, along] += 1
                    edges.append(np.stack([start, end], axis=1))
    if not edges:
        return np.zeros((3, 0), order="F"), np.zeros((3, 0), order="F")
    # A crease is the border of the faces on both sides of it: keep each edge once.
    unique = np.unique(np.concatenate(edges), axis=0)
    points = np.asarray(origin, dtype=np.float64) + unique.astype(np.float64) * float(resolution)
    return np.asfortranarray(points[:, 0].T), np.asfortranarray(points[:, 1].T)


# Meshcat's default camera: a three.js perspective camera with a 75-degree vertical field of view.
MESHCAT_FIELD_OF_VIEW_DEGREES = 75.0


def framing_camera_pose(
    lower: Sequence[float] | np.ndarray,
    upper: Sequence[float] | np.ndarray,
    direction: Sequence[float] | np.ndarray = (1.0, -1.0, 1.0),
    *,
    margin: float = 1.1,
) -> tuple[np.ndarray, np.ndarray]:
    """A camera position and target (for ``Meshcat.SetCameraPose``) that frame a box from outside.

    The target is the box's centre; the camera lies along ``direction`` from
    it (normalised; the default is from above at three quarters), at the
    least distance at which every corner of the box lies inside the cone
    ``margin`` times narrower than Meshcat's default field of view (75
    degrees, vertically; a landscape window is wider across), whatever the
    camera's roll. Every corner is then nearer than the camera along
    ``direction``, so the camera is outside the box, looking at it.

    Raises:
        InvalidParameterError: ``lower`` or ``upper`` not three finite numbers,
            ``upper`` not above ``lower`` on every axis, a zero or non-finite
            ``direction``, a ``margin`` below 1 (each named with its value).
    """
    low, high, view = (np.asarray(v, dtype=np.float64).reshape(-1) for v in (lower, upper, direction))
    for name, value in (("lower", low), ("upper", high), ("direction", view)):
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise InvalidParameterError(f"framing_camera_pose {name} must be three finite numbers, got {value!r}")
    if not np.all(high > low):
        raise InvalidParameterError(f"framing_camera_pose upper {high!r} must be above lower {low!r} on every axis")
    if not np.any(view):
        raise InvalidParameterError(f"framing_camera_pose direction must not be zero, got {view!r}")
    if not (np.isfinite(margin) and margin >= 1.0):
        raise InvalidParameterError(f"framing_camera_pose margin must be a finite number >= 1, got {margin!r}")
    centre = 0.5 * (low + high)
    unit = view / np.linalg.norm(view)
    corners = np.array(np.meshgrid(*zip(low, high), indexing="ij")).reshape(3, -1).T - centre  # (8, 3)
    along = corners @ unit  # each corner's height above the centre along the view direction
    off_axis = np.linalg.norm(corners - along[:, None] * unit, axis=1)
    slope = np.tan(np.radians(0.5 * MESHCAT_FIELD_OF_VIEW_DEGREES)) / margin
    # A corner at depth (distance - along) from the camera is in view when off_axis <= slope * depth.
    clearance = 0.05 * float(np.linalg.norm(high - low))
    distance = float(np.max(np.maximum(off_axis / slope, clearance) + along))
    return centre + distance * unit, centre


def frame_grid(meshcat: Meshcat, grid, direction: Sequence[float] | np.ndarray) -> None:
    """Points ``meshcat``'s camera at ``grid`` (a VoxelGrid) from ``direction`` (:func:`framing_camera_pose`)."""
    lower = np.asarray(grid.origin, dtype=np.float64)
    upper = lower + np.asarray(grid.shape, dtype=np.float64) * float(grid.resolution)
    eye, target = framing_camera_pose(lower, upper, direction)
    meshcat.SetCameraPose(eye, target)  # pyright: ignore[reportArgumentType]


def free_space_geometry(
    categories: np.ndarray, resolution: float, origin: Sequence[float] | np.ndarray, style: str
) -> tuple[np.ndarray, ...]:
    """What :func:`send_free_space` draws of the OBSERVED_FREE cells of ``categories`` in ``style``.

    Returns:
        ``"translucent"``: ``(vertices, faces)``, the free region's surface
        (:func:`free_surface_mesh`); ``"outline"``: ``(start, end)``, its
        outline (:func:`region_outline_segments`); ``"solid"``: ``()`` (solid
        free cells belong to the coloured voxel mesh, see :func:`opaque_categories`).

    Raises:
        InvalidParameterError: an unknown ``style`` (one of ``FREE_STYLES``).
    """
    if style == "translucent":
        return free_surface_mesh(categories, resolution, origin)
    if style == "outline":
        return region_outline_segments(np.asarray(categories) == OBSERVED_FREE, resolution, origin)
    if style == "solid":
        return ()
    raise InvalidParameterError(f"free-space style must be one of {FREE_STYLES}, got {style!r}")


def send_free_space(meshcat: Meshcat, path: str, geometry: tuple[np.ndarray, ...], style: str, opacity: float) -> None:
    """Draws :func:`free_space_geometry`'s ``geometry`` at ``path``: for ``"translucent"`` a yellow mesh at
    ``opacity`` (front side only), for ``"outline"`` yellow lines; nothing when it is empty."""
    if not geometry or geometry[1].shape[1] == 0:
        return
    if style == "translucent":
        vertices, faces = geometry
        meshcat.SetTriangleMesh(
            path,
            vertices,  # pyright: ignore[reportArgumentType]
            faces.astype(np.int32),  # pyright: ignore[reportArgumentType]
            Rgba(*FREE_COLOR, float(opacity)),
            side=Meshcat.SideOfFaceToRender.kFrontSide,
        )
    elif style == "outline":
        start, end = geometry
        meshcat.SetLineSegments(path, start, end, 1.0, Rgba(*FREE_COLOR, 1.0))  # pyright: ignore[reportArgumentType]


def opaque_categories(categories: np.ndarray, style: str) -> np.ndarray:
    """The categories the coloured (opaque) voxel mesh draws: all of them for ``style="solid"``, else all but
    OBSERVED_FREE (drawn by :func:`send_free_space`)."""
    categories = np.asarray(categories)
    return categories if style == "solid" else np.where(categories == OBSERVED_FREE, HIDDEN, categories)


__all__ = [
    "FIRST_TYPE",
    "FREE_COLOR",
    "HIDDEN",
    "MESHCAT_FIELD_OF_VIEW_DEGREES",
    "OBSERVED_FREE",
    "OBSERVED_OCCUPIED",
    "OCCUPIED_COLOR",
    "ROBOT",
    "ROBOT_COLOR",
    "TYPE_COLORS",
    "category_colors",
    "cell_categories",
    "frame_grid",
    "framing_camera_pose",
    "free_space_geometry",
    "free_surface_mesh",
    "opaque_categories",
    "region_outline_segments",
    "send_free_space",
    "type_color",
    "voxel_surface_mesh",
]
