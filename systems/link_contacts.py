"""Link contacts as contact sets: the cells a touching robot body may have touched, minus the cells known free.

A :class:`~drake_belief.systems.ContactSensor` in ``mode="link"`` reports
which robot bodies touch something (a
:class:`~drake_belief.systems.messages.ContactBodiesMessage`), as a
joint-torque observer knows it: the link, not the point on it. The
:class:`~drake_belief.systems.OccupancyGridFilter` turns each such report into
a **contact set** (``drake_belief.fuse(..., contact_sets=...)``: at least one
of its cells is occupied), by the rule of docs/design.md, "Link contacts":

1. the cells the body's collision geometry may touch at the update: those
   whose centre lies within (sqrt(3)/2)·resolution + ``padding`` of the
   body's geometries (:func:`cells_near`), so any cell the geometry dilated
   by ``padding`` reaches into counts (the padding covers the robot model's
   error and the time between the touch and the update);
2. minus the cells known free: those at which the grid's fusion probability
   (:meth:`~drake_belief.grid.OccupancyGrid.fusion_probabilities`, swept cells
   at the grid's ``swept_occupancy``) is below ``free_threshold``. The
   default threshold (0.01) is below any camera-observed cell's probability
   under OctoMap's clamp (0.12), so only swept cells (wholly inside the robot
   in a contact-free interval: the thing touched cannot be in them) are taken
   out, never cells the camera saw free, whose evidence may be wrong near a
   surface. Should every cell be known free (the evidence disagrees), the set
   keeps all of step 1's cells: then the free evidence, not the contact, is
   what fusion finds wrong.

Several bodies in contact at one update give one set each. The filter keeps
the sets (:func:`add_contact_set`): a set that another kept set is a subset
of says nothing more (some cell of the smaller one is occupied, so one of the
larger's is), so it is not kept, and a new set drops the kept sets it is a
subset of; identical reports at successive updates (an arm held at its
contact) therefore leave one set. At every update the kept sets lose the cells
that have become known free since (:func:`prune_contact_sets`: objects are
static, so a cell the arm sweeps after the contact did not hold what it
touched).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import GeometryId, QueryObject
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from drake_belief.contact_sets import stuff_probabilities
from drake_belief.errors import InvalidSensorDataError
from drake_belief.grid import OccupancyGrid
from drake_belief.systems.messages import ContactBodiesMessage
from drake_belief.systems.robot_geometry import geometry_aabbs_W, points_within_distance
from drake_belief.voxel_grid import VoxelGrid

_SQRT3_2 = float(np.sqrt(3.0) / 2.0)


def body_geometries(
    plant: MultibodyPlant, robot_model_instances: Sequence[ModelInstanceIndex]
) -> dict[int, tuple[GeometryId, ...]]:
    """Every robot body's index (an int) and its collision geometries (bodies without any included)."""
    result = {}
    for instance in robot_model_instances:
        for body_index in plant.GetBodyIndices(instance):
            body = plant.get_body(body_index)
            result[int(body_index)] = tuple(plant.GetCollisionGeometriesForBody(body))
    return result


def cells_near(
    query_object: QueryObject, grid: VoxelGrid, geometry_ids: Sequence[GeometryId], distance: float
) -> np.ndarray:
    """Sorted flat indices of the cells whose centre's signed distance to the geometries is at most ``distance``.

    Only the cells whose centres lie in some geometry's bounding box grown by
    ``distance`` are examined; the answer equals Drake's point signed distance
    queried at every cell centre (:func:`~drake_belief.systems.robot_geometry.points_within_distance`).
    """
    if not len(geometry_ids):
        return np.zeros(0, dtype=np.int64)
    lower, upper = geometry_aabbs_W(query_object, geometry_ids)
    reach = max(float(distance), 0.0)
    candidate = np.zeros(grid.shape, dtype=bool)
    for g in range(lower.shape[0]):
        low = np.maximum(lower[g] - reach, grid.origin)
        high = np.minimum(upper[g] + reach, grid.upper)
        begin, end = grid.index_range_of_box(low, high)
        if np.all(end > begin):
            candidate[begin[0] : end[0], begin[1] : end[1], begin[2] : end[2]] = True
    flat = np.flatnonzero(candidate.reshape(-1))
    if flat.size == 0:
        return flat.astype(np.int64)
    near = points_within_distance(query_object, list(geometry_ids), grid.flat_cell_center(flat), float(distance))
    return flat[near].astype(np.int64)


