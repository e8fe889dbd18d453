"""OccupancyGridFilter: the metric filter, fed by depth images / point clouds and the robot's body.

Every period the filter (DESIGN.md, "Robot evidence", Sec. VI-C of the paper):

1. finds the cells wholly inside the robot's collision geometry
   (:func:`~drake_belief.systems.robot_geometry.cells_inside`);
2. drops the depth points within ``robot_margin`` of the robot's geometry (the
   robot seeing itself is not evidence) and integrates the rest (OctoMap's
   sensor model, :mod:`drake_belief.integration`);
3. marks the robot's cells as swept, only when no contact is reported at this
   step (if the arm touched something, its cells may hold it);
4. gives the cells within ``contact_radius`` of each reported contact point an
   occupied update (the sensor model's hit), and un-sweeps them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort, State
from pydrake.systems.sensors import ImageDepth32F

from drake_belief import integration
from drake_belief.errors import InvalidSensorDataError
from drake_belief.footprints import sphere_footprint
from drake_belief.grid import OccupancyGrid, SensorModel, VoxelGrid
from drake_belief.systems.messages import OccupancyMessage
from drake_belief.systems.robot_geometry import cells_inside, points_within_distance, robot_geometry_ids


# -- state and pure helpers ----------------------------------------------------------------------
@dataclass
class OccupancyFilterState:
    """The filter's state: arrays of ``grid.shape``.

    Attributes:
        log_odds: float32 occupancy log-odds.
        observed: bool, the cell has evidence.
        swept: bool, the robot occupied the cell without contact.
        robot_cells: bool, the cells wholly inside the robot at the last update.
    """

    log_odds: np.ndarray
    observed: np.ndarray
    swept: np.ndarray
    robot_cells: np.ndarray

    def copy(self) -> OccupancyFilterState:
        return OccupancyFilterState(self.log_odds.copy(), self.observed.copy(), self.swept.copy(),
                                    self.robot_cells.copy())


def state_from_grid(occupancy: OccupancyGrid) -> OccupancyFilterState:
    return OccupancyFilterState(np.array(occupancy.log_odds, dtype=np.float32), np.array(occupancy.observed),
                                np.array(occupancy.swept), np.zeros(occupancy.grid.shape, dtype=bool))


def grid_from_state(template: OccupancyGrid, state: OccupancyFilterState) -> OccupancyGrid:
    """An independent OccupancyGrid with the template's parameters and the state's arrays."""
    occupancy = OccupancyGrid(template.grid, template.prior, template.sensor_model, template.swept_occupancy)
    occupancy.set_log_odds(state.log_odds, observed=state.observed)
    occupancy.set_swept(state.swept)
    return occupancy


def back_project_depth(depth: np.ndarray, intrinsics, X_WC: np.ndarray) -> np.ndarray:
    """(H*W, 3) world points of every pixel (NaN where the pixel has no finite positive depth)."""
    height, width = depth.shape
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = depth.astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    d = np.where(valid, d, np.nan)
    points_C = np.stack([(u - intrinsics.cx) / intrinsics.fx * d, (v - intrinsics.cy) / intrinsics.fy * d, d],
                        axis=-1).reshape(-1, 3)
    return points_C @ X_WC[:3, :3].T + X_WC[:3, 3]


def contact_cells(grid: VoxelGrid, contacts_W: np.ndarray, radius: float) -> np.ndarray:
    """Bool of ``grid.shape``: cells whose centres lie within ``radius`` of some contact point."""
    mask = np.zeros(grid.num_cells, dtype=bool)
    for point in contacts_W:
        mask[sphere_footprint(grid, radius, point)] = True
    return mask.reshape(grid.shape)


def apply_hits(occupancy: OccupancyGrid, cells: np.ndarray) -> None:
    """One occupied (hit) update of the given cells, clamped as the sensor model says; in place."""
    if not np.any(cells):
        return
    model = occupancy.sensor_model
    log_odds = np.array(occupancy.log_odds, dtype=np.float32)
    updated = np.clip(log_odds[cells] + model.hit_log_odds, model.clamping_min_log_odds, model.clamping_max_log_odds)
    # A cell already above the clamp (e.g. set to certain) is not pulled down by a hit.
    log_odds[cells] = np.maximum(updated, log_odds[cells]).astype(np.float32)
    occupancy.set_log_odds(log_odds, observed=np.asarray(occupancy.observed) | cells)


# -- the system ------------------------------------------------------------------------------------
class OccupancyGridFilter(LeafSystem):
    """The metric filter: an occupancy grid updated from depth, the robot's body and its contacts.

    .. pydrake_system::

        name: OccupancyGridFilter
        input_ports:
        - depth_image (only with camera_info)
        - X_WC
        - point_cloud_W
        - query_object
        - contacts_W
        output_ports:
        - occupancy

    Every input is optional; an unconnected one contributes nothing.

    - ``depth_image``: ImageDepth32F of the camera described by ``camera_info``
      (metres along the optical axis, +inf: no return), with ``X_WC``, the
      camera's pose (abstract RigidTransform, e.g. RgbdSensor's
      ``body_pose_in_world``; with a non-identity sensor body offset, give the
      pose of the camera's optical frame).
    - ``point_cloud_W``: a PointCloud in the world frame; its rays start at the
      translation of ``X_WC`` if connected, else at ``point_cloud_origin_W``.
    - ``query_object``: the SceneGraph's query object, for the robot's geometry.
    - ``contacts_W``: (N, 3) numpy array of points where the robot touched
      something at this step (e.g. :class:`ContactSensor`).

    ``occupancy`` is an :class:`~drake_belief.systems.messages.OccupancyMessage`
    (a copy of the grid and the robot's cells at the last update).

    Args:
        grid: a VoxelGrid, or an OccupancyGrid whose parameters and evidence
            are the initial state (then prior, sensor_model and
            swept_occupancy must be left at None).
        camera_info: the depth camera's intrinsics (pydrake CameraInfo or any
            object with width, height, fx, fy, cx, cy), or None for no
            ``depth_image`` port.
        robot_model_instances: the plant's model instances that make up the robot.
        period: update period in seconds.
        plant: the MultibodyPlant (registered with the SceneGraph whose query
            object is connected).
        prior, sensor_model, swept_occupancy: of a new OccupancyGrid (defaults
            0.5, OctoMap's, 0.001).
        robot_margin: depth points within this distance of the robot's
            geometry are dropped (metres).
        contact_radius: cells within this distance of a contact point get
            occupied evidence (default: the grid resolution).
        max_range: the depth sensor's range (rays longer are cut), or None.
        no_return_is_free: depth pixels with no return carve free space up to
            ``max_range``.
        point_cloud_origin_W: sensor origin of ``point_cloud_W`` when ``X_WC``
            is not connected.

    Raises:
        ValueError: a robot model instance the plant does not have, bad
            parameters.
        InvalidSensorDataError: (during an update) a depth image of the wrong
            size, a non-finite camera pose, contacts not of shape (N, 3), a
            point cloud with no sensor origin; the message names the port.
    """

    def __init__(
        self,
        grid: VoxelGrid | OccupancyGrid,
        camera_info: object | None,
        robot_model_instances: Sequence[ModelInstanceIndex],
        period: float,
        *,
        plant: MultibodyPlant,
        prior: float | None = None,
        sensor_model: SensorModel | None = None,
        swept_occupancy: float | None = None,
        robot_margin: float = 0.02,
        contact_radius: float | None = None,
        max_range: float | None = None,
        no_return_is_free: bool = True,
        point_cloud_origin_W: Sequence[float] | None = None,
    ):
        super().__init__()
        if isinstance(grid, OccupancyGrid):
            if prior is not None or sensor_model is not None or swept_occupancy is not None:
                raise ValueError("give prior, sensor_model and swept_occupancy through the OccupancyGrid, not both")
            self._template = grid.copy()
        elif isinstance(grid, VoxelGrid):
            self._template = OccupancyGrid(grid, 0.5 if prior is None else prior, sensor_model,
                                           0.001 if swept_occupancy is None else swept_occupancy)
        else:
            raise TypeError(f"grid must be a VoxelGrid or OccupancyGrid, got {type(grid).__name__}")
        self._grid = self._template.grid
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ValueError(f"OccupancyGridFilter period must be positive and finite, got {period!r}")
        if not isinstance(plant, MultibodyPlant):
            raise TypeError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
        instances = list(robot_model_instances)
        self._robot_ids = robot_geometry_ids(plant, instances) if instances else []
        for name, value in (("robot_margin", robot_margin),):
            if not (math.isfinite(float(value)) and float(value) >= 0):
                raise ValueError(f"{name} must be non-negative and finite, got {value!r}")
        self._robot_margin = float(robot_margin)
        self._contact_radius = self._grid.resolution if contact_radius is None else float(contact_radius)
        if not (math.isfinite(self._contact_radius) and self._contact_radius > 0):
            raise ValueError(f"contact_radius must be positive and finite, got {contact_radius!r}")
        self._max_range = None if max_range is None else float(max_range)
        self._no_return_is_free = bool(no_return_is_free)
        self._point_cloud_origin_W = None
        if point_cloud_origin_W is not None:
            origin = np.asarray(point_cloud_origin_W, dtype=np.float64).reshape(-1)
            if origin.shape != (3,) or not np.all(np.isfinite(origin)):
                raise ValueError(f"point_cloud_origin_W must be 3 finite numbers, got {point_cloud_origin_W!r}")
            self._point_cloud_origin_W = origin
        self._period = float(period)
        self._intrinsics = None if camera_info is None else integration.PinholeIntrinsics.from_any(camera_info)

        self._depth_port = None
        if self._intrinsics is not None:
            self._depth_port = self.DeclareAbstractInputPort(
                "depth_image", AbstractValue.Make(ImageDepth32F(self._intrinsics.width, self._intrinsics.height)))
        self._X_WC_port = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._point_cloud_port = self.DeclareAbstractInputPort("point_cloud_W", AbstractValue.Make(PointCloud()))
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._contacts_port = self.DeclareAbstractInputPort("contacts_W", AbstractValue.Make(np.zeros((0, 3))))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(state_from_grid(self._template)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._Update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._Update)  # one step on demand (tests, scripts)
        self._occupancy_port = self.DeclareAbstractOutputPort(
            "occupancy",
            lambda: AbstractValue.Make(OccupancyMessage(self._template.copy(), np.zeros(self._grid.shape, bool))),
            self._CalcOccupancy,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)},
        )

    # -- accessors -------------------------------------------------------------------------------
    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def robot_geometry_ids(self) -> list:
        return list(self._robot_ids)

    @property
    def period(self) -> float:
        return self._period

    def get_depth_image_input_port(self) -> InputPort:
        if self._depth_port is None:
            raise RuntimeError("this OccupancyGridFilter has no depth_image port (constructed with camera_info=None)")
        return self._depth_port

    def get_X_WC_input_port(self) -> InputPort:
        return self._X_WC_port

    def get_point_cloud_input_port(self) -> InputPort:
        return self._point_cloud_port

    def get_query_object_input_port(self) -> InputPort:
        return self._query_port

    def get_contacts_input_port(self) -> InputPort:
        return self._contacts_port

    def get_occupancy_output_port(self) -> OutputPort:
        return self._occupancy_port

    def get_filter_state(self, context: Context) -> OccupancyFilterState:
        """The state in a context (do not modify it)."""
        return context.get_abstract_state(self._state_index).get_value()

    def set_occupancy(self, context: Context, occupancy: OccupancyGrid) -> None:
        """Replace the grid evidence in a context (e.g. a saved belief)."""
        if occupancy.grid != self._grid:
            raise ValueError(f"occupancy has grid {occupancy.grid!r}, expected {self._grid!r}")
        context.get_mutable_abstract_state(self._state_index).set_value(state_from_grid(occupancy))

    # -- reading the ports -----------------------------------------------------------------------
    def _read_X_WC(self, context: Context) -> np.ndarray | None:
        if not self._X_WC_port.HasValue(context):
            return None
        value = self._X_WC_port.Eval(context)
        if not isinstance(value, RigidTransform):
            raise InvalidSensorDataError(f"OccupancyGridFilter input 'X_WC' must be a RigidTransform, got {value!r}")
        X_WC = value.GetAsMatrix4()
        if not np.all(np.isfinite(X_WC)):
            raise InvalidSensorDataError(f"OccupancyGridFilter input 'X_WC' is not finite: {X_WC.tolist()}")
        return X_WC

    def _read_depth(self, context: Context) -> np.ndarray | None:
        if self._depth_port is None or not self._depth_port.HasValue(context):
            return None
        image = self._depth_port.Eval(context)
        if not isinstance(image, ImageDepth32F):
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'depth_image' must be an ImageDepth32F, got {type(image).__name__}")
        expected = (self._intrinsics.width, self._intrinsics.height)
        if (image.width(), image.height()) != expected:
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'depth_image' is {image.width()}x{image.height()} pixels, "
                f"but camera_info says {expected[0]}x{expected[1]}"
            )
        return np.array(image.data, dtype=np.float32).reshape(image.height(), image.width())

    def _read_contacts(self, context: Context) -> np.ndarray:
        if not self._contacts_port.HasValue(context):
            return np.zeros((0, 3))
        value = self._contacts_port.Eval(context)
        contacts = np.asarray(value, dtype=np.float64)
        if contacts.size == 0:
            return np.zeros((0, 3))
        if contacts.ndim != 2 or contacts.shape[1] != 3 or not np.all(np.isfinite(contacts)):
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'contacts_W' must be a finite (N, 3) array, got shape {contacts.shape}")
        return contacts

    def _read_point_cloud(self, context: Context) -> np.ndarray | None:
        if not self._point_cloud_port.HasValue(context):
            return None
        cloud = self._point_cloud_port.Eval(context)
        if not isinstance(cloud, PointCloud):
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'point_cloud_W' must be a PointCloud, got {type(cloud).__name__}")
        if not cloud.has_xyzs():
            return np.zeros((0, 3))
        return np.array(cloud.xyzs(), dtype=np.float64).T

    # -- the update ------------------------------------------------------------------------------
    def _Update(self, context: Context, state: State) -> None:
        # Read (and check) every input before changing anything.
        X_WC = self._read_X_WC(context)
        depth = self._read_depth(context)
        if depth is not None and X_WC is None:
            raise InvalidSensorDataError("OccupancyGridFilter input 'depth_image' is connected but 'X_WC' is not")
        points_W = self._read_point_cloud(context)
        origin_W = X_WC[:3, 3] if X_WC is not None else self._point_cloud_origin_W
        if points_W is not None and points_W.shape[0] and origin_W is None:
            raise InvalidSensorDataError(
                "OccupancyGridFilter input 'point_cloud_W' needs a sensor origin: connect 'X_WC' "
                "or construct with point_cloud_origin_W")
        contacts = self._read_contacts(context)
        query_object = None
        if self._robot_ids and self._query_port.HasValue(context):
            query_object = self._query_port.Eval(context)

        occupancy = grid_from_state(self._template, self.get_filter_state(context))
        robot_cells = np.zeros(self._grid.shape, dtype=bool)
        if query_object is not None:
            robot_cells = cells_inside(query_object, self._grid, self._robot_ids)
        if depth is not None:
            if query_object is not None:
                points = back_project_depth(depth, self._intrinsics, X_WC)
                on_robot = points_within_distance(query_object, self._robot_ids, points, self._robot_margin)
                if np.any(on_robot):
                    depth = depth.copy()
                    depth.reshape(-1)[on_robot] = np.nan  # NaN pixels are skipped: no evidence
            occupancy.integrate_depth_image(depth, self._intrinsics, X_WC, max_range=self._max_range,
                                            no_return_is_free=self._no_return_is_free)
        if points_W is not None and points_W.shape[0]:
            if query_object is not None:
                points_W = points_W[~points_within_distance(query_object, self._robot_ids, points_W,
                                                            self._robot_margin)]
            occupancy.integrate_points(points_W, origin_W, max_range=self._max_range)
        swept = np.array(occupancy.swept)
        if contacts.shape[0] == 0:
            swept |= robot_cells
        else:
            touched = contact_cells(self._grid, contacts, self._contact_radius)
            apply_hits(occupancy, touched)
            swept &= ~touched
        new_state = OccupancyFilterState(np.array(occupancy.log_odds, dtype=np.float32),
                                         np.array(occupancy.observed), swept, robot_cells)
        state.get_mutable_abstract_state(self._state_index).set_value(new_state)

    def _CalcOccupancy(self, context: Context, output: AbstractValue) -> None:
        state = self.get_filter_state(context)
        output.set_value(OccupancyMessage(grid_from_state(self._template, state), state.robot_cells.copy()))


__all__ = [
    "OccupancyFilterState",
    "OccupancyGridFilter",
    "apply_hits",
    "back_project_depth",
    "contact_cells",
    "grid_from_state",
    "state_from_grid",
]
