"""The toy-train scenario's actions and their expected gains: look on, move the board, or sweep.

The train-specific wiring of the library's rule
(:func:`drake_belief.systems.actions.choose_action`, information gain per
second): which cells each action would tell about, and with which outcome.
"""

from __future__ import annotations

import numpy as np

from drake_belief import _raycast
from drake_belief.planning import expected_information_gain
from drake_belief.posterior import Posterior
from drake_belief.systems.actions import ActionChoice, choose_action, key_coverage
from drake_belief.systems.messages import OccupancyMessage
from drake_belief.systems.scenes import train as train_scene
from drake_belief.systems.scenes.train_sweep import TrainSweep, type_key
from drake_belief.voxel_grid import VoxelGrid

# The "look" action (and the "none" strategy) looks on this long (s).
LOOK_DURATION = 2.0


def blocked_sight_lines(grid: VoxelGrid, eye, cells: np.ndarray, blocking: np.ndarray) -> np.ndarray:
    """(len(cells),) bool: does the segment from ``eye`` to each cell's centre cross a ``blocking`` cell?

    The segment's cells are the sensor integration's exact voxel traversal
    (Amanatides and Woo, OctoMap's ``computeRayKeys``, clipped to the grid): the
    cells a ray from ``eye`` to the centre crosses before the cell itself. The
    cell itself never blocks its own line.

    Args:
        grid: the grid.
        eye: (3,) the sight lines' common start, in the world frame (inside the grid or not).
        cells: flat indices of the target cells.
        blocking: flat bool mask (num_cells,) of the cells that block a line.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1)
    blocking = np.asarray(blocking, dtype=bool).reshape(-1)
    blocked = np.zeros(cells.shape[0], dtype=bool)
    if cells.size == 0:
        return blocked
    origin = grid.to_units(np.asarray(eye, dtype=float).reshape(1, 3))[0]
    ends = grid.to_units(grid.flat_cell_center(cells))
    shape = np.asarray(grid.shape, dtype=np.int64)
    marks = np.zeros(grid.num_cells, dtype=np.uint8)
    dirty = _raycast.dirty_flags(grid.num_cells)
    cut = np.ones(1, dtype=np.bool_)  # the end cell is the target, not a hit
    ray = np.zeros(1, dtype=np.int64)
    for k in range(cells.shape[0]):
        _, crossed = _raycast.mark_scan(origin, ends[k : k + 1], cut, ray, shape, marks, dirty)
        crossed = crossed[crossed != cells[k]]
        blocked[k] = bool(blocking[crossed].any())
    return blocked


def revealed_cells(grid: VoxelGrid, train_pose: tuple[float, float, float], occupancy: OccupancyMessage) -> np.ndarray:
    """Flat cells the camera would see once the board is gone: unobserved cells whose sight line crosses the board.

    A cell counts when the segment from the camera to its centre passes through
    the board's rectangle (at its current place) and, past the board, through no
    cell that the grid holds occupied (p_j >= 0.5, e.g. the engine's visible
    face): :func:`blocked_sight_lines`, the sensor integration's exact traversal.
    The board's own cells (it stands in the grid's last row) do not block: it is
    what moves away.

    Args:
        grid: the train scene's grid.
        train_pose: the train's (x, y, yaw) (the board's edge follows it).
        occupancy: the occupancy message fusion is given.
    """
    eye = np.asarray(train_scene.CAMERA_EYE)
    centres = grid.cell_centers().reshape(-1, 3)
    observed = np.asarray(occupancy.occupancy.observed).reshape(-1)
    probabilities = occupancy.occupancy.probabilities().reshape(-1)
    candidates = np.flatnonzero(~observed)
    edge = train_scene.board_edge_y(train_pose)
    fraction = (eye[0] - train_scene.BOARD_X) / (eye[0] - centres[candidates, 0])
    at_board = eye + fraction[:, None] * (centres[candidates] - eye)
    behind = (fraction > 0) & (fraction < 1)
    in_board = (
        behind
        & (at_board[:, 1] >= edge)
        & (at_board[:, 1] <= edge + train_scene.BOARD_SIZE[1])
        & (at_board[:, 2] <= train_scene.BOARD_SIZE[2])
    )
    candidates = candidates[in_board]
    past_board = centres[:, 0] < train_scene.BOARD_X - 0.5 * train_scene.BOARD_SIZE[0] - grid.resolution
    blocking = observed & (probabilities >= 0.5) & past_board
    return candidates[~blocked_sight_lines(grid, eye, candidates, blocking)]


def sweep_stuff_cells(posterior) -> np.ndarray:
    """Where the sweep's contact may come from stuff: cells observed (or swept) with p_j >= 0.5.

    The reading :func:`~drake_belief.systems.sweep.plan_disambiguating_sweep`
    uses (its ``stuff_threshold``): the board and the engine's seen face count,
    cells seen free and the unobserved shadow do not (counted at the prior, the
    shadow's hundreds of cells would make contact with *something* all but certain).
    """
    known = posterior.observed | posterior.swept
    return known & (posterior.evidence_probabilities() >= 0.5)


def choose_train_action(
    posterior: Posterior,
    occupancy: OccupancyMessage,
    sweep: TrainSweep | None,
    *,
    board_speed: float,
    train_pose: tuple[float, float, float],
) -> ActionChoice:
    """Expected information gain per second of each action (look on, move the board, sweep): the best one.

    The rule is the library's :func:`~drake_belief.systems.actions.choose_action`;
    every gain is the library's :func:`~drake_belief.expected_information_gain`
    of the type (:func:`~drake_belief.systems.scenes.train_sweep.type_key`) for a
    binary outcome over a cell set:

    - look: the cells the camera sees now are observed already, so looking on
      reveals nothing new: gain 0 over ``LOOK_DURATION``.
    - board: the cells the camera would see with the board gone
      (:func:`revealed_cells`) where the types disagree (their coverage differs by
      5% or more), outcome "the train is seen there or not", with
      ``stuff_cells`` an empty mask (stuff counts nowhere: the camera sees each
      cell and tells the train from other stuff, so only the train's
      footprint decides the outcome), over the board's travel time.
    - sweep: the cells wholly inside the arm along the planned sweep, outcome
      contact or not, stuff counted in :func:`sweep_stuff_cells` (as the planner
      does: the arm cannot tell the train from stuff), over the sweep's duration.

    Args:
        posterior: the fused posterior.
        occupancy: the occupancy message fusion is given (what the camera saw).
        sweep: the planned sweep, or None to leave the sweep out.
        board_speed: the board's speed (m/s).
        train_pose: the train's (x, y, yaw) (the board's edge follows it).
    """
    gains, durations, notes = {"look": 0.0}, {"look": LOOK_DURATION}, {}
    coverage = key_coverage(posterior, 0, type_key, [0, 1])
    both_types = len({type_key(label) for label in posterior.objects[0].labels}) == 2
    disagree = np.flatnonzero(np.abs(coverage[1] - coverage[0]) >= 0.05) if both_types else np.zeros(0, np.int64)
    revealed = np.intersect1d(revealed_cells(posterior.grid, train_pose, occupancy), disagree)
    no_stuff = np.zeros(posterior.grid.shape, dtype=bool)
    gains["board"] = expected_information_gain(posterior, revealed, 0, type_key, stuff_cells=no_stuff)
    durations["board"] = train_scene.BOARD_TRAVEL / board_speed
    notes["board"] = f" ({revealed.size} revealed cells where the types disagree)"
    if sweep is not None:
        stuff = sweep_stuff_cells(posterior)
        gains["sweep"] = expected_information_gain(posterior, sweep.swept_cells, 0, type_key, stuff_cells=stuff)
        durations["sweep"] = sweep.figures["duration"]
        notes["sweep"] = (
            f" ({sweep.swept_cells.size} cells inside the arm, "
            f"{int(np.count_nonzero(stuff.reshape(-1)[sweep.swept_cells]))} of them seen occupied)"
        )
    return choose_action(gains, durations, fallback="look", notes=notes)


__all__ = ["LOOK_DURATION", "blocked_sight_lines", "choose_train_action", "revealed_cells", "sweep_stuff_cells"]
