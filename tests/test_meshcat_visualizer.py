"""MeshcatBeliefVisualizer: the voxel mesh, boxes, labels, recording, and the belief stack with a Meshcat."""

from __future__ import annotations

import re

import numpy as np
import pytest
from meshcat_html import html_commands
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_belief.errors import InvalidParameterError
from drake_belief.grid import OccupancyGrid
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems.messages import ObjectPosteriorMessage, OccupancyPosteriorMessage
from drake_belief.systems.options import VisualizerOptions
from drake_belief.systems.visualizer import (
    FIRST_TYPE,
    FREE_COLOR,
    OBSERVED_FREE,
    OBSERVED_OCCUPIED,
    OCCUPIED_COLOR,
    ROBOT,
    ROBOT_COLOR,
    TYPE_COLORS,
    MeshcatBeliefVisualizer,
    category_colors,
    cell_categories,
    stroke_text_segments,
    type_color,
    voxel_surface_mesh,
)
from drake_belief.systems.voxel_view import opaque_categories
from drake_belief.voxel_grid import VoxelGrid

GRID = VoxelGrid((6, 5, 4), 0.04, (0.0, -0.1, 0.0))
TRAIN = ObjectSpec(
    name="train",
    types=(
        ObjectType("one_car", (BoxPart((0.08, 0.08, 0.08)),)),
        ObjectType(
            "two_cars",
            (
                BoxPart((0.08, 0.08, 0.08)),
                BoxPart(
                    (0.08, 0.08, 0.08), np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0.1], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
                ),
            ),
        ),
    ),
    type_prior=(0.5, 0.5),
)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


def count_boundary_faces(categories: np.ndarray) -> int:
    """Naive reference: loop over every cell and its six neighbours."""
    count = 0
    nx, ny, nz = categories.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                c = categories[i, j, k]
                if c == 0:
                    continue
                for di, dj, dk in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
                    a, b, e = i + di, j + dj, k + dk
                    inside = 0 <= a < nx and 0 <= b < ny and 0 <= e < nz
                    if not inside or categories[a, b, e] != c:
                        count += 1
    return count


def posterior_message(
    occupied_block: bool = True, object_probability: float = 0.9, robot: bool = True, step: int = 0
) -> OccupancyPosteriorMessage:
    occupancy = OccupancyGrid(GRID, prior=0.5)
    probabilities = np.full(GRID.shape, 0.5)
    observed = np.zeros(GRID.shape, dtype=bool)
    observed[:, :, 0] = True
    probabilities[:, :, 0] = 0.2  # a free floor layer
    if occupied_block:
        observed[0:2, 0:2, 1:3] = True
        probabilities[0:2, 0:2, 1:3] = 0.9
    occupancy.set_probabilities(probabilities, observed)
    object_type_cells = np.zeros((2, *GRID.shape), dtype=np.float32)
    object_type_cells[0, 3:5, 2:4, 1:3] = object_probability * 0.7
    object_type_cells[1, 3:5, 2:4, 1:3] = object_probability * 0.3
    object_type_cells[1, 3:5, 4, 1:3] = object_probability * 0.3
    robot_cells = np.zeros(GRID.shape, dtype=bool)
    if robot:
        robot_cells[5, 0, 1 + step % 3] = True
    object_cells = object_type_cells.sum(axis=0)[None]
    return OccupancyPosteriorMessage(
        grid=GRID,
        occupied=np.maximum(occupancy.probabilities(), object_cells[0]),
        object_cells=object_cells,
        object_type_cells=[object_type_cells],
        robot_cells=robot_cells,
        observed=occupancy.observed.copy(),
        grid_probabilities=occupancy.fusion_probabilities(),
    )


def object_message(one_car_probability: float = 0.7) -> ObjectPosteriorMessage:
    poses = np.array([[0.16, 0.02, 0.08, 0.0], [0.16, 0.02, 0.08, 0.0], [0.17, 0.02, 0.08, 0.1]])
    return ObjectPosteriorMessage(
        names=("train",),
        type_probabilities=[np.array([one_car_probability, 1.0 - one_car_probability])],
        sample_poses=[poses],
        sample_types=[np.array([0, 1, 1])],
        sample_weights=[np.array([one_car_probability, (1 - one_car_probability) / 2, (1 - one_car_probability) / 2])],
        mean_poses=[poses[0]],
    )


# -- pure helpers --------------------------------------------------------------------


