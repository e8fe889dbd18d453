"""A small Meshcat replay of the belief: each cell drawn once per stretch of time it keeps its colour."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat

from drake_belief.errors import InvalidTypeError
from drake_belief.systems import voxel_view
from drake_belief.systems.options import VisualizerOptions, check_options
from drake_belief.voxel_grid import VoxelGrid

# The recorder's Meshcat path when neither ``prefix`` nor ``options.prefix`` names one.
DEFAULT_REPLAY_PREFIX = "/belief_replay"


class BeliefReplayRecorder:
    """A small Meshcat replay of the belief: every cell drawn once per stretch of time it keeps its colour.

    MeshcatBeliefVisualizer's replay keeps one whole voxel mesh per drawn frame
    (a replay of a few seconds runs to tens of MB). Here each cell's colour
    (:func:`~drake_belief.systems.voxel_view.cell_categories`) is recorded at
    every frame; a cell's history splits into runs of one colour, and the runs
    that start and end at the same frames share one mesh, visible from the
    run's start to its end (Meshcat animates visibility, not geometry). A cell
    that keeps its colour is drawn once, so the page grows with what changes,
    not with the number of frames. The page opens on the last frame (every
    mesh's visibility is also set to its final value).

    It draws as the visualiser does with the same ``options``
    (:class:`~drake_belief.systems.VisualizerOptions`: the thresholds,
    ``draw_free``, ``free_style`` and ``free_opacity``; by default observed
    free space is a translucent yellow surface, so the object, occupied and
    robot cells inside it show), and :meth:`send` points the camera at the grid
    from ``options.camera_direction`` (by default from above at three quarters,
    outside the grid; None keeps the Meshcat's camera). ``publish_period`` is
    not used.

    Args:
        meshcat: the Meshcat to draw in (recording).
        grid: the grid of the posteriors that :meth:`add` is given.
        num_types: object types (one colour each).
        prefix: the Meshcat path; None: ``options.prefix``, else ``"/belief_replay"``.
        options: a VisualizerOptions; None: the defaults.

    Raises:
        InvalidTypeError: ``meshcat`` is not a Meshcat or ``grid`` not a VoxelGrid.
        InvalidParameterError: ``options`` that are not a VisualizerOptions.
    """

    def __init__(
        self,
        meshcat: Meshcat,
        grid: VoxelGrid,
        num_types: int,
        *,
        prefix: str | None = None,
        options: VisualizerOptions | None = None,
    ):
        if not isinstance(meshcat, Meshcat):
            raise InvalidTypeError(f"meshcat must be a pydrake.geometry.Meshcat, got {type(meshcat).__name__}")
        if not isinstance(grid, VoxelGrid):
            raise InvalidTypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
        self._options = check_options(options, VisualizerOptions, "BeliefReplayRecorder options")
        self._meshcat = meshcat
        self._grid = grid
        if prefix is None:
            prefix = DEFAULT_REPLAY_PREFIX if self._options.prefix is None else self._options.prefix
        self._prefix = "/" + str(prefix).strip("/")
        self._palette = voxel_view.category_colors(num_types)
        self.times: list[float] = []
        self.frames: list[np.ndarray] = []
        self.num_meshes = 0

    @property
    def options(self) -> VisualizerOptions:
        return self._options

    def add(self, time_s: float, occupancy_posterior) -> None:
        """Records the colours at ``time_s`` (a frame equal to the last one is skipped)."""
        options = self._options
        categories = voxel_view.cell_categories(
            occupancy_posterior,
            object_threshold=options.object_threshold,
            occupied_threshold=options.occupied_threshold,
            draw_free=options.draw_free,
        ).reshape(-1)
        if self.frames and np.array_equal(categories, self.frames[-1]):
            return
        self.times.append(float(time_s))
        self.frames.append(categories)

    def runs(self) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
        """(first frame, frame after the last) -> (flat cells, their category) of every drawn run."""
        history = np.stack(self.frames)  # (K, N)
        count = history.shape[0]
        starts = np.ones_like(history, dtype=bool)
        starts[1:] = history[1:] != history[:-1]
        groups: dict[tuple[int, int], list] = {}
        for cell in np.flatnonzero((history > 0).any(axis=0)):
            begins = np.flatnonzero(starts[:, cell])
            ends = np.append(begins[1:], count)
            for begin, end in zip(begins, ends):
                category = history[begin, cell]
                if category > 0:
                    groups.setdefault((int(begin), int(end)), []).append((cell, category))
        return {key: (np.array([c for c, _ in v]), np.array([k for _, k in v])) for key, v in groups.items()}

    def send(self) -> None:
        """Draws the runs into the Meshcat (call while it records, before PublishRecording) and frames the grid."""
        meshcat = self._meshcat
        options = self._options
        grid = self._grid
        if options.camera_direction is not None:
            voxel_view.frame_grid(meshcat, grid, options.camera_direction)
        count = len(self.frames)
        for (begin, end), (cells, categories) in sorted(self.runs().items()):
            drawn = np.zeros(grid.num_cells, dtype=np.int16)
            drawn[cells] = categories
            drawn = drawn.reshape(grid.shape)
            path = f"{self._prefix}/run_{begin:03d}_{end:03d}"
            vertices, faces, colors = voxel_view.voxel_surface_mesh(
                voxel_view.opaque_categories(drawn, options.free_style),
                self._palette,
                grid.resolution,
                tuple(grid.origin),
            )
            if faces.shape[1]:
                # pydrake's stubs type the arrays as ndarray[float64, ...] (the dtype as the shape), which no
                # array matches.
                meshcat.SetTriangleColorMesh(
                    f"{path}/voxels",
                    vertices,  # pyright: ignore[reportArgumentType]
                    faces,  # pyright: ignore[reportArgumentType]
                    colors,  # pyright: ignore[reportArgumentType]
                    side=Meshcat.SideOfFaceToRender.kFrontSide,
                )
            free = voxel_view.free_space_geometry(drawn, grid.resolution, tuple(grid.origin), options.free_style)
            voxel_view.send_free_space(meshcat, f"{path}/free", free, options.free_style, options.free_opacity)
            meshcat.SetProperty(path, "visible", begin == 0, 0.0)
            if begin > 0:
                meshcat.SetProperty(path, "visible", True, self.times[begin])
            if end < count:
                meshcat.SetProperty(path, "visible", False, self.times[end])
            self.num_meshes += 1


__all__ = ["DEFAULT_REPLAY_PREFIX", "BeliefReplayRecorder"]
