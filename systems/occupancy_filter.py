"""OccupancyGridFilter: the metric filter, fed by depth images / point clouds and the robot's body.

Every period the filter (docs/design.md, "Robot evidence"; Sec. VI-C of the paper):

1. finds the cells wholly inside the robot's collision geometry now
   (:func:`~drake_belief.systems.robot_geometry.cells_inside`, the message's
   ``robot_cells``);
2. drops the depth points within ``robot_margin`` of the robot's geometry (the
   robot seeing itself is not evidence) and integrates the rest (OctoMap's
   sensor model, :meth:`~drake_belief.grid.OccupancyGrid.integrate_depth_image`);
3. marks as swept the cells the robot filled since the last update, only when
   no contact is reported at this update nor at the last one (below);
4. gives the cells within ``contact_radius`` of each reported contact point
   the grid's contact update (an occupied update, the sensor model's hit, and
   un-sweeping: :meth:`~drake_belief.grid.OccupancyGrid.integrate_contacts`);
5. turns each robot body reported in contact (``contact_bodies``, a link
   contact of unknown place) into a contact set, kept in the state and passed
   on in the message (:mod:`~drake_belief.systems.link_contacts`: the cells the
   body's padded geometry touches now, minus those known free); the kept
   sets lose the cells found free since (swept after the contact).

With ``static_geometry`` (known geometry such as a table), depth points within
``static_margin`` of it carve free space up to themselves but mark nothing
occupied, and the cells wholly inside it are marked swept at every update
(:mod:`~drake_belief.systems.static_geometry`).

**Evidence from the motion.** Given a ``robot_query`` (a
:class:`~drake_belief.systems.RobotCellQuery` on the robot's model, the one
the sweep planner uses) and the robot's positions (the ``robot_positions``
port), the swept cells of step 3 are those wholly inside the robot anywhere
along the motion from the last update's configuration to this one's, through
the configurations recorded in between (``motion_substeps`` per period),
**taken as linear in joint space between recorded configurations**
(:class:`~drake_belief.systems.robot_motion.RobotMotionEvidence`: the query's
``motion_cells(...).inside``, the planner's own prediction). A trajectory
piecewise linear in joint space with a knot at every record time (and none
between: :func:`~drake_belief.systems.robot_motion.align_knots`) is recorded
exactly as predicted; a motion that is not linear between records is followed only
approximately (more ``motion_substeps``, closer). Without a query the filter
marks the cells inside the robot at the update instants only (the robot's
geometry on the ``query_object``), which misses what a short or fast motion
fills between updates.

**Contacts inside an interval.** Contacts are sensed at the updates only. A
contact reported at an update voids the swept evidence of the interval that
ends there and of the one that starts there: the arm touched something at an
unknown time within them (the kinematic simulations also push the arm into
what it touches before it stops), so any cell it filled then may hold the
thing. Cells swept in earlier, contact-free intervals stay swept, except those
within ``contact_radius`` of a contact point, which the contact update un-sweeps
(a link contact's set leaves those cells out instead: they are known free).
(Without a query, a contact voids the cells of its own update instant.) A
touch that begins and ends between two updates is not sensed: the robot's
contact sensing must hold a contact until an update.

This module only converts Drake types (ports, ``RigidTransform``, images,
``QueryObject``) and calls the grid's update methods; every update and the
back-projection of depth pixels (:func:`drake_belief.camera.back_project`)
live in the core.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.perception import PointCloud
from pydrake.systems.framework import AbstractStateIndex, Context, InputPort, LeafSystem, OutputPort, State
from pydrake.systems.sensors import ImageDepth32F

from drake_belief.camera import PinholeIntrinsics, back_project
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError, InvalidTypeError, MissingPortError
from drake_belief.grid import OccupancyGrid
from drake_belief.systems._checks import check_period, read_input
from drake_belief.systems.link_contacts import (
    add_contact_set,
    body_geometries,
    link_contact_set,
    prune_contact_sets,
    read_contact_bodies,
)
from drake_belief.systems.messages import ContactBodiesMessage, OccupancyMessage
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.occupancy_state import (
    OccupancyFilterState,
    RobotMotionRecord,
    contact_cells,
    read_only,
    state_from_grid,
)
from drake_belief.systems.options import OccupancyFilterOptions, check_options
from drake_belief.systems.robot_geometry import (
    cells_inside,
    geometry_snapshot,
    points_within_distance,
    robot_geometry_ids,
)
from drake_belief.systems.robot_motion import RobotMotionEvidence
from drake_belief.systems.static_geometry import StaticGeometry, static_geometry_ids
from drake_belief.voxel_grid import VoxelGrid

_NAME = "OccupancyGridFilter"


@contextlib.contextmanager
def _named_port(port: str):
    """Re-raises an InvalidSensorDataError of the core with the port's name in front."""
    try:
        yield
    except InvalidSensorDataError as error:
        raise type(error)(f"{_NAME} input {port!r}: {error}") from error