def test_mesh_culls_shared_faces_of_a_block():
    categories = np.zeros((4, 4, 4), dtype=np.int16)
    categories[1:3, 1:3, 1:3] = OBSERVED_OCCUPIED
    vertices, faces, colors = voxel_surface_mesh(categories, category_colors(2), 0.1, (0.0, 0.0, 0.0))
    assert faces.shape == (3, 2 * 24)  # 24 outer quads, not 8 cells x 6 quads
    assert vertices.shape == colors.shape == (3, 4 * 24)
    assert faces.dtype == np.int32 and vertices.flags.f_contiguous and faces.flags.f_contiguous
    np.testing.assert_allclose(vertices.min(axis=1), [0.1, 0.1, 0.1])
    np.testing.assert_allclose(vertices.max(axis=1), [0.3, 0.3, 0.3])
    np.testing.assert_allclose(
        colors, np.repeat(category_colors(2)[OBSERVED_OCCUPIED][:, None], colors.shape[1], axis=1)
    )


def test_mesh_faces_point_outwards():
    categories = np.zeros((3, 3, 3), dtype=np.int16)
    categories[1, 1, 1] = ROBOT
    vertices, faces, _ = voxel_surface_mesh(categories, category_colors(1), 1.0, (0.0, 0.0, 0.0))
    triangles = vertices[:, faces]  # (3 coords, 3 corners, M)
    normals = np.cross((triangles[:, 1] - triangles[:, 0]).T, (triangles[:, 2] - triangles[:, 0]).T)
    outward = triangles.mean(axis=1).T - 1.5
    assert faces.shape[1] == 12
    assert np.all(np.einsum("ij,ij->i", normals, outward) > 0)


def test_mesh_face_count_matches_naive_reference():
    rng = np.random.default_rng(4)
    categories = rng.integers(0, 4, size=(5, 6, 7)).astype(np.int16)
    categories[rng.random(categories.shape) < 0.4] = 0
    _, faces, _ = voxel_surface_mesh(categories, category_colors(1), 0.05, (0.0, 0.0, 0.0))
    assert faces.shape[1] == 2 * count_boundary_faces(categories)


def test_empty_mesh():
    vertices, faces, colors = voxel_surface_mesh(
        np.zeros((2, 2, 2), dtype=np.int16), category_colors(1), 0.1, (0, 0, 0)
    )
    assert vertices.shape == (3, 0) and faces.shape == (3, 0) and colors.shape == (3, 0)


def test_cell_categories_priorities():
    message = posterior_message()
    categories = cell_categories(message)
    assert np.all(categories[:, :, 0][~message.robot_cells[:, :, 0]] == OBSERVED_FREE)
    assert np.all(categories[0:2, 0:2, 1:3] == OBSERVED_OCCUPIED)
    assert np.all(categories[3:5, 2:4, 1:3] == FIRST_TYPE + 0)  # one_car is likelier where both cover
    assert np.all(categories[3:5, 4, 1:3] == 0)  # P(object) = 0.27 < 0.5: not drawn
    assert categories[5, 0, 1] == ROBOT
    assert np.all(categories[:, :, 3] == 0)  # unobserved, no object: hidden
    assert not np.any(cell_categories(message, draw_free=False) == OBSERVED_FREE)


def test_stroke_text():
    start, end = stroke_text_segments("0.93", 1.0)
    assert start.shape == end.shape and start.shape[0] == 3
    assert start.shape[1] == 6 + 2 + 6 + 5  # '0', '.', '9', '3'
    assert np.all(start[1] == 0.0) and np.all(end[2] <= 1.0)
    with pytest.raises(InvalidParameterError, match="'x'"):  # a ValueError
        stroke_text_segments("x", 1.0)


def test_one_palette_indexed_by_category():
    colors = category_colors(3)
    assert colors.shape == (FIRST_TYPE + 3, 3)
    assert tuple(colors[OBSERVED_FREE]) == FREE_COLOR and tuple(colors[OBSERVED_OCCUPIED]) == OCCUPIED_COLOR
    assert tuple(colors[ROBOT]) == ROBOT_COLOR
    assert [tuple(c) for c in colors[FIRST_TYPE:]] == [type_color(t) for t in range(3)] == list(TYPE_COLORS[:3])
    assert type_color(len(TYPE_COLORS)) == TYPE_COLORS[0]  # the type colours repeat
    assert category_colors(0).shape == (FIRST_TYPE + 1, 3)  # always one type colour


# -- the system, with fixed input values -------------------------------------------------


