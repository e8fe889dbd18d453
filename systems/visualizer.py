"""Meshcat drawing of the fused belief: one voxel mesh, translucent hypotheses, probability labels.

The palette, the cells' categories, the voxel mesh, the free-space drawing and
the camera framing live in :mod:`drake_belief.systems.voxel_view` (the palette
names are re-exported here).

The occupancy posterior is drawn as ONE triangle mesh with per-vertex colours
(``Meshcat.SetTriangleColorMesh``), never as one Meshcat object per voxel. A
quad is emitted only where a drawn cell meets a cell of another colour (or an
undrawn cell, or the grid's boundary), so a solid block of n^3 cells costs
O(n^2) faces. Quads face outwards and are rendered front side only, so where
two drawn cells of different colours meet, a viewer always sees the nearer
cell's face and the two coincident quads never fight.

Meshcat animations (the HTML replay) can only animate transforms and
properties, not geometry. So while recording, every publish whose drawing
changed creates a new *keyframe* group with its own mesh, boxes and labels,
and toggles the ``visible`` property of the groups at the recording's frames:
keyframe k is hidden from time 0, shown from its time t_k and hidden again
from t_{k+1}.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, InputPort, LeafSystem

from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.objects import ObjectSpec
from drake_belief.part_cells import part_bounding_points
from drake_belief.poses import pose_to_matrix, type_mean_poses
from drake_belief.systems._checks import check_positive
from drake_belief.systems.messages import ObjectPosteriorMessage, OccupancyPosteriorMessage
from drake_belief.systems.options import (
    DEFAULT_PREFIX,
    DEFAULT_PUBLISH_PERIOD,
    VisualizerOptions,
    check_options,
)
from drake_belief.systems.part_drawing import draw_part, part_shape
from drake_belief.systems.voxel_view import (
    FIRST_TYPE,
    FREE_COLOR,
    HIDDEN,
    OBSERVED_FREE,
    OBSERVED_OCCUPIED,
    OCCUPIED_COLOR,
    ROBOT,
    ROBOT_COLOR,
    TYPE_COLORS,
    category_colors,
    cell_categories,
    frame_grid,
    free_space_geometry,
    opaque_categories,
    send_free_space,
    type_color,
    voxel_surface_mesh,
)

# Seven-segment glyphs: segments a..g as (start, end) in a unit cell 0.6 wide, 1 high.
_SEGMENTS = {
    "a": ((0.0, 1.0), (0.6, 1.0)),
    "b": ((0.6, 1.0), (0.6, 0.5)),
    "c": ((0.6, 0.5), (0.6, 0.0)),
    "d": ((0.0, 0.0), (0.6, 0.0)),
    "e": ((0.0, 0.5), (0.0, 0.0)),
    "f": ((0.0, 1.0), (0.0, 0.5)),
    "g": ((0.0, 0.5), (0.6, 0.5)),
}
_GLYPHS = {
    "0": "abcdef",
    "1": "bc",
    "2": "abged",
    "3": "abgcd",
    "4": "fgbc",
    "5": "afgcd",
    "6": "afgedc",
    "7": "abc",
    "8": "abcdefg",
    "9": "abcdfg",
    "-": "g",
    " ": "",
}


def stroke_text_segments(text: str, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Line segments drawing ``text`` (digits, '.', '-', ' ') in a seven-segment style.

    The text reads along +x with its baseline on the x axis and its glyphs
    ``height`` tall in +z; returns ``(start, end)`` 3xN arrays for
    ``Meshcat.SetLineSegments``.

    Raises:
        InvalidParameterError: a character that has no glyph (the message names it).
    """
    starts, ends = [], []
    cursor = 0.0
    for character in text:
        if character == ".":
            starts += [(cursor + 0.05, 0.0), (cursor + 0.05, 0.0)]
            ends += [(cursor + 0.15, 0.0), (cursor + 0.15, 0.1)]
            cursor += 0.4
            continue
        if character not in _GLYPHS:
            raise InvalidParameterError(f"no stroke glyph for {character!r} in {text!r}")
        for segment in _GLYPHS[character]:
            (x0, z0), (x1, z1) = _SEGMENTS[segment]
            starts.append((cursor + x0, z0))
            ends.append((cursor + x1, z1))
        cursor += 0.9
    if not starts:
        return np.zeros((3, 0), order="F"), np.zeros((3, 0), order="F")

    def lift(points):
        array = np.array(points, dtype=np.float64) * height
        return np.asfortranarray(np.stack([array[:, 0], np.zeros(len(points)), array[:, 1]]))

    return lift(starts), lift(ends)


