"""The belief's view: free space that hides nothing, the outline against a slow reference, the framing camera."""

from __future__ import annotations

import itertools
import struct

import numpy as np
import pytest
from meshcat_html import html_commands
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams

from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.systems.messages import OccupancyPosteriorMessage
from drake_belief.systems.options import FREE_STYLES, VisualizerOptions
from drake_belief.systems.replay import BeliefReplayRecorder
from drake_belief.systems.visualizer import MeshcatBeliefVisualizer
from drake_belief.systems.voxel_view import (
    MESHCAT_FIELD_OF_VIEW_DEGREES,
    OBSERVED_FREE,
    OBSERVED_OCCUPIED,
    cell_categories,
    framing_camera_pose,
    free_space_geometry,
    free_surface_mesh,
    opaque_categories,
    region_outline_segments,
)
from drake_belief.voxel_grid import VoxelGrid

GRID = VoxelGrid((6, 5, 4), 0.05, (0.1, -0.2, 0.0))


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


def enclosed_message(grid: VoxelGrid = GRID) -> OccupancyPosteriorMessage:
    """Every cell observed free but an occupied bottom layer and a 2 x 2 x 2 object in the middle."""
    shape = grid.shape
    observed = np.ones(shape, dtype=bool)
    grid_probabilities = np.full(shape, 0.1)
    grid_probabilities[:, :, 0] = 0.9
    inside = (slice(2, 4), slice(2, 4), slice(1, 3))
    observed[inside] = False
    object_type_cells = np.zeros((1, *shape), dtype=np.float32)
    object_type_cells[(0, *inside)] = 0.95
    return OccupancyPosteriorMessage(
        grid=grid,
        occupied=np.maximum(grid_probabilities, object_type_cells[0]),
        object_cells=object_type_cells.copy(),
        object_type_cells=[object_type_cells],
        robot_cells=np.zeros(shape, dtype=bool),
        observed=observed,
        grid_probabilities=grid_probabilities,
    )


def random_mask(seed: int, shape=(5, 4, 3)) -> np.ndarray:
    return np.random.default_rng(seed).random(shape) < 0.45


# -- the outline against a slow reference --------------------------------------------------------------