def test_dut_draws_one_mesh_boxes_and_labels(meshcat):
    meshcat.Delete()
    dut = MeshcatBeliefVisualizer(meshcat, [TRAIN], options=VisualizerOptions(prefix="dut"))
    context = dut.CreateDefaultContext()
    message = posterior_message()
    dut.GetInputPort("occupancy_posterior").FixValue(context, AbstractValue.Make(message))
    dut.GetInputPort("object_posterior").FixValue(context, AbstractValue.Make(object_message(0.7)))
    dut.ForcedPublish(context)

    assert meshcat.HasPath("/dut/current/voxels")
    # No per-voxel objects: the mesh is one object, with no children.
    for i in range(GRID.shape[0]):
        assert not meshcat.HasPath(f"/dut/current/voxels/{i}")
    drawing = dut.CalcDrawing(context)
    categories = cell_categories(message)
    num_drawn = int(np.count_nonzero(categories))
    # By default free cells are a translucent surface apart from the coloured (opaque) mesh.
    assert np.any(categories == OBSERVED_FREE)
    assert drawing.faces.shape[1] == 2 * count_boundary_faces(opaque_categories(categories, "translucent"))
    assert drawing.faces.shape[1] < 12 * num_drawn  # shared faces culled
    assert meshcat.HasPath("/dut/current/free")
    # The boxes of both types (one part, two parts) and a label per type.
    assert meshcat.HasPath("/dut/current/objects/train/one_car/part0")
    assert meshcat.HasPath("/dut/current/objects/train/two_cars/part1")
    assert meshcat.HasPath("/dut/current/labels/train/one_car_p0.70")
    assert meshcat.HasPath("/dut/current/labels/train/two_cars_p0.30")
    assert len(drawing.boxes) == 3
    one_car_alpha = drawing.boxes[0][5][3]
    two_cars_alpha = drawing.boxes[1][5][3]
    assert one_car_alpha > two_cars_alpha  # the likelier type is drawn opaquer
    # The second car is drawn at the mean pose of the two-car samples, offset by its part pose.
    np.testing.assert_allclose(drawing.boxes[2][4][:3, 3], [0.165, 0.12, 0.08], atol=0.01)

    # A new posterior replaces the drawing (the old labels go).
    dut.GetInputPort("object_posterior").FixValue(context, AbstractValue.Make(object_message(0.2)))
    dut.ForcedPublish(context)
    assert meshcat.HasPath("/dut/current/labels/train/one_car_p0.20")
    assert not meshcat.HasPath("/dut/current/labels/train/one_car_p0.70")


def test_dut_with_unconnected_inputs_draws_nothing(meshcat):
    dut = MeshcatBeliefVisualizer(meshcat, options=VisualizerOptions(prefix="empty"))
    context = dut.CreateDefaultContext()
    dut.ForcedPublish(context)
    drawing = dut.CalcDrawing(context)
    assert drawing.faces.shape == (3, 0) and not drawing.boxes and not drawing.labels
    assert not meshcat.HasPath("/empty/current/voxels")


def test_ports_and_bad_arguments(meshcat):
    dut = MeshcatBeliefVisualizer(meshcat)
    assert dut.num_input_ports() == 2 and dut.num_output_ports() == 0
    assert dut.get_occupancy_posterior_input_port().get_name() == "occupancy_posterior"
    assert dut.get_object_posterior_input_port().get_name() == "object_posterior"
    with pytest.raises(TypeError, match="Meshcat"):
        MeshcatBeliefVisualizer("not a meshcat")
    for bad in (0.0, True, float("inf")):
        with pytest.raises(ValueError, match="publish_period"):
            MeshcatBeliefVisualizer(meshcat, options=VisualizerOptions(publish_period=bad))


def test_a_failed_send_is_sent_again_at_the_next_publish(meshcat, monkeypatch):
    meshcat.Delete()
    dut = MeshcatBeliefVisualizer(meshcat, [TRAIN], options=VisualizerOptions(prefix="retry"))
    context = dut.CreateDefaultContext()
    dut.GetInputPort("occupancy_posterior").FixValue(context, AbstractValue.Make(posterior_message()))
    real_send = MeshcatBeliefVisualizer._Send

    def failing_send(self, path, drawing):
        raise ConnectionError("meshcat went away")

    monkeypatch.setattr(MeshcatBeliefVisualizer, "_Send", failing_send)
    with pytest.raises(ConnectionError):
        dut.ForcedPublish(context)
    assert not meshcat.HasPath("/retry/current/voxels")
    monkeypatch.setattr(MeshcatBeliefVisualizer, "_Send", real_send)
    dut.ForcedPublish(context)  # the same drawing: sent now, not skipped as already drawn
    assert meshcat.HasPath("/retry/current/voxels")


def test_type_mean_poses_of_the_message_place_the_boxes(meshcat):
    dut = MeshcatBeliefVisualizer(meshcat, [TRAIN], options=VisualizerOptions(prefix="means"))
    context = dut.CreateDefaultContext()
    message = object_message(0.7)
    from_samples = [box[4] for box in dut._ObjectGeometry(message)[0]]
    message.type_mean_poses = [np.array([[0.1, 0.0, 0.08, 0.0], [0.2, 0.02, 0.08, 0.5]])]
    dut.GetInputPort("object_posterior").FixValue(context, AbstractValue.Make(message))
    boxes = dut.CalcDrawing(context).boxes
    np.testing.assert_allclose(boxes[0][4][:3, 3], [0.1, 0.0, 0.08])
    np.testing.assert_allclose(boxes[1][4][:3, 3], [0.2, 0.02, 0.08])
    assert not np.allclose(boxes[1][4], from_samples[1])


