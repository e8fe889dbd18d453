"""The Panda hand as a sweeping tool: its "pointing down" orientation and the cells its capsule sweeps.

Every sweep and reach of the examples and scenes holds the hand pointing down
(its z axis along the world's -z); :func:`hand_rotation` is that orientation,
turned about the world's z axis by a yaw. :func:`capsule_swept_cells` is the
fast geometric prediction of the cells a hand pass holds wholly inside the
hand (or touches), from the hand's collision capsule alone.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RotationMatrix

from drake_belief.errors import InvalidParameterError
from drake_belief.voxel_grid import VoxelGrid

# The hand of panda_collision.urdf: a capsule along the hand frame's y axis,
# HAND_CAPSULE_OFFSET below the frame's origin (towards the fingers), radius
# HAND_RADIUS, HAND_HALF_LENGTH from its centre to either end; the fingertips are
# HAND_FINGERTIP_DEPTH below the origin.
HAND_CAPSULE_OFFSET = 0.03
HAND_RADIUS = 0.05
HAND_HALF_LENGTH = 0.125
HAND_HALF_SEGMENT = HAND_HALF_LENGTH - HAND_RADIUS
HAND_FINGERTIP_DEPTH = 0.118

# Hand pointing down, its finger-to-finger (y) axis along the world's y.
_R_WHAND_DOWN = np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])


def hand_rotation(yaw: float = 0.0) -> RotationMatrix:
    """R_WHand of a hand pointing down, its finger-to-finger (y) axis at ``yaw`` from the world's y axis.

    ``hand_rotation(0)`` has the hand's y axis along the world's +y;
    ``hand_rotation(-pi / 2)`` along the world's +x.

    Raises:
        InvalidParameterError: ``yaw`` is not a finite number.
    """
    if isinstance(yaw, bool) or not isinstance(yaw, (int, float, np.floating, np.integer)) or not math.isfinite(yaw):
        raise InvalidParameterError(f"yaw must be a finite number of radians, got {yaw!r}")
    if yaw == 0.0:
        return RotationMatrix(_R_WHAND_DOWN)
    return RotationMatrix.MakeZRotation(float(yaw)).multiply(RotationMatrix(_R_WHAND_DOWN))


def capsule_swept_cells(grid: VoxelGrid, centres: np.ndarray, axis: np.ndarray, *, touched: bool = False) -> np.ndarray:
    """Flat indices of cells wholly inside (or, with ``touched``, touched by) the hand's capsule at some centre.

    A cell is wholly inside when its centre lies within radius - (sqrt(3)/2)·resolution
    of the capsule's segment (the test the occupancy filter uses, on the hand alone),
    and may be touched when it lies within radius + (sqrt(3)/2)·resolution.

    Args:
        grid: the grid.
        centres: (K, 3) capsule centres in the world frame.
        axis: (3,) unit vector of the capsule's axis (the hand's y axis) in the world frame.
        touched: count the cells the capsule may touch instead of those wholly inside.

    Raises:
        InvalidParameterError: ``centres`` is not (K, 3) finite, or ``axis`` not a finite unit 3-vector.
    """
    centres = np.asarray(centres, dtype=float)
    axis = np.asarray(axis, dtype=float)
    if centres.ndim != 2 or centres.shape[1] != 3 or not np.isfinite(centres).all():
        raise InvalidParameterError(f"centres must be a finite (K, 3) array, got shape {centres.shape}")
    if axis.shape != (3,) or not np.isfinite(axis).all() or abs(np.linalg.norm(axis) - 1.0) > 1e-6:
        raise InvalidParameterError(f"axis must be a finite unit 3-vector, got {axis.tolist()}")
    centres_cells = grid.cell_centers().reshape(-1, 3)
    half_diagonal = 0.5 * math.sqrt(3.0) * grid.resolution
    inner = HAND_RADIUS + half_diagonal if touched else HAND_RADIUS - half_diagonal
    inside = np.zeros(grid.num_cells, dtype=bool)
    for centre in centres:
        rel = centres_cells - centre
        along = np.clip(rel @ axis, -HAND_HALF_SEGMENT, HAND_HALF_SEGMENT)
        distance = np.linalg.norm(rel - along[:, None] * axis[None, :], axis=1)
        inside |= distance <= inner
    return np.flatnonzero(inside)


__all__ = [
    "HAND_CAPSULE_OFFSET",
    "HAND_FINGERTIP_DEPTH",
    "HAND_HALF_LENGTH",
    "HAND_HALF_SEGMENT",
    "HAND_RADIUS",
    "capsule_swept_cells",
    "hand_rotation",
]