def _path_name(name: str) -> str:
    """A Meshcat path segment from a name ('/' separates segments, so it and odd characters become '_')."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", str(name)) or "_"


@dataclass
class BeliefDrawing:
    """Everything one publish sends to Meshcat (pure data, so it can be compared and tested).

    Attributes:
        vertices, faces, vertex_colors: the voxel mesh (see :func:`voxel_surface_mesh`).
        parts: per object part, (object path, type path, part index, shape, X_WB 4x4, rgba), the shape
            a tuple: ``("box", sx, sy, sz)``, ``("cylinder", radius, length)``, ``("sphere", radius)``,
            ``("capsule", radius, length)`` or ``("mesh", path, vertices (V, 3) scaled, triangles (F, 3))``.
        labels: per label, (object path, label path, text, X_WL 4x4, rgb).
        free_style: how the observed free cells are drawn (``VisualizerOptions.free_style``).
        free_geometry: their drawing apart from the voxel mesh (:func:`free_space_geometry`;
            empty for ``"solid"``, whose free cells are in the voxel mesh).
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray
    parts: list
    labels: list[tuple[str, str, str, np.ndarray, tuple[float, float, float]]]
    free_style: str = "solid"
    free_geometry: tuple[np.ndarray, ...] = ()

    @property
    def boxes(self) -> list:
        """The parts' old name (from when every part was a box)."""
        return self.parts

    def digest(self) -> str:
        hasher = hashlib.sha1()
        for array in (self.vertices, self.faces, self.vertex_colors):
            hasher.update(np.ascontiguousarray(array).tobytes())
        for box in self.parts:
            hasher.update(repr(box[:3]).encode())
            for value in box[3]:  # a mesh's arrays in full (their repr elides)
                hasher.update(value.tobytes() if isinstance(value, np.ndarray) else repr(value).encode())
            hasher.update(np.round(box[4], 6).tobytes())
            hasher.update(repr(box[5]).encode())
        for label in self.labels:
            hasher.update(repr(label[:3]).encode())
            hasher.update(np.round(label[3], 6).tobytes())
        hasher.update(self.free_style.encode())
        for array in self.free_geometry:
            hasher.update(np.ascontiguousarray(array).tobytes())
        return hasher.hexdigest()


