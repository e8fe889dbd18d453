"""Known static geometry (a table, walls) for the occupancy filter: what the camera sees of it is not evidence.

A geometry given as static is known, not believed: it is already in the
planner's model, and an object cannot be inside it. So the occupancy filter
(``OccupancyGridFilter(..., static_geometry=...)``, ``AddBeliefStack``'s
``static_geometry``):

- takes a depth point (or point-cloud point) within ``static_margin`` of the
  static geometry as a return on known geometry: its ray still carves free
  space up to the point, but it puts no occupied evidence anywhere (the grid's
  ``free_only`` rays; a rendered table top a few millimetres above its true
  height marks no cell occupied);
- marks the cells wholly inside the static geometry (centre at signed
  distance at most -(sqrt(3)/2)·resolution, as for the robot) as swept at
  every update: fusion gives them the grid's ``swept_occupancy`` (about
  nothing there), so they are neither unknown nor obstacles in the belief and
  no object hypothesis fits inside them. A contact there is evidence as
  anywhere (it un-sweeps the cells near it until the next update).

The geometry is named by GeometryIds, model instances or bodies (their
collision geometries).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.geometry import GeometryId, QueryObject
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex, RigidBody

from drake_belief import _shape_distance
from drake_belief.errors import InvalidParameterError
from drake_belief.systems.robot_geometry import (
    cells_inside,
    geometry_snapshot,
    points_within_distance,
    primitive_shape,
)
from drake_belief.voxel_grid import VoxelGrid

__all__ = ["StaticGeometry", "static_geometry_ids"]


def static_geometry_ids(plant: MultibodyPlant, items: Sequence[object]) -> list[GeometryId]:
    """The collision GeometryIds of ``items``: GeometryIds, ModelInstanceIndex (every body's) or RigidBody.

    Raises:
        InvalidParameterError: an item of another kind, a model instance the
            plant does not have, a GeometryId that is not a collision geometry
            of the plant, a body of another plant, or no collision geometry at all
            (each named in the message).
    """
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence):
        raise InvalidParameterError(
            f"static_geometry must be a sequence of GeometryId, ModelInstanceIndex or RigidBody, got {items!r}"
        )
    if not items:
        return []
    if not plant.geometry_source_is_registered():
        raise InvalidParameterError("static_geometry needs a plant registered with a SceneGraph")
    collision: dict[GeometryId, None] = {}
    for index in range(plant.num_bodies()):
        for geometry_id in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(index))):
            collision[geometry_id] = None
    ids: dict[GeometryId, None] = {}
    for k, item in enumerate(items):
        if isinstance(item, GeometryId):
            if item not in collision:
                raise InvalidParameterError(
                    f"static_geometry[{k}] = {item!r} is not a collision geometry of the plant's bodies"
                )
            ids[item] = None
        elif isinstance(item, ModelInstanceIndex):
            if not 0 <= int(item) < plant.num_model_instances():
                raise InvalidParameterError(
                    f"static_geometry[{k}]: model instance {int(item)} does not exist (the plant has "
                    f"{plant.num_model_instances()})"
                )
            for body_index in plant.GetBodyIndices(item):
                ids.update(dict.fromkeys(plant.GetCollisionGeometriesForBody(plant.get_body(body_index))))
        elif isinstance(item, RigidBody):
            index = int(item.index())
            if index >= plant.num_bodies() or plant.get_body(item.index()).name() != item.name():
                raise InvalidParameterError(f"static_geometry[{k}]: body {item.name()!r} is not of this plant")
            ids.update(dict.fromkeys(plant.GetCollisionGeometriesForBody(item)))
        else:
            raise InvalidParameterError(
                f"static_geometry[{k}] must be a GeometryId, ModelInstanceIndex or RigidBody, "
                f"got {type(item).__name__} {item!r}"
            )
    if not ids:
        raise InvalidParameterError(f"static_geometry {list(items)!r} has no collision geometry")
    return list(ids)


class StaticGeometry:
    """Queries on known static geometries: the points on them, the cells inside them (cached by their poses).

    Args:
        geometry_ids: the geometries (:func:`static_geometry_ids`).
        grid: the occupancy grid's VoxelGrid.
        margin: points within this distance (metres, >= 0) are on the geometry.
    """

    def __init__(self, geometry_ids: Sequence[GeometryId], grid: VoxelGrid, margin: float):
        self._ids = list(geometry_ids)
        self._grid = grid
        self._margin = float(margin)
        self._cells_key: bytes | None = None
        self._cells: np.ndarray | None = None

    @property
    def geometry_ids(self) -> list[GeometryId]:
        return list(self._ids)

    @property
    def margin(self) -> float:
        return self._margin

    def points_on(self, query_object: QueryObject, points_W: np.ndarray) -> np.ndarray:
        """Bool (N,): each point's signed distance to the static geometry is at most the margin.

        Exactly :func:`~drake_belief.systems.robot_geometry.points_within_distance`
        (Drake's point query at every point), faster: a sphere, cylinder, box
        or capsule is decided by its closed-form signed distance (the compiled
        kernel of the motion cells), and only points within ``AMBIGUITY`` of
        the margin, and every point for other shapes, are left to Drake.
        """
        points = np.ascontiguousarray(np.asarray(points_W, dtype=np.float64).reshape(-1, 3))
        result = np.zeros(points.shape[0], dtype=bool)
        finite = np.flatnonzero(np.all(np.isfinite(points), axis=1))
        if finite.size == 0:
            return result
        inspector = query_object.inspector()
        ambiguous = np.zeros(finite.size, dtype=bool)
        slow = []
        for geometry_id in self._ids:
            primitive = primitive_shape(inspector.GetShape(geometry_id))
            if primitive is None:
                slow.append(geometry_id)
                continue
            kind, parameters = primitive
            X_WG = np.ascontiguousarray(query_object.GetPoseInWorld(geometry_id).GetAsMatrix34())
            distance = _shape_distance.signed_distances(kind, np.array(parameters), X_WG, points[finite])
            result[finite] |= distance <= self._margin - _shape_distance.AMBIGUITY
            ambiguous |= np.abs(distance - self._margin) < _shape_distance.AMBIGUITY
        # Drake decides the points no closed form settled: near the margin, or near other shapes.
        open_points = finite[ambiguous & ~result[finite]]
        if open_points.size:
            result[open_points] = points_within_distance(query_object, self._ids, points[open_points], self._margin)
        if slow:
            rest = finite[~result[finite]]
            result[rest] = points_within_distance(query_object, slow, points[rest], self._margin)
        return result

    def cells_inside(self, query_object: QueryObject) -> np.ndarray:
        """Bool array of the grid's shape: the cells wholly inside the static geometry (read-only).

        Computed again only when a geometry's pose changes (the answer depends
        on the poses only), so a static geometry costs one query.
        """
        poses = [query_object.GetPoseInWorld(geometry_id).GetAsMatrix34() for geometry_id in self._ids]
        key = np.asarray(poses, dtype=np.float64).tobytes()
        if self._cells is None or key != self._cells_key:
            snapshot = geometry_snapshot(query_object, self._ids)
            cells = cells_inside(query_object, self._grid, self._ids, snapshot=snapshot)
            cells.setflags(write=False)
            self._cells, self._cells_key = cells, key
        return self._cells