# -- the system ------------------------------------------------------------------------------------
class OccupancyGridFilter(LeafSystem):
    """The metric filter: an occupancy grid updated from depth, the robot's body and its contacts.

    .. pydrake_system::

        name: OccupancyGridFilter
        input_ports:
        - depth_image (optional; only with camera_info)
        - X_WC (optional)
        - point_cloud_W (optional)
        - query_object (optional; required with robot_model_instances)
        - contacts_W (optional)
        - contact_bodies (optional)
        - robot_positions (optional; only with robot_query)
        output_ports:
        - occupancy

    Every input is optional; an unconnected one contributes nothing, except
    ``query_object`` when the filter has robot model instances: then an update
    without it is an error (the camera's points on the robot would be
    integrated as obstacles).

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
    - ``contact_bodies``: a :class:`~drake_belief.systems.messages.ContactBodiesMessage`,
      the robot bodies in contact at this step, place unknown (a
      ``ContactSensor(..., mode="link")``): each becomes a contact set
      (module docstring, step 5) and voids the swept evidence as a contact
      point does. Connect it or ``contacts_W``, not both from one sensor in
      ``mode="point"`` (one contact would count twice).
    - ``robot_positions``: ``plant``'s position vector (e.g. a kinematic
      scene's positions source, or the positions of a simulated plant's
      state); required with ``robot_query``.

    ``occupancy`` is an :class:`~drake_belief.systems.messages.OccupancyMessage`
    (the grid, the robot's cells at the last update and the kept contact sets, shared with the state
    without a copy: an update never changes a stored state, so read them, and
    copy the grid before changing it).

    Args:
        grid: a VoxelGrid, or an OccupancyGrid whose parameters and evidence
            are the initial state (then the options' prior, sensor_model and
            swept_occupancy must be left at None).
        camera_info: the depth camera's intrinsics (pydrake CameraInfo or any
            object with width, height, fx, fy, cx, cy), or None for no
            ``depth_image`` port.
        robot_model_instances: the plant's model instances that make up the robot.
        period: update period in seconds.
        plant: the MultibodyPlant (registered with the SceneGraph whose query
            object is connected).
        options: an :class:`~drake_belief.systems.OccupancyFilterOptions`
            (the new grid's prior, sensor model and swept occupancy, the robot
            margin, contact radius, max range, motion substeps, ...); None: the defaults.
        robot_query: a :class:`~drake_belief.systems.RobotCellQuery` on the
            robot's model (on this filter's grid; its robot model instances
            correspond, in order, to ``robot_model_instances``): the swept
            cells are those of the motion between updates (module docstring);
            None: those at the update instants.
        static_geometry: known static geometry (GeometryIds, model instances
            or bodies of ``plant``, their collision geometries; e.g. the
            table): its points are not obstacle evidence and its cells are
            swept (module docstring); default none.

    Raises:
        InvalidParameterError: a robot model instance the plant does not have,
            a period that is not a positive finite number (or a bool), options
            that are not an OccupancyFilterOptions (a dict included), a prior,
            sensor model or swept occupancy in the options beside an
            OccupancyGrid (all ValueErrors), a robot query on another grid or
            for other model instances, bad ``static_geometry``.
        InvalidTypeError: a robot query that is not a RobotCellQuery.
        InvalidSensorDataError: (during an update) a depth image of the wrong
            size or with bad values (e.g. negative depth), a non-finite camera
            pose, an unconnected ``query_object`` with robot model instances,
            contacts that are not a finite (N, 3) array of numbers, a
            ``contact_bodies`` value that is not a ContactBodiesMessage of the
            robot's bodies (or one given without ``query_object``), a point
            cloud with no sensor origin or bad points, robot positions that
            are unconnected (with a robot query), not finite or outside the
            query plant's limits; the message names the port, and the state is
            left as it was.
    """

    def __init__(
        self,
        grid: VoxelGrid | OccupancyGrid,
        camera_info: object | None,
        robot_model_instances: Sequence[ModelInstanceIndex],
        period: float,
        *,
        plant: MultibodyPlant,
        options: OccupancyFilterOptions | None = None,
        robot_query: RobotCellQuery | None = None,
        static_geometry: Sequence[object] = (),
    ):
        super().__init__()
        options = check_options(options, OccupancyFilterOptions, "OccupancyGridFilter options")
        if isinstance(grid, OccupancyGrid):
            given = [n for n in ("prior", "sensor_model", "swept_occupancy") if getattr(options, n) is not None]
            if given:
                raise InvalidParameterError(
                    f"OccupancyGridFilter was given an OccupancyGrid and options {given}: give prior, sensor_model "
                    "and swept_occupancy through the OccupancyGrid, not both"
                )
            self._template = grid.copy()
        elif isinstance(grid, VoxelGrid):
            self._template = OccupancyGrid(
                grid,
                0.5 if options.prior is None else options.prior,
                options.sensor_model,
                0.001 if options.swept_occupancy is None else options.swept_occupancy,
            )
        else:
            raise InvalidTypeError(f"grid must be a VoxelGrid or OccupancyGrid, got {type(grid).__name__}")
        self._grid = self._template.grid
        self._period = check_period("OccupancyGridFilter", period)
        if not isinstance(plant, MultibodyPlant):
            raise InvalidTypeError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
        instances = list(robot_model_instances)
        self._robot_ids = robot_geometry_ids(plant, instances) if instances else []
        self._body_geometries = body_geometries(plant, instances)
        static_ids = static_geometry_ids(plant, static_geometry)
        self._static = StaticGeometry(static_ids, self._grid, options.static_margin) if static_ids else None
        self._motion = None
        if robot_query is not None:
            self._motion = RobotMotionEvidence(robot_query, plant, instances)
            if robot_query.grid != self._grid:
                raise InvalidParameterError(
                    f"robot_query is on grid {robot_query.grid!r}, the filter on {self._grid!r}"
                )
        self._options = options
        self._robot_margin = options.robot_margin
        self._contact_radius = self._grid.resolution if options.contact_radius is None else options.contact_radius
        padding = options.link_contact_padding
        self._link_padding = 0.5 * self._grid.resolution if padding is None else padding
        self._max_range = options.max_range
        self._no_return_is_free = options.no_return_is_free
        self._point_cloud_origin_W = None
        if options.point_cloud_origin_W is not None:
            self._point_cloud_origin_W = np.array(options.point_cloud_origin_W, dtype=np.float64)
        self._intrinsics = None if camera_info is None else PinholeIntrinsics.from_any(camera_info)

        self._depth_port = None
        if self._intrinsics is not None:
            self._depth_port = self.DeclareAbstractInputPort(
                "depth_image", AbstractValue.Make(ImageDepth32F(self._intrinsics.width, self._intrinsics.height))
            )
        self._X_WC_port = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._point_cloud_port = self.DeclareAbstractInputPort("point_cloud_W", AbstractValue.Make(PointCloud()))
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._contacts_port = self.DeclareAbstractInputPort("contacts_W", AbstractValue.Make(np.zeros((0, 3))))
        self._bodies_port = self.DeclareAbstractInputPort("contact_bodies", AbstractValue.Make(ContactBodiesMessage()))
        self._positions_port = None
        if self._motion is not None:
            self._positions_port = self.DeclareVectorInputPort("robot_positions", plant.num_positions())
        # An int, as pydrake's stubs of get_abstract_state take it (the ticket below takes an AbstractStateIndex).
        self._state_index = int(self.DeclareAbstractState(AbstractValue.Make(state_from_grid(self._template))))
        # The motion record is a state of its own: recording a sub-sample leaves the occupancy output alone.
        self._record_index = int(self.DeclareAbstractState(AbstractValue.Make(RobotMotionRecord())))
        self._no_robot_cells = read_only(np.zeros(self._grid.shape, dtype=bool))  # shared by states
        self._substeps = options.motion_substeps if self._motion is not None else 1
        if self._substeps == 1:
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._Update)
        else:
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._period / self._substeps, 0.0, self._Tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._Update)  # one step on demand (tests, scripts)
        self._occupancy_port = self.DeclareAbstractOutputPort(
            "occupancy",
            lambda: AbstractValue.Make(OccupancyMessage(self._template.copy(), np.zeros(self._grid.shape, bool))),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcOccupancy,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.abstract_state_ticket(AbstractStateIndex(self._state_index))},
        )

    # -- accessors -------------------------------------------------------------------------------
    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def robot_geometry_ids(self) -> list:
        return list(self._robot_ids)

    @property
    def static_geometry_ids(self) -> list:
        """The known static geometries' ids (empty: none)."""
        return [] if self._static is None else self._static.geometry_ids

    @property
    def period(self) -> float:
        return self._period

    @property
    def options(self) -> OccupancyFilterOptions:
        """The options it was made with (contact_radius None: the grid's resolution is used; link_contact_padding
        None: half of it)."""
        return self._options

    def get_depth_image_input_port(self) -> InputPort:
        if self._depth_port is None:
            raise MissingPortError(
                "this OccupancyGridFilter has no depth_image port (constructed with camera_info=None)"
            )
        return self._depth_port

    def get_X_WC_input_port(self) -> InputPort:
        return self._X_WC_port

    def get_point_cloud_W_input_port(self) -> InputPort:
        return self._point_cloud_port

    def get_query_object_input_port(self) -> InputPort:
        return self._query_port

    def get_contacts_W_input_port(self) -> InputPort:
        return self._contacts_port

    def get_contact_bodies_input_port(self) -> InputPort:
        return self._bodies_port

    def get_robot_positions_input_port(self) -> InputPort:
        if self._positions_port is None:
            raise MissingPortError(
                "this OccupancyGridFilter has no robot_positions port (constructed without robot_query)"
            )
        return self._positions_port

    @property
    def robot_query(self) -> RobotCellQuery | None:
        """The robot cell query the motion evidence comes from (None: the update instants)."""
        return None if self._motion is None else self._motion.query

    def get_motion_record(self, context: Context) -> RobotMotionRecord:
        """The record of the robot's motion since the last update in a context (do not modify it)."""
        return cast(RobotMotionRecord, context.get_abstract_state(self._record_index).get_value())

    def get_occupancy_output_port(self) -> OutputPort:
        return self._occupancy_port

    def get_filter_state(self, context: Context) -> OccupancyFilterState:
        """The state in a context (do not modify it)."""
        return cast(OccupancyFilterState, context.get_abstract_state(self._state_index).get_value())

    def set_occupancy(self, context: Context, occupancy: OccupancyGrid) -> None:
        """Replace the grid evidence in a context (e.g. a saved belief), forgetting the robot's motion record
        (the next update's motion evidence starts from its own configuration) and the kept contact sets.

        Raises:
            InvalidParameterError: ``occupancy`` is on another grid (the state is left as it was).
        """
        if occupancy.grid != self._grid:
            raise InvalidParameterError(f"occupancy has grid {occupancy.grid!r}, expected {self._grid!r}")
        context.get_mutable_abstract_state(self._state_index).set_value(state_from_grid(occupancy))
        context.get_mutable_abstract_state(self._record_index).set_value(RobotMotionRecord())

    # -- reading the ports -----------------------------------------------------------------------
    def _read_X_WC(self, context: Context) -> np.ndarray | None:
        value = read_input(_NAME, self._X_WC_port, context, RigidTransform, "a RigidTransform")
        if value is None:
            return None
        # pydrake's stubs give GetAsMatrix4 a return type no numpy array matches.
        X_WC = cast(np.ndarray, value.GetAsMatrix4())
        if not np.all(np.isfinite(X_WC)):
            raise InvalidSensorDataError(f"OccupancyGridFilter input 'X_WC' is not finite: {X_WC.tolist()}")
        return X_WC

    def _read_depth(self, context: Context) -> np.ndarray | None:
        """The depth image as a (height, width) float32 array of this update's own (it may be changed)."""
        if self._depth_port is None:
            return None
        image = read_input(_NAME, self._depth_port, context, ImageDepth32F, "an ImageDepth32F")
        if image is None:
            return None
        assert self._intrinsics is not None  # the depth port exists only with intrinsics
        expected = (self._intrinsics.width, self._intrinsics.height)
        if (image.width(), image.height()) != expected:
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'depth_image' is {image.width()}x{image.height()} pixels, "
                f"but camera_info says {expected[0]}x{expected[1]}"
            )
        return np.array(image.data, dtype=np.float32).reshape(image.height(), image.width())  # the one copy

    def _read_contacts(self, context: Context) -> np.ndarray:
        if not self._contacts_port.HasValue(context):
            return np.zeros((0, 3))
        value = self._contacts_port.Eval(context)
        try:
            contacts = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'contacts_W' must be a finite (N, 3) array of numbers, got {value!r}"
            ) from None
        if contacts.size == 0:
            return np.zeros((0, 3))
        if contacts.ndim != 2 or contacts.shape[1] != 3 or not np.all(np.isfinite(contacts)):
            raise InvalidSensorDataError(
                f"OccupancyGridFilter input 'contacts_W' must be a finite (N, 3) array, got shape {contacts.shape}"
            )
        return contacts

    def _read_robot_configuration(self, context: Context) -> np.ndarray | None:
        """The robot query's configuration for ``robot_positions`` (None without a robot query)."""
        if self._motion is None:
            return None
        assert self._positions_port is not None  # declared with the motion evidence
        if not self._positions_port.HasValue(context):
            raise InvalidSensorDataError(
                f"{_NAME} input 'robot_positions' is not connected, but the filter was given a robot_query: "
                "connect the plant's positions"
            )
        positions = np.asarray(self._positions_port.Eval(context), dtype=np.float64)
        if not np.all(np.isfinite(positions)):
            raise InvalidSensorDataError(f"{_NAME} input 'robot_positions' is not finite: {positions.tolist()}")
        return self._motion.configuration(positions)

    def _read_point_cloud(self, context: Context) -> np.ndarray | None:
        cloud = read_input(_NAME, self._point_cloud_port, context, PointCloud, "a PointCloud")
        if cloud is None:
            return None
        if not cloud.has_xyzs():
            return np.zeros((0, 3))
        return np.array(cloud.xyzs(), dtype=np.float64).T

    # -- the update ------------------------------------------------------------------------------
    def _Tick(self, context: Context, state: State) -> None:
        """With ``motion_substeps`` > 1: an update every ``motion_substeps``-th tick, else a recorded sample."""
        tick = round(context.get_time() * self._substeps / self._period)
        if tick % self._substeps == 0:
            self._Update(context, state)
            return
        q = self._read_robot_configuration(context)
        assert q is not None  # substeps > 1 only with the motion evidence
        record = self.get_motion_record(context)
        updated = RobotMotionRecord(record.configuration, (*record.samples, read_only(q)), record.contact)
        state.get_mutable_abstract_state(self._record_index).set_value(updated)

    def _swept_cells(
        self, record: RobotMotionRecord, q: np.ndarray | None, contact: bool, robot_cells: np.ndarray
    ) -> np.ndarray | None:
        """The cells to mark swept at this update (None: none), by the rules of the module docstring."""
        if self._motion is None:
            return None if contact or not robot_cells.any() else robot_cells
        assert q is not None  # read with the motion evidence
        if contact or record.contact:
            return None
        motion = [q] if record.configuration is None else [record.configuration, *record.samples, q]
        try:
            return self._motion.inside_cells(motion)
        except InvalidParameterError as error:
            raise InvalidSensorDataError(f"{_NAME} input 'robot_positions': {error}") from error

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
                "or construct with point_cloud_origin_W"
            )
        contacts = self._read_contacts(context)
        bodies = ()
        if self._bodies_port.HasValue(context):
            bodies = read_contact_bodies(self._bodies_port.Eval(context), self._body_geometries, _NAME)
        q = self._read_robot_configuration(context)
        query_object = None
        if self._robot_ids or bodies or self._static is not None:
            query_object = read_input(_NAME, self._query_port, context, QueryObject, "a QueryObject")
            if query_object is None and bodies:
                raise InvalidSensorDataError(
                    f"{_NAME} input 'contact_bodies' reports bodies {list(bodies)} in contact, but 'query_object' "
                    "is not connected: the filter needs their geometry"
                )
            if query_object is None:
                # Without the robot's geometry the camera's points on the robot would be integrated as obstacles.
                raise InvalidSensorDataError(
                    f"{_NAME} input 'query_object' is not connected, but the filter was given "
                    f"{len(self._robot_ids)} robot geometries and {len(self.static_geometry_ids)} static ones: "
                    "connect the SceneGraph's query object (or construct the filter without them)"
                )

        # The update's one copy of the state, changed in place below (the previous
        # state, which the ``occupancy`` output may share, is left as it is).
        previous = self.get_filter_state(context)
        occupancy = previous.occupancy.copy()
        robot_cells = self._no_robot_cells
        contact = contacts.shape[0] > 0 or bool(bodies)
        snapshot = None
        if query_object is not None and self._robot_ids:
            snapshot = geometry_snapshot(query_object, self._robot_ids)  # once for the step's three queries
            robot_cells = read_only(cells_inside(query_object, self._grid, self._robot_ids, snapshot=snapshot))
        record = self.get_motion_record(context)
        swept = self._swept_cells(record, q, contact, robot_cells)
        if depth is not None:
            assert X_WC is not None and self._intrinsics is not None  # checked above; the depth port needs intrinsics
            on_static = None
            with _named_port("depth_image"):
                if query_object is not None:
                    points = back_project(depth, self._intrinsics, X_WC)
                    on_robot = points_within_distance(
                        query_object, self._robot_ids, points, self._robot_margin, snapshot=snapshot
                    )
                    depth.reshape(-1)[on_robot] = np.nan  # NaN pixels are skipped: no evidence
                    if self._static is not None:  # returns on known geometry: free up to them, no hit
                        on_static = (self._static.points_on(query_object, points) & ~on_robot).reshape(depth.shape)
                occupancy.integrate_depth_image(
                    depth,
                    self._intrinsics,
                    X_WC,
                    max_range=self._max_range,
                    no_return_is_free=self._no_return_is_free,
                    free_only=on_static,
                )
        if points_W is not None and points_W.shape[0]:
            cloud_on_static = None
            if query_object is not None:
                points_W = points_W[
                    ~points_within_distance(
                        query_object, self._robot_ids, points_W, self._robot_margin, snapshot=snapshot
                    )
                ]
                cloud_on_static = None if self._static is None else self._static.points_on(query_object, points_W)
            assert origin_W is not None  # checked above
            with _named_port("point_cloud_W"):
                occupancy.integrate_points(points_W, origin_W, max_range=self._max_range, free_only=cloud_on_static)
        if swept is not None and swept.any():
            occupancy.mark_swept(swept)
        if self._static is not None and query_object is not None:
            inside = self._static.cells_inside(query_object)
            if (inside & ~occupancy.swept).any():  # (marking an unchanged mask would copy it)
                occupancy.mark_swept(inside)
        if contacts.shape[0]:
            occupancy.integrate_contacts(contact_cells(self._grid, contacts, self._contact_radius))
        # Cells found free since a set was made (swept on the way back) leave it: objects are static.
        contact_sets = prune_contact_sets(previous.contact_sets, occupancy, self._options.contact_free_threshold)
        for body in bodies:  # after this step's evidence: its free cells are left out of the sets
            assert query_object is not None  # checked above
            found = link_contact_set(
                query_object,
                occupancy,
                self._body_geometries[body],
                padding=self._link_padding,
                free_threshold=self._options.contact_free_threshold,
            )
            contact_sets = add_contact_set(contact_sets, found)
        state.get_mutable_abstract_state(self._state_index).set_value(
            OccupancyFilterState(occupancy, robot_cells, contact_sets)
        )
        if q is not None:
            state.get_mutable_abstract_state(self._record_index).set_value(RobotMotionRecord(read_only(q), (), contact))

    def _CalcOccupancy(self, context: Context, output: AbstractValue) -> None:
        # Shares the state's arrays: no update changes a state once it is stored.
        state = self.get_filter_state(context)
        output.set_value(OccupancyMessage(state.occupancy, state.robot_cells, state.contact_sets))


__all__ = [
    "OccupancyFilterState",
    "OccupancyGridFilter",
    "RobotMotionRecord",
    "contact_cells",
    "state_from_grid",
]