class _ChangingPosterior(LeafSystem):
    """Test source: the robot cell moves every 0.1 s, the one-car probability grows."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "occupancy_posterior", lambda: AbstractValue.Make(posterior_message()), self._CalcOccupancy
        )
        self.DeclareAbstractOutputPort(
            "object_posterior", lambda: AbstractValue.Make(object_message()), self._CalcObjects
        )

    def _CalcOccupancy(self, context, output):
        output.set_value(posterior_message(step=int(context.get_time() * 10 + 1e-9)))

    def _CalcObjects(self, context, output):
        output.set_value(object_message(min(0.5 + context.get_time(), 1.0)))


def test_recording_makes_one_mesh_per_keyframe_and_toggles_visibility():
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    builder = DiagramBuilder()
    source = builder.AddSystem(_ChangingPosterior())
    dut = builder.AddSystem(MeshcatBeliefVisualizer(meshcat, [TRAIN], options=VisualizerOptions(publish_period=0.1)))
    builder.Connect(source.GetOutputPort("occupancy_posterior"), dut.GetInputPort("occupancy_posterior"))
    builder.Connect(source.GetOutputPort("object_posterior"), dut.GetInputPort("object_posterior"))
    diagram = builder.Build()
    dut.StartRecording(frames_per_second=20.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.45)
    dut.StopRecording()
    dut.PublishRecording()

    assert dut.num_keyframes == 5  # t = 0 (initialisation), 0.1, 0.2, 0.3, 0.4; each one differs
    for k in range(5):
        assert meshcat.HasPath(f"/belief/keyframes/{k:05d}/voxels")
    html = meshcat.StaticHtml()
    commands = html_commands(html)
    voxel_meshes = [c for c in commands if b"set_object" in c and b"/voxels" in c and b"keyframes" in c]
    assert len(voxel_meshes) == 5
    assert all(b"BufferGeometry" in c for c in voxel_meshes)
    animations = [c for c in commands if b"set_animation" in c]
    assert len(animations) == 1 and b"visible" in animations[0]
    assert b"belief/keyframes/00004" in animations[0]
    # No per-voxel objects anywhere in the replay.
    assert not any(re.search(rb"voxels/\d", c) for c in commands)


# -- the whole belief stack with a Meshcat -------------------------------------------------------


def test_belief_stack_with_meshcat_has_a_visualizer_and_saves_a_replay(tmp_path):
    from test_belief_stack import build_diagram

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    diagram, _, stack = build_diagram(meshcat)
    assert isinstance(stack.visualizer, MeshcatBeliefVisualizer)
    assert diagram.HasSubsystemNamed("belief_visualizer")
    headless_diagram, _, headless_stack = build_diagram(None)
    assert headless_stack.visualizer is None
    assert not headless_diagram.HasSubsystemNamed("belief_visualizer")

    stack.visualizer.StartRecording()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    stack.visualizer.StopRecording()
    stack.visualizer.PublishRecording()
    assert stack.visualizer.num_keyframes >= 2  # the grid changes as the camera and the arm add evidence

    path = tmp_path / "replay.html"
    path.write_text(meshcat.StaticHtml())
    commands = html_commands(path.read_text())
    voxel_meshes = [c for c in commands if b"set_object" in c and b"/voxels" in c]
    # One mesh per keyframe, but for the first (t = 0: no evidence yet, nothing to draw).
    assert len(voxel_meshes) == stack.visualizer.num_keyframes - 1
    for k in range(1, stack.visualizer.num_keyframes):
        assert any(f"/belief/keyframes/{k:05d}/voxels".encode() in c for c in voxel_meshes)
    assert all(b"vertexColors" in c for c in voxel_meshes)
    animation = [c for c in commands if b"set_animation" in c]
    assert len(animation) == 1 and b"visible" in animation[0]
    assert any(b"/labels/box/small_p" in c for c in commands)


def test_objects_without_a_spec_get_labels_but_no_boxes(meshcat):
    dut = MeshcatBeliefVisualizer(meshcat, options=VisualizerOptions(prefix="nospec"))
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_posterior").FixValue(context, AbstractValue.Make(object_message(0.7)))
    drawing = dut.CalcDrawing(context)
    assert drawing.boxes == []
    assert [label[1] for label in drawing.labels] == ["type0_p0.70", "type1_p0.30"]
