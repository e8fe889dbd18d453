"""A hand as a sweeping tool: its "pointing down" orientation and the cells a capsule sweeps.

Every sweep and reach of the examples and scenes holds the hand pointing down
(its z axis, the approach direction, along the world's -z); :func:`hand_rotation`
is that orientation, turned about the world's z axis by a yaw. :func:`capsule_swept_cells`
is the fast geometric prediction of the cells a hand pass holds wholly inside
the hand (or touches), from a capsule the caller gives (the Panda hand's is
``PANDA_HAND_RADIUS`` and ``PANDA_HAND_HALF_SEGMENT`` in
:mod:`drake_belief.systems.scenes.panda`).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RotationMatrix

from drake_belief.errors import InvalidParameterError
from drake_belief.voxel_grid import VoxelGrid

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


def capsule_swept_cells(
    grid: VoxelGrid,
    centres: np.ndarray,
    axis: np.ndarray,
    *,
    radius: float,
    half_segment: float,
    touched: bool = False,
) -> np.ndarray:
    """Flat indices of cells wholly inside (or, with ``touched``, touched by) a capsule at some centre.

    A cell is wholly inside when its centre lies within radius - (sqrt(3)/2)·resolution
    of the capsule's segment (the test the occupancy filter uses, on the capsule alone),
    and may be touched when it lies within radius + (sqrt(3)/2)·resolution.

    Args:
        grid: the grid.
        centres: (K, 3) capsule centres in the world frame.
        axis: (3,) unit vector of the capsule's axis (for a hand, its finger-to-finger axis) in the world frame.
        radius: the capsule's radius (m).
        half_segment: half the length of its segment, from its centre to either ball's centre (m).
        touched: count the cells the capsule may touch instead of those wholly inside.

    Raises:
        InvalidParameterError: ``centres`` is not (K, 3) finite, ``axis`` not a finite unit 3-vector, a
            ``radius`` that is not positive and finite, or a ``half_segment`` that is negative or not finite.
    """
    centres = np.asarray(centres, dtype=float)
    axis = np.asarray(axis, dtype=float)
    if centres.ndim != 2 or centres.shape[1] != 3 or not np.isfinite(centres).all():
        raise InvalidParameterError(f"centres must be a finite (K, 3) array, got shape {centres.shape}")
    if axis.shape != (3,) or not np.isfinite(axis).all() or abs(np.linalg.norm(axis) - 1.0) > 1e-6:
        raise InvalidParameterError(f"axis must be a finite unit 3-vector, got {axis.tolist()}")
    for value, name, low in ((radius, "radius", 0.0), (half_segment, "half_segment", None)):
        number = float(value) if isinstance(value, (int, float, np.floating, np.integer)) else math.nan
        if isinstance(value, bool) or not math.isfinite(number) or number < 0.0 or (low is not None and number <= low):
            kind = "positive and finite" if low is not None else "non-negative and finite"
            raise InvalidParameterError(f"{name} must be {kind}, got {value!r}")
    half = float(half_segment)
    centres_cells = grid.cell_centers().reshape(-1, 3)
    half_diagonal = 0.5 * math.sqrt(3.0) * grid.resolution
    inner = float(radius) + half_diagonal if touched else float(radius) - half_diagonal
    inside = np.zeros(grid.num_cells, dtype=bool)
    for centre in centres:
        rel = centres_cells - centre
        along = np.clip(rel @ axis, -half, half)
        distance = np.linalg.norm(rel - along[:, None] * axis[None, :], axis=1)
        inside |= distance <= inner
    return np.flatnonzero(inside)


__all__ = [
    "capsule_swept_cells",
    "hand_rotation",
]