def outline_reference(mask: np.ndarray) -> set[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Every lattice edge, one at a time: it is on the outline when the four cells around it are neither
    all in nor all out of the region, nor two that share a face (a flat stretch of surface)."""
    shape = mask.shape

    def inside(cell):
        return all(0 <= c < n for c, n in zip(cell, shape)) and bool(mask[cell])

    edges = set()
    for along in range(3):
        a, b = [axis for axis in range(3) if axis != along]
        ranges = [range(n + 1) for n in shape]
        ranges[along] = range(shape[along])
        for corner in itertools.product(*ranges):
            around = []
            for da, db in ((0, 0), (-1, 0), (0, -1), (-1, -1)):
                cell = list(corner)
                cell[a] += da
                cell[b] += db
                around.append(inside(tuple(cell)))
            count = sum(around)
            flat = count == 2 and not (around[0] == around[3])  # the two in share a face, not a diagonal
            if count in (1, 3) or (count == 2 and not flat):
                end = list(corner)
                end[along] += 1
                edges.add((tuple(corner), tuple(end)))
    return edges


def segments_as_edges(start: np.ndarray, end: np.ndarray, resolution: float, origin) -> set:
    origin = np.asarray(origin, dtype=np.float64)[:, None]
    first = np.rint((start - origin) / resolution).astype(int).T
    second = np.rint((end - origin) / resolution).astype(int).T
    return {(tuple(p), tuple(q)) for p, q in zip(first, second)}


@pytest.mark.parametrize("seed", range(6))
def test_outline_matches_the_edge_by_edge_reference(seed):
    mask = random_mask(seed)
    start, end = region_outline_segments(mask, 0.1, (1.0, 2.0, 3.0))
    assert start.shape == end.shape and start.shape[0] == 3
    edges = segments_as_edges(start, end, 0.1, (1.0, 2.0, 3.0))
    assert len(edges) == start.shape[1]  # every edge once
    assert edges == outline_reference(mask)


def test_outline_of_a_block_is_its_twelve_edges():
    mask = np.zeros((5, 4, 3), dtype=bool)
    mask[1:4, 1:3, 0:2] = True  # 3 x 2 x 2 cells
    start, _ = region_outline_segments(mask, 1.0, (0.0, 0.0, 0.0))
    assert start.shape[1] == 4 * (3 + 2 + 2)
    empty_start, empty_end = region_outline_segments(np.zeros((2, 2, 2), dtype=bool), 1.0, (0.0, 0.0, 0.0))
    assert empty_start.shape == empty_end.shape == (3, 0)


# -- free space drawn apart -------------------------------------------------------------------------------


def naive_free_faces(categories: np.ndarray) -> int:
    """Faces of free cells whose neighbour is not free (or outside the grid), one cell at a time."""
    count = 0
    for cell in itertools.product(*(range(n) for n in categories.shape)):
        if categories[cell] != OBSERVED_FREE:
            continue
        for axis, step in itertools.product(range(3), (1, -1)):
            neighbour = list(cell)
            neighbour[axis] += step
            outside = not 0 <= neighbour[axis] < categories.shape[axis]
            if outside or categories[tuple(neighbour)] != OBSERVED_FREE:
                count += 1
    return count


def test_free_surface_is_the_free_region_faces_and_the_opaque_mesh_leaves_them_out():
    categories = cell_categories(enclosed_message())
    assert np.count_nonzero(categories == OBSERVED_FREE) == 6 * 5 * 3 - 8
    vertices, faces = free_surface_mesh(categories, GRID.resolution, GRID.origin)
    assert faces.shape[1] == 2 * naive_free_faces(categories)
    assert vertices.shape == (3, 4 * naive_free_faces(categories)) and faces.dtype == np.int32
    lower = np.asarray(GRID.origin)
    upper = lower + np.asarray(GRID.shape) * GRID.resolution
    assert np.all(vertices >= lower[:, None] - 1e-12) and np.all(vertices <= upper[:, None] + 1e-12)
    opaque = opaque_categories(categories, "translucent")
    assert not np.any(opaque == OBSERVED_FREE)
    assert np.array_equal(opaque[categories != OBSERVED_FREE], categories[categories != OBSERVED_FREE])
    assert opaque_categories(categories, "solid") is not None
    assert np.array_equal(opaque_categories(categories, "solid"), categories)


def test_free_space_geometry_per_style():
    categories = cell_categories(enclosed_message())
    translucent = free_space_geometry(categories, GRID.resolution, GRID.origin, "translucent")
    outline = free_space_geometry(categories, GRID.resolution, GRID.origin, "outline")
    assert len(translucent) == 2 and len(outline) == 2
    np.testing.assert_array_equal(translucent[1], free_surface_mesh(categories, GRID.resolution, GRID.origin)[1])
    np.testing.assert_array_equal(
        outline[0], region_outline_segments(categories == OBSERVED_FREE, GRID.resolution, GRID.origin)[0]
    )
    assert free_space_geometry(categories, GRID.resolution, GRID.origin, "solid") == ()
    with pytest.raises(InvalidParameterError, match="wireframe"):
        free_space_geometry(categories, GRID.resolution, GRID.origin, "wireframe")


@pytest.mark.parametrize("style", FREE_STYLES)
def test_visualizer_draws_free_space_per_style(meshcat, style):
    meshcat.Delete()
    prefix = f"style_{style}"
    dut = MeshcatBeliefVisualizer(meshcat, options=VisualizerOptions(prefix=prefix, free_style=style))
    context = dut.CreateDefaultContext()
    message = enclosed_message()
    dut.get_occupancy_posterior_input_port().FixValue(context, AbstractValue.Make(message))
    dut.ForcedPublish(context)
    categories = cell_categories(message)
    drawing = dut.CalcDrawing(context)
    drawn_colours = {tuple(np.round(c, 6)) for c in drawing.vertex_colors.T}
    free_colour = (1.0, 0.85, 0.1)
    assert (free_colour in drawn_colours) == (style == "solid")
    assert meshcat.HasPath(f"/{prefix}/current/voxels")
    assert meshcat.HasPath(f"/{prefix}/current/free") == (style != "solid")
    assert np.any(categories == OBSERVED_OCCUPIED)


# -- the camera --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("direction", [(1.0, -1.0, 1.0), (0.0, 0.0, 1.0), (-2.0, 0.5, 0.1), (1.0, 1.0, -1.0)])
def test_framing_camera_is_outside_the_box_looking_at_its_centre(direction):
    lower, upper = np.array([0.2, -0.3, 0.0]), np.array([1.2, 0.1, 0.2])
    eye, target = framing_camera_pose(lower, upper, direction)
    np.testing.assert_allclose(target, 0.5 * (lower + upper))
    assert np.any(eye < lower) or np.any(eye > upper)
    offset = eye - target
    forward = -offset / np.linalg.norm(offset)
    np.testing.assert_allclose(-forward, np.asarray(direction) / np.linalg.norm(direction))
    # Every corner is in front of the camera, inside the field of view (whatever the roll) with the margin.
    angles = []
    for corner in itertools.product(*zip(lower, upper)):
        ray = np.asarray(corner) - eye
        assert ray @ forward > 0
        angles.append(np.degrees(np.arccos(ray @ forward / np.linalg.norm(ray))))
    assert max(angles) < 0.5 * MESHCAT_FIELD_OF_VIEW_DEGREES
    # ... and the box fills it: nearer than the bounding sphere would put it (the box is not a cube).
    limit = np.degrees(np.arctan(np.tan(np.radians(0.5 * MESHCAT_FIELD_OF_VIEW_DEGREES)) / 1.1))
    assert max(angles) == pytest.approx(limit, abs=1e-6)
    sphere = 0.5 * np.linalg.norm(upper - lower) / np.sin(np.radians(limit))  # its sphere, in the same cone
    assert np.linalg.norm(offset) < sphere


def test_framing_camera_refuses_bad_boxes_and_directions():
    with pytest.raises(InvalidParameterError, match="upper"):
        framing_camera_pose((0, 0, 0), (1, 0, 1))
    with pytest.raises(InvalidParameterError, match="direction"):
        framing_camera_pose((0, 0, 0), (1, 1, 1), (0, 0, 0))
    with pytest.raises(InvalidParameterError, match="lower"):
        framing_camera_pose((0, 0), (1, 1, 1))
    with pytest.raises(InvalidParameterError, match="margin"):
        framing_camera_pose((0, 0, 0), (1, 1, 1), margin=0.5)


def camera_commands(html: str) -> list[np.ndarray]:
    """The camera positions (Drake's world frame) that a Meshcat page sets, in order.

    Meshcat's command is a msgpack map ``{type: set_property, path: /Cameras/default/rotated/<object>,
    property: position, value: [x, z, -y]}`` (three.js is y-up), the value three float64s.
    """
    positions = []
    key = b"\xa8position\xa5value\x93"
    for command in html_commands(html):
        if b"set_property" not in command or b"/Cameras/default/rotated" not in command or key not in command:
            continue
        start = command.index(key) + len(key)
        x, y_up, minus_y = struct.unpack(">xdxdxd", command[start : start + 27])
        positions.append(np.array([x, -minus_y, y_up]))
    return positions


def expected_eye(grid: VoxelGrid, direction=(1.0, -1.0, 1.0)) -> np.ndarray:
    lower = np.asarray(grid.origin)
    return framing_camera_pose(lower, lower + np.asarray(grid.shape) * grid.resolution, direction)[0]


def test_visualizer_frames_the_grid_once_unless_told_not_to():
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    dut = MeshcatBeliefVisualizer(meshcat)
    context = dut.CreateDefaultContext()
    dut.ForcedPublish(context)  # no grid yet: the camera stays
    assert camera_commands(meshcat.StaticHtml()) == []
    dut.get_occupancy_posterior_input_port().FixValue(context, AbstractValue.Make(enclosed_message()))
    dut.ForcedPublish(context)
    (eye,) = camera_commands(meshcat.StaticHtml())
    np.testing.assert_allclose(eye, expected_eye(GRID), atol=1e-9)
    meshcat.SetCameraPose(np.array([3.0, 3.0, 3.0]), np.array([0.0, 0.0, 0.0]))  # the user's own, later
    dut.ForcedPublish(context)
    (eye,) = camera_commands(meshcat.StaticHtml())  # the page keeps each path's last value
    np.testing.assert_allclose(eye, [3.0, 3.0, 3.0])  # not framed again

    other = Meshcat(MeshcatParams(host="localhost"))
    mine = np.array([0.5, -2.0, 1.0])
    other.SetCameraPose(mine, np.array([0.0, 0.0, 0.0]))
    kept = MeshcatBeliefVisualizer(other, options=VisualizerOptions(camera_direction=None))
    context = kept.CreateDefaultContext()
    kept.get_occupancy_posterior_input_port().FixValue(context, AbstractValue.Make(enclosed_message()))
    kept.ForcedPublish(context)
    (eye,) = camera_commands(other.StaticHtml())
    np.testing.assert_allclose(eye, mine, atol=1e-9)


# -- the replay recorder ---------------------------------------------------------------------------------


def test_replay_recorder_draws_as_the_options_say_and_frames_the_grid():
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    meshcat.StartRecording()
    recorder = BeliefReplayRecorder(meshcat, GRID, 1)
    assert recorder.options == VisualizerOptions()
    recorder.add(0.0, enclosed_message())
    recorder.send()
    meshcat.StopRecording()
    (eye,) = camera_commands(meshcat.StaticHtml())
    np.testing.assert_allclose(eye, expected_eye(GRID), atol=1e-9)
    (run,) = recorder.runs()
    path = f"/belief_replay/run_{run[0]:03d}_{run[1]:03d}"
    assert meshcat.HasPath(f"{path}/voxels") and meshcat.HasPath(f"{path}/free")

    outline = Meshcat(MeshcatParams(host="localhost"))
    options = VisualizerOptions(free_style="outline", camera_direction=(0.0, -1.0, 0.2), prefix="mine")
    recorder = BeliefReplayRecorder(outline, GRID, 1, options=options)
    recorder.add(0.0, enclosed_message())
    recorder.send()
    assert outline.HasPath(f"/mine/run_{run[0]:03d}_{run[1]:03d}/free")
    (eye,) = camera_commands(outline.StaticHtml())
    np.testing.assert_allclose(eye, expected_eye(GRID, (0.0, -1.0, 0.2)), atol=1e-9)
    hidden = BeliefReplayRecorder(outline, GRID, 1, prefix="/no_free", options=VisualizerOptions(draw_free=False))
    hidden.add(0.0, enclosed_message())
    assert not np.any(hidden.frames[0] == OBSERVED_FREE)


def test_replay_recorder_refuses_bad_arguments(meshcat):
    with pytest.raises(InvalidTypeError, match="Meshcat"):
        BeliefReplayRecorder("meshcat", GRID, 1)  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidTypeError, match="VoxelGrid"):
        BeliefReplayRecorder(meshcat, (6, 5, 4), 1)  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidParameterError, match="options"):
        BeliefReplayRecorder(meshcat, GRID, 1, options={"free_style": "solid"})  # pyright: ignore[reportArgumentType]


# -- the options -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("free_style", "wireframe"),
        ("free_style", None),
        ("free_opacity", 0.0),
        ("free_opacity", 1.5),
        ("free_opacity", float("nan")),
        ("free_opacity", True),
        ("camera_direction", (0.0, 0.0, 0.0)),
        ("camera_direction", (1.0, 1.0)),
        ("camera_direction", (1.0, float("inf"), 0.0)),
        ("camera_direction", "up"),
    ],
)
def test_view_options_name_a_bad_value(field, value):
    with pytest.raises(InvalidParameterError, match=field):
        VisualizerOptions(**{field: value})


def test_view_options_defaults_and_normalised_values():
    options = VisualizerOptions()
    assert options.free_style == "translucent" and options.free_opacity == 0.2
    assert options.camera_direction == (1.0, -1.0, 1.0)
    assert VisualizerOptions(camera_direction=np.array([0, 0, 2])).camera_direction == (0.0, 0.0, 2.0)
    assert VisualizerOptions(camera_direction=None).camera_direction is None