class MeshcatBeliefVisualizer(LeafSystem):
    """Draws the fused belief in Meshcat: the occupancy posterior, object hypotheses, type probabilities.

    .. pydrake_system::

        name: MeshcatBeliefVisualizer
        input_ports:
        - occupancy_posterior (optional)
        - object_posterior (optional)

    ``occupancy_posterior`` (an OccupancyPosteriorMessage, from BeliefFusion) is
    drawn as one coloured triangle mesh at ``{prefix}/.../voxels``: observed
    occupied cells black, cells that an object most likely occupies in the
    colour of its most likely type there (blue, green, purple, ...), cells
    inside the robot red, unobserved cells not at all; observed free cells are
    yellow, by default one translucent surface at ``{prefix}/.../free`` through
    which what they enclose shows (``VisualizerOptions.free_style``: also an
    outline, or solid cells in the mesh). At the first publish with a grid the
    camera is pointed at the grid from outside, from above at three quarters
    (``VisualizerOptions.camera_direction``; None leaves the camera alone).
    ``object_posterior`` (an ObjectPosteriorMessage) is drawn, for each object
    and each of its types, as its translucent parts (boxes, cylinders,
    spheres, capsules, meshes, from ``objects``) at the weighted mean pose of
    that type's samples, opaquer the likelier the type. Either input may be left unconnected.

    Text: pydrake's Meshcat has no text API (SetObject takes Drake shapes,
    point clouds and meshes, never raw three.js JSON, so meshcat's own text
    texture cannot be sent), and controls such as buttons, which could carry a
    caption, are left out of the static HTML. So each type probability is drawn
    as seven-segment digits made of line segments (``Meshcat.SetLineSegments``)
    in the type's colour, stacked above the object, one line per type in type
    order, which works live and in the replay alike; and the label's Meshcat
    path is ``labels/<object>/<type>_p<probability>``, so the object and type
    names appear in Meshcat's scene-tree panel next to the number.

    The visualiser publishes periodically, on a forced publish, and once at
    initialisation (when it deletes ``prefix``), like Drake's MeshcatVisualizer.
    Call :meth:`StartRecording` before simulating to record an animation;
    :meth:`PublishRecording` then sends it, and ``meshcat.StaticHtml()`` is a
    standalone HTML replay in which the grid changes over time (see the module
    docstring for how).

    Args:
        meshcat: the Meshcat to draw in.
        objects: the ObjectSpecs (their types' parts are drawn); objects
            not listed get labels but no parts.
        options: a :class:`~drake_belief.systems.VisualizerOptions` (publish
            period, Meshcat prefix, thresholds, opacities, label height, free-space style, camera); None:
            the defaults (a publish period of 1/32 s, the prefix ``"belief"``).

    Raises:
        TypeError: ``meshcat`` is not a Meshcat.
        InvalidParameterError: (a ValueError) ``options`` that are not a
            VisualizerOptions (a dict included), an ``objects`` entry that is
            not an ObjectSpec or repeats a name. The options check their own
            fields when they are made, so every bad value is caught here, not
            at the first publish.
    """

    def __init__(
        self,
        meshcat: Meshcat,
        objects: Sequence[ObjectSpec] = (),
        *,
        options: VisualizerOptions | None = None,
    ):
        super().__init__()
        if not isinstance(meshcat, Meshcat):
            raise InvalidTypeError(f"meshcat must be a pydrake.geometry.Meshcat, got {type(meshcat).__name__}")
        options = check_options(options, VisualizerOptions, "MeshcatBeliefVisualizer options")
        self._meshcat = meshcat
        self._specs = {}
        for k, spec in enumerate(objects):
            if not isinstance(spec, ObjectSpec):
                raise InvalidParameterError(
                    f"MeshcatBeliefVisualizer objects[{k}] must be an ObjectSpec, got {type(spec).__name__}"
                )
            if spec.name in self._specs:
                raise InvalidParameterError(f"MeshcatBeliefVisualizer objects: name {spec.name!r} appears twice")
            self._specs[spec.name] = spec
        self._options = options
        self._publish_period = DEFAULT_PUBLISH_PERIOD if options.publish_period is None else options.publish_period
        self._prefix = "/" + (DEFAULT_PREFIX if options.prefix is None else options.prefix).strip("/")
        self._object_threshold = options.object_threshold
        self._occupied_threshold = options.occupied_threshold
        self._draw_free = options.draw_free
        self._free_style = options.free_style
        self._free_opacity = options.free_opacity
        self._camera_direction = options.camera_direction
        self._camera_framed = False
        self._min_box_opacity = options.min_box_opacity
        self._max_box_opacity = options.max_box_opacity
        self._label_height = options.label_height

        self._occupancy_posterior_port = self.DeclareAbstractInputPort(
            "occupancy_posterior", AbstractValue.Make(_empty_occupancy_posterior())
        )
        self._object_posterior_port = self.DeclareAbstractInputPort(
            "object_posterior", AbstractValue.Make(_empty_object_posterior())
        )
        self.DeclarePeriodicPublishEvent(self._publish_period, 0.0, self._Publish)
        self.DeclareForcedPublishEvent(self._Publish)
        self.DeclareInitializationPublishEvent(self._OnInitialization)

        # What was last sent to Meshcat. Meshcat is state outside the simulation
        # (Drake's MeshcatVisualizer likewise keeps its recording flag and last
        # sent version as members); none of it is simulation state.
        self._recording = False
        self._frames_per_second = 64.0
        self._keyframe_count = 0
        self._last_keyframe_path: str | None = None
        self._last_digest: str | None = None

    # -- ports -----------------------------------------------------------------------
    def get_occupancy_posterior_input_port(self) -> InputPort:
        """The ``occupancy_posterior`` input (an OccupancyPosteriorMessage; optional)."""
        return self._occupancy_posterior_port

    def get_object_posterior_input_port(self) -> InputPort:
        """The ``object_posterior`` input (an ObjectPosteriorMessage; optional)."""
        return self._object_posterior_port

    # -- recording (Drake's MeshcatVisualizer pattern) ---------------------------
    def StartRecording(self, frames_per_second: float = 64.0) -> None:
        """Starts recording publishes into the Meshcat's animation (see the module docstring).

        Raises:
            InvalidParameterError: ``frames_per_second`` is not positive and finite.
        """
        self._frames_per_second = check_positive(frames_per_second, "MeshcatBeliefVisualizer frames_per_second")
        self._meshcat.StartRecording(frames_per_second=self._frames_per_second)
        self._recording = True
        self._last_digest = None  # the first publish while recording makes a keyframe

    def StopRecording(self) -> None:
        """Stops recording (the recorded frames are kept until DeleteRecording)."""
        self._meshcat.StopRecording()
        self._recording = False

    def PublishRecording(self) -> None:
        """Sends the recorded animation to Meshcat (and so into ``meshcat.StaticHtml()``)."""
        self._meshcat.PublishRecording()

    def DeleteRecording(self) -> None:
        """Forgets the recorded animation and the keyframes' bookkeeping."""
        self._meshcat.DeleteRecording()
        self._keyframe_count = 0
        self._last_keyframe_path = None

    @property
    def num_keyframes(self) -> int:
        """Keyframe groups created while recording so far."""
        return self._keyframe_count

    @property
    def prefix(self) -> str:
        return self._prefix

    @property
    def options(self) -> VisualizerOptions:
        """The options it was made with (None fields: the defaults, see :attr:`prefix`)."""
        return self._options

    # -- events ---------------------------------------------------------------------
    def _OnInitialization(self, context: Context):
        self._meshcat.Delete(self._prefix)
        self._camera_framed = False
        self._keyframe_count = 0
        self._last_keyframe_path = None
        self._last_digest = None
        self._Publish(context)

    def _Publish(self, context: Context):
        if self._camera_direction is not None and not self._camera_framed:
            self._FrameCamera(context)
        drawing = self.CalcDrawing(context)
        digest = drawing.digest()
        if digest == self._last_digest:
            return
        time = context.get_time()
        if self._recording:
            path = f"{self._prefix}/keyframes/{self._keyframe_count:05d}"
            self._keyframe_count += 1
            self._Send(path, drawing)
            self._meshcat.SetProperty(path, "visible", False, 0.0)
            self._meshcat.SetProperty(path, "visible", True, time)
            if self._last_keyframe_path is not None:
                self._meshcat.SetProperty(self._last_keyframe_path, "visible", False, time)
            self._last_keyframe_path = path
        else:
            path = f"{self._prefix}/current"
            self._meshcat.Delete(path)
            self._Send(path, drawing)
        # Only once it was sent: a publish that failed half way is sent again next time.
        self._last_digest = digest

    def _FrameCamera(self, context: Context) -> None:
        """Points the camera at the grid, once it has one (``VisualizerOptions.camera_direction``)."""
        if not self._occupancy_posterior_port.HasValue(context):
            return
        posterior = cast(OccupancyPosteriorMessage, self._occupancy_posterior_port.Eval(context))
        if posterior.grid is None or not np.size(posterior.occupied):
            return
        assert self._camera_direction is not None
        frame_grid(self._meshcat, posterior.grid, self._camera_direction)
        self._camera_framed = True

    def CalcDrawing(self, context: Context) -> BeliefDrawing:
        """What a publish at ``context`` draws (mesh arrays, boxes and labels), without drawing it."""
        vertices = np.zeros((3, 0), order="F")
        faces = np.zeros((3, 0), dtype=np.int32, order="F")
        vertex_colors = np.zeros((3, 0), order="F")
        free_geometry: tuple[np.ndarray, ...] = ()
        if self._occupancy_posterior_port.HasValue(context):
            posterior = cast(OccupancyPosteriorMessage, self._occupancy_posterior_port.Eval(context))
            if np.size(posterior.occupied):
                grid = posterior.grid
                assert grid is not None  # None only in the port's empty model value, which has no cells
                categories = cell_categories(
                    posterior,
                    object_threshold=self._object_threshold,
                    occupied_threshold=self._occupied_threshold,
                    draw_free=self._draw_free,
                )
                num_types = max([np.shape(t)[0] for t in posterior.object_type_cells] + [1])
                vertices, faces, vertex_colors = voxel_surface_mesh(
                    opaque_categories(categories, self._free_style),
                    category_colors(num_types),
                    grid.resolution,
                    grid.origin,
                )
                free_geometry = free_space_geometry(categories, grid.resolution, grid.origin, self._free_style)
        boxes, labels = [], []
        if self._object_posterior_port.HasValue(context):
            boxes, labels = self._ObjectGeometry(
                cast(ObjectPosteriorMessage, self._object_posterior_port.Eval(context))
            )
        return BeliefDrawing(vertices, faces, vertex_colors, boxes, labels, self._free_style, free_geometry)

    def _ObjectGeometry(self, posterior: ObjectPosteriorMessage):
        boxes, labels = [], []
        for i, name in enumerate(posterior.names):
            probabilities = np.asarray(posterior.type_probabilities[i], dtype=np.float64)
            spec = self._specs.get(name)
            types = spec.types if spec is not None else ()
            type_names = [types[t].name if t < len(types) else f"type{t}" for t in range(len(probabilities))]
            object_path = _path_name(name)
            mean_pose = np.asarray(posterior.mean_poses[i], dtype=np.float64)
            top = mean_pose[2]
            for t, probability in enumerate(probabilities[: len(types)]):
                X_WO = pose_to_matrix(_type_mean_pose(posterior, i, t, mean_pose))
                alpha = self._min_box_opacity + (self._max_box_opacity - self._min_box_opacity) * float(probability)
                rgba = (*type_color(t), round(alpha, 4))
                for k, part in enumerate(types[t].parts):
                    X_WB = X_WO @ np.asarray(part.X_OB, dtype=np.float64)
                    top = max(top, float((X_WO[2, :3] @ part_bounding_points(part).T).max()) + X_WO[2, 3])
                    boxes.append((object_path, _path_name(type_names[t]), k, part_shape(part), X_WB, rgba))
            line = 1.6 * self._label_height
            for t, probability in enumerate(probabilities):
                text = f"{float(probability):.2f}"
                X_WL = np.eye(4)
                X_WL[:3, 3] = (mean_pose[0], mean_pose[1], top + 0.02 + line * (len(probabilities) - 1 - t))
                labels.append((object_path, f"{_path_name(type_names[t])}_p{text}", text, X_WL, type_color(t)))
        return boxes, labels

    def _Send(self, path: str, drawing: BeliefDrawing) -> None:
        meshcat = self._meshcat
        if drawing.faces.shape[1]:
            # pydrake's stubs give these arrays a type no numpy array matches (the dtype where the shape goes).
            meshcat.SetTriangleColorMesh(
                f"{path}/voxels",
                drawing.vertices,  # pyright: ignore[reportArgumentType]
                drawing.faces,  # pyright: ignore[reportArgumentType]
                drawing.vertex_colors,  # pyright: ignore[reportArgumentType]
                side=Meshcat.SideOfFaceToRender.kFrontSide,
            )
        send_free_space(meshcat, f"{path}/free", drawing.free_geometry, drawing.free_style, self._free_opacity)
        for object_path, type_path, k, shape, X_WB, rgba in drawing.parts:
            box_path = f"{path}/objects/{object_path}/{type_path}/part{k}"
            draw_part(meshcat, box_path, shape, Rgba(*rgba))
            meshcat.SetTransform(box_path, RigidTransform(RotationMatrix(X_WB[:3, :3]), X_WB[:3, 3]))
        for object_path, label_path, text, X_WL, rgb in drawing.labels:
            start, end = stroke_text_segments(text, self._label_height)
            label = f"{path}/labels/{object_path}/{label_path}"
            # The stubs' array type again (see SetTriangleColorMesh above).
            meshcat.SetLineSegments(label, start, end, 2.0, Rgba(*rgb, 1.0))  # pyright: ignore[reportArgumentType]
            meshcat.SetTransform(label, RigidTransform(X_WL[:3, 3]))  # pyright: ignore[reportArgumentType, reportCallIssue]


