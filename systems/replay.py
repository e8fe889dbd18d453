"""A small Meshcat replay of the belief: each cell drawn once per stretch of time it keeps its colour."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat

from drake_belief.systems import visualizer
from drake_belief.voxel_grid import VoxelGrid


class BeliefReplayRecorder:
    """A small Meshcat replay of the belief: every cell drawn once per stretch of time it keeps its colour.

    MeshcatBeliefVisualizer's replay keeps one whole voxel mesh per drawn frame
    (a replay of a few seconds runs to tens of MB). Here each cell's colour
    (the visualiser's :func:`~drake_belief.systems.visualizer.cell_categories`)
    is recorded at every frame; a cell's history splits into runs of one colour,
    and the runs that start and end at the same frames share one mesh, visible
    from the run's start to its end (Meshcat animates visibility, not geometry).
    A cell that keeps its colour is drawn once, so the page grows with what
    changes, not with the number of frames. The page opens on the last frame
    (every mesh's visibility is also set to its final value).
    """

    def __init__(self, meshcat: Meshcat, grid: VoxelGrid, num_types: int, *, prefix: str = "/belief_replay"):
        self._meshcat = meshcat
        self._grid = grid
        self._prefix = prefix
        self._palette = visualizer.category_colors(num_types)
        self.times: list[float] = []
        self.frames: list[np.ndarray] = []
        self.num_meshes = 0

    def add(self, time_s: float, occupancy_posterior) -> None:
        """Records the colours at ``time_s`` (a frame equal to the last one is skipped)."""
        categories = visualizer.cell_categories(occupancy_posterior).reshape(-1)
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
        """Draws the runs into the Meshcat (call while it records, before PublishRecording)."""
        meshcat = self._meshcat
        count = len(self.frames)
        for (begin, end), (cells, categories) in sorted(self.runs().items()):
            drawn = np.zeros(self._grid.num_cells, dtype=np.int16)
            drawn[cells] = categories
            vertices, faces, colors = visualizer.voxel_surface_mesh(
                drawn.reshape(self._grid.shape), self._palette, self._grid.resolution, tuple(self._grid.origin)
            )
            path = f"{self._prefix}/run_{begin:03d}_{end:03d}"
            # pydrake's stubs type the arrays as ndarray[float64, ...] (the dtype as the shape), which no array matches.
            meshcat.SetTriangleColorMesh(
                f"{path}/voxels",
                vertices,  # pyright: ignore[reportArgumentType]
                faces,  # pyright: ignore[reportArgumentType]
                colors,  # pyright: ignore[reportArgumentType]
                side=Meshcat.SideOfFaceToRender.kFrontSide,
            )
            meshcat.SetProperty(path, "visible", begin == 0, 0.0)
            if begin > 0:
                meshcat.SetProperty(path, "visible", True, self.times[begin])
            if end < count:
                meshcat.SetProperty(path, "visible", False, self.times[end])
            self.num_meshes += 1


__all__ = ["BeliefReplayRecorder"]