def link_contact_set(
    query_object: QueryObject,
    occupancy: OccupancyGrid,
    geometry_ids: Sequence[GeometryId],
    *,
    padding: float,
    free_threshold: float,
) -> np.ndarray:
    """One body's contact set (sorted flat indices, read-only) by the module docstring's rule.

    Empty only when the body's padded geometry reaches no cell of the grid
    (the contact is outside it: no evidence about the grid).
    """
    grid = occupancy.grid
    touched = cells_near(query_object, grid, geometry_ids, _SQRT3_2 * grid.resolution + padding)
    if touched.size:
        unknown = occupancy.fusion_probabilities().reshape(-1)[touched] >= free_threshold
        if np.any(unknown):
            touched = touched[unknown]
    touched.setflags(write=False)
    return touched


def add_contact_set(sets: tuple[np.ndarray, ...], new: np.ndarray) -> tuple[np.ndarray, ...]:
    """The kept sets after ``new`` (sorted flat indices): unchanged when a kept set is a subset of it, else
    ``new`` appended and the kept sets that contain it dropped (module docstring)."""
    if new.size == 0:
        return sets
    for kept in sets:
        if np.isin(kept, new, assume_unique=True).all():
            return sets
    others = tuple(kept for kept in sets if not np.isin(new, kept, assume_unique=True).all())
    return (*others, new)


def prune_contact_sets(
    sets: tuple[np.ndarray, ...], occupancy: OccupancyGrid, free_threshold: float
) -> tuple[np.ndarray, ...]:
    """The kept sets without the cells now known free (fusion probability below ``free_threshold``).

    Objects are static, so a cell found free after the contact (the arm swept
    it on the way back) could not have held what was touched: it leaves the
    set, by the rule that made the set (module docstring, step 2). A set whose
    every cell is now known free keeps them all (the evidence disagrees; fusion
    weighs it). The result is rebuilt with :func:`add_contact_set`, so no kept
    set contains another. Unchanged sets are the same arrays.
    """
    if not sets:
        return sets
    pruned: tuple[np.ndarray, ...] = ()
    changed = False
    for kept in sets:
        unknown = stuff_probabilities(occupancy, kept) >= free_threshold  # the fusion probabilities there
        if np.any(unknown) and not np.all(unknown):
            kept = kept[unknown]
            kept.setflags(write=False)
            changed = True
        pruned = add_contact_set(pruned, kept)
    return pruned if changed else sets


def read_contact_bodies(value: object, bodies: dict[int, tuple[GeometryId, ...]], owner: str) -> tuple[int, ...]:
    """The body indices of a ``contact_bodies`` value, checked (the message names ``owner``'s port).

    Raises:
        InvalidSensorDataError: not a ContactBodiesMessage, indices that are not
            distinct integers, names of another length, or a body that is not
            one of the robot's.
    """
    where = f"{owner} input 'contact_bodies'"
    if not isinstance(value, ContactBodiesMessage):
        raise InvalidSensorDataError(f"{where} must be a ContactBodiesMessage, got {type(value).__name__}")
    indices = value.body_indices
    if not isinstance(indices, (tuple, list)) or not all(
        isinstance(i, (int, np.integer)) and not isinstance(i, (bool, np.bool_)) for i in indices
    ):
        raise InvalidSensorDataError(f"{where}: body_indices must be a tuple of ints, got {indices!r}")
    if len(set(int(i) for i in indices)) != len(indices):
        raise InvalidSensorDataError(f"{where}: body_indices has repeated bodies: {list(indices)}")
    if not isinstance(value.body_names, (tuple, list)) or len(value.body_names) != len(indices):
        raise InvalidSensorDataError(
            f"{where}: {len(indices)} body_indices but body_names {value.body_names!r} (one name per body)"
        )
    unknown = [int(i) for i in indices if int(i) not in bodies]
    if unknown:
        raise InvalidSensorDataError(f"{where}: bodies {unknown} are not the robot's (its bodies are {sorted(bodies)})")
    return tuple(int(i) for i in indices)


__all__ = [
    "add_contact_set",
    "body_geometries",
    "cells_near",
    "link_contact_set",
    "prune_contact_sets",
    "read_contact_bodies",
]