def _type_mean_pose(posterior: ObjectPosteriorMessage, i: int, t: int, fallback: np.ndarray) -> np.ndarray:
    """Mean pose of object i's type t: the message's ``type_mean_poses`` (BeliefFusion gives them), else
    the weighted circular mean of that type's samples; ``fallback`` when it has none."""
    if posterior.type_mean_poses is not None:
        return np.asarray(posterior.type_mean_poses[i][t], dtype=np.float64)
    poses = np.asarray(posterior.sample_poses[i], dtype=np.float64).reshape(-1, 4)
    types = np.asarray(posterior.sample_types[i]).reshape(-1)
    weights = np.asarray(posterior.sample_weights[i], dtype=np.float64).reshape(-1)
    if types.shape[0] != poses.shape[0] or weights.shape[0] != poses.shape[0]:
        return fallback
    return type_mean_poses(poses, types, weights, np.tile(fallback, (t + 1, 1)))[t]


def _empty_occupancy_posterior() -> OccupancyPosteriorMessage:
    """Model value of the ``occupancy_posterior`` port (an empty grid: draws nothing)."""
    empty = np.zeros((0, 0, 0))
    return OccupancyPosteriorMessage(
        grid=None,
        occupied=empty,
        object_cells=np.zeros((0, 0, 0, 0), dtype=np.float32),
        object_type_cells=[],
        robot_cells=empty.astype(bool),
        observed=empty.astype(bool),
        grid_probabilities=empty,
    )


def _empty_object_posterior() -> ObjectPosteriorMessage:
    """Model value of the ``object_posterior`` port (no objects)."""
    return ObjectPosteriorMessage(
        names=(), type_probabilities=[], sample_poses=[], sample_types=[], sample_weights=[], mean_poses=[]
    )


__all__ = [
    "FIRST_TYPE",
    "FREE_COLOR",
    "HIDDEN",
    "OBSERVED_FREE",
    "OBSERVED_OCCUPIED",
    "OCCUPIED_COLOR",
    "ROBOT",
    "ROBOT_COLOR",
    "TYPE_COLORS",
    "BeliefDrawing",
    "MeshcatBeliefVisualizer",
    "category_colors",
    "cell_categories",
    "stroke_text_segments",
    "type_color",
    "voxel_surface_mesh",
]
