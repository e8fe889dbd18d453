"""The toy-train scene (``examples/train_demo.py``): a table, a train of one or two cars, a sliding board, a Panda.

The paper's robot demonstration (Sec. VI-C, Fig. 6 of Wong, Kaelbling and
Lozano-Perez, ICRA 2014) as a Drake scene. World frame: the Panda's base at
the origin, the table top at z = 0, x away from the robot, z up.

- The train stands on the table, its cars along its own y axis: the engine
  (the object frame O is the engine's centre) and, when there are two cars,
  a second car 12.6 cm behind it (a 2 cm coupling gap). Its pose is drawn per
  seed (:func:`train_pose`), never placed against the cells on purpose.
- An RGB-D camera on a stand across the table looks back at the train.
- A board (25 cm tall) on a prismatic joint along y stands between the camera
  and the train, its edge at the engine's middle (as seen from the camera):
  the camera sees the engine's front half, and the place where a second car
  would stand lies in the board's shadow. Sliding the board along +y shows it.
- The Panda is kinematic: its joint positions (and the board's) come from a
  :class:`TrainSceneDriver`, which follows a planned trajectory, stops when the
  arm touches something and withdraws along the path it came.

The belief grid is the paper's: 1 m x 0.4 m x 0.2 m over the table at 2 cm
(10^4 cells), see :func:`train_grid`.

Nothing is placed against the cells: the train's faces fall anywhere in them,
and the grid starts at the table top. How the demo keeps a cell that a car
covers only in part from contradicting the true hypothesis is the sensor
model's business (:mod:`drake_belief.systems.scenes.train_run`, ``SENSOR_MODEL``); why the footprints
leave the table's surface layer out, :func:`train_spec`'s.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, ModelInstanceIndex, PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.systems.framework import (
    AbstractStateIndex,
    BasicVector,
    Context,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
    State,
)
from pydrake.trajectories import Trajectory

from drake_belief.errors import InvalidParameterError
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems.helpers import BodyPosesFromPositions, ConnectKinematicPositions, camera_pose_looking_at
from drake_belief.systems.messages import ContactBodiesMessage
from drake_belief.systems.scenes.panda import AddPanda
from drake_belief.systems.scenes.table_top import PANDA_HOME_POSITIONS, AddWeldedBox, SceneBox, table_scene_box
from drake_belief.voxel_grid import VoxelGrid

# -- the grid ------------------------------------------------------------------------------------
RESOLUTION = 0.02
GRID_LOWER = (0.30, -0.50, 0.0)  # x 0.3..0.7 (0.4 m), y -0.5..0.5 (1 m), z 0..0.2 (0.2 m): the paper's volume
GRID_SIZE = (0.40, 1.00, 0.20)

# -- the train -----------------------------------------------------------------------------------
CAR_SIZE = (0.086, 0.106, 0.085)  # x (across the train), y (along it), z
CAR_GAP = 0.02
SECOND_CAR_OFFSET = CAR_SIZE[1] + CAR_GAP  # the second car's centre along the train's y axis, in O
# The default scene (seed 0): the engine's centre (x, y) and yaw. Any numbers would do.
NOMINAL_TRAIN_POSE = (0.505, -0.105, 0.12)
POSE_SPREAD_XY = 0.03  # --seed N: x and y within +-3 cm of the nominal pose
POSE_SPREAD_YAW = math.radians(20.0)  # and the yaw within +-20 degrees of 0

# -- camera and board ----------------------------------------------------------------------------
CAMERA_EYE = (1.25, -0.20, 0.30)
CAMERA_TARGET = (0.50, -0.05, 0.04)
BOARD_X = 0.685  # the board's mid-plane (inside the grid's last row of cells)
BOARD_SIZE = (0.01, 0.45, 0.25)  # thickness (x), width (y), height (z)
BOARD_TRAVEL = 0.45  # the board slides this far along +y when it is moved (its whole width)
# The board's edge is on the camera's line through this point of the train's axis
# (along the train from the engine's centre): the camera sees the engine in front of it.
BOARD_EDGE_ALONG_TRAIN = 0.005

TRAIN_COLOR = (0.95, 0.55, 0.15, 1.0)  # orange: no colour of the belief's palette
SECOND_CAR_COLOR = (0.8, 0.45, 0.1, 1.0)
BOARD_COLOR = (0.85, 0.8, 0.7, 1.0)


def train_grid() -> VoxelGrid:
    """The paper's grid: 1 m x 0.4 m x 0.2 m over the table at 2 cm (20 x 50 x 10 = 10^4 cells)."""
    shape = tuple(int(round(s / RESOLUTION)) for s in GRID_SIZE)
    return VoxelGrid(shape, RESOLUTION, GRID_LOWER)


def train_spec(*, prior_one_car: float = 0.5, surface_layer: float = RESOLUTION) -> ObjectSpec:
    """The object filter's train: one car or two, at equal prior.

    Each car's footprint box is the car above the table's surface layer (the
    grid's bottom ``surface_layer``): the rendered table top lies 2-2.5 mm above
    z = 0, inside the grid's first layer, so every first-layer cell the camera
    sees holds the table's hits, car or no car. Those cells say nothing about the
    train, and its footprint leaves them out (the boxes start at z = 2 cm).

    At the top, the box reaches the upper face of the layer that holds the
    car's top face (z = 8.5 cm lies in the 8-10 cm layer, so the box ends at
    10 cm). A depth camera marks occupied the cell a surface point falls in, and
    the camera's hits on the top face fill that layer; a footprint counts a cell
    when its centre is inside the box, and a box ending at 8.5 cm would leave out
    the 9 cm centres, so only samples more than 4.5 mm too high (about 3.5 of the
    filter's standard deviations) would explain the hits: the weights would
    collapse onto them, and a sweep through that layer would rule out the second
    car of those samples only. With the box reaching the layer's upper face, each
    car's footprint is the four layers its surface falls in, the same for any
    height error under a centimetre.
    """
    layers = math.ceil((CAR_SIZE[2] - GRID_LOWER[2]) / RESOLUTION - 1e-9)
    top = GRID_LOWER[2] + layers * RESOLUTION
    height = top - surface_layer
    part = (CAR_SIZE[0], CAR_SIZE[1], height)
    lift = 0.5 * (surface_layer + top) - 0.5 * CAR_SIZE[2]  # the box's centre above the car's centre (O)
    X_OEngine = np.eye(4)
    X_OEngine[2, 3] = lift
    X_OSecond = X_OEngine.copy()
    X_OSecond[1, 3] = SECOND_CAR_OFFSET
    x, y, _ = NOMINAL_TRAIN_POSE
    return ObjectSpec(
        name="train",
        types=(
            ObjectType("one_car", (BoxPart(part, X_OEngine),)),
            ObjectType("two_cars", (BoxPart(part, X_OEngine), BoxPart(part, X_OSecond))),
        ),
        type_prior=(prior_one_car, 1.0 - prior_one_car),
        initial_pose=(x, y, 0.5 * CAR_SIZE[2], 0.0),
        initial_covariance=np.diag([0.05**2, 0.05**2, 0.01**2, 0.5**2]),
    )


def train_pose(seed: int) -> tuple[float, float, float]:
    """The true engine's (x, y, yaw): the nominal pose for seed 0, else drawn from the seed.

    x and y are uniform within ``POSE_SPREAD_XY`` of the nominal position, the yaw
    uniform within +-20 degrees: continuous draws, so faces fall anywhere in the cells.

    Raises:
        InvalidParameterError: a negative or non-integer seed (a ValueError).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"seed must be a non-negative integer, got {seed!r}")
    if seed == 0:
        return NOMINAL_TRAIN_POSE
    rng = np.random.default_rng([0x7261, int(seed)])
    dx, dy = rng.uniform(-POSE_SPREAD_XY, POSE_SPREAD_XY, 2)
    yaw = rng.uniform(-POSE_SPREAD_YAW, POSE_SPREAD_YAW)
    return NOMINAL_TRAIN_POSE[0] + float(dx), NOMINAL_TRAIN_POSE[1] + float(dy), float(yaw)


def engine_pose(pose: tuple[float, float, float]) -> RigidTransform:
    """X_WE of the engine (its centre; it stands on the table) for a train pose (x, y, yaw)."""
    x, y, yaw = pose
    # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array or list matches.
    return RigidTransform(RollPitchYaw(0.0, 0.0, yaw), [x, y, 0.5 * CAR_SIZE[2]])  # pyright: ignore[reportCallIssue, reportArgumentType]


def second_car_pose(pose: tuple[float, float, float]) -> RigidTransform:
    """X_WS of the second car's centre (it is coupled behind the engine, along the train's y axis)."""
    # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array or list matches.
    X_ES = RigidTransform([0.0, SECOND_CAR_OFFSET, 0.0])  # pyright: ignore[reportCallIssue, reportArgumentType]
    return engine_pose(pose).multiply(X_ES)


def board_edge_y(pose: tuple[float, float, float]) -> float:
    """y of the board's -y edge: on the camera's line of sight through the engine's middle."""
    X_WE = engine_pose(pose)
    point = X_WE.multiply(np.array([0.0, BOARD_EDGE_ALONG_TRAIN, 0.0]))
    eye = np.asarray(CAMERA_EYE)
    fraction = (eye[0] - BOARD_X) / (eye[0] - point[0])
    return float(eye[1] + (point[1] - eye[1]) * fraction)


def camera_pose() -> RigidTransform:
    """X_WC of the RGB-D camera (RgbdSensor convention: +z forward, +y down)."""
    return camera_pose_looking_at(CAMERA_EYE, CAMERA_TARGET)


# -- the plant -----------------------------------------------------------------------------------
@dataclass
class TrainScene:
    """What :func:`AddTrainScene` built.

    Attributes:
        plant: the kinematic MultibodyPlant (finalised; not a system of the diagram).
        scene_graph: the SceneGraph.
        panda: the Panda's model instance (the robot).
        board_joint: the board's prismatic joint (along world y).
        engine_body_index: the engine's body index (what the detector sees).
        pose: the train's (x, y, yaw).
        cars: the true number of cars.
        driver: the TrainSceneDriver giving every position.
        body_poses: the BodyPosesFromPositions of the plant (ground truth for the detector).
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    panda: ModelInstanceIndex
    board_joint: PrismaticJoint
    engine_body_index: object
    pose: tuple[float, float, float]
    cars: int
    driver: TrainSceneDriver | None = None
    body_poses: BodyPosesFromPositions | None = None

    @property
    def robot_model_instances(self) -> list[ModelInstanceIndex]:
        return [self.panda]

    @property
    def body_poses_output_port(self) -> OutputPort:
        assert self.body_poses is not None, "AddTrainScene sets body_poses"
        return self.body_poses.get_output_port()


def _add_box_body(plant: MultibodyPlant, name: str, size, rgba, X_WB: RigidTransform):
    """A welded box body of the scene (the library's :func:`AddWeldedBox`); returns the body."""
    instance = AddWeldedBox(plant, SceneBox(name, tuple(size), X_WB, tuple(rgba)))
    return plant.GetBodyByName(name, instance)


def AddTrainScene(builder: DiagramBuilder, *, cars: int, pose: tuple[float, float, float]) -> TrainScene:
    """Adds the scene (plant, SceneGraph, driver, body poses) to ``builder``.

    Args:
        builder: the DiagramBuilder.
        cars: the true train's cars, 1 or 2 (the second car is a real body when 2).
        pose: the engine's (x, y, yaw) on the table (see :func:`train_pose`).

    Raises:
        InvalidParameterError: ``cars`` not 1 or 2 (a ValueError).
    """
    if cars not in (1, 2):
        raise InvalidParameterError(f"cars must be 1 or 2, got {cars!r}")
    x, y, yaw = pose
    plant = MultibodyPlant(0.0)
    scene_graph = cast(SceneGraph, builder.AddSystem(SceneGraph()))
    scene_graph.set_name("scene_graph")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    panda = AddPanda(plant)
    AddWeldedBox(plant, table_scene_box())
    engine = _add_box_body(plant, "engine", CAR_SIZE, TRAIN_COLOR, engine_pose(pose))
    if cars == 2:
        _add_box_body(plant, "second_car", CAR_SIZE, SECOND_CAR_COLOR, second_car_pose(pose))
    board_instance = plant.AddModelInstance("board")
    # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array or list matches.
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(*BOARD_SIZE))  # pyright: ignore[reportArgumentType]
    board = plant.AddRigidBody("board", board_instance, inertia)
    shape = Box(*BOARD_SIZE)
    plant.RegisterCollisionGeometry(board, RigidTransform(), shape, "board_collision", CoulombFriction(0.5, 0.5))
    rgba = np.asarray(BOARD_COLOR)
    plant.RegisterVisualGeometry(board, RigidTransform(), shape, "board_visual", rgba)  # pyright: ignore[reportArgumentType]
    p_WJ = [BOARD_X, board_edge_y(pose) + 0.5 * BOARD_SIZE[1], 0.5 * BOARD_SIZE[2]]
    X_WJ = RigidTransform(p_WJ)  # pyright: ignore[reportCallIssue, reportArgumentType]
    # The joint slides along world y from a rail frame at the board's starting pose.
    rail = plant.AddFrame(FixedOffsetFrame("board_rail", plant.world_frame(), X_WJ))
    slide = PrismaticJoint("board_slide", rail, board.body_frame(), [0.0, 1.0, 0.0])  # pyright: ignore[reportArgumentType]
    board_joint = cast(PrismaticJoint, plant.AddJoint(slide))
    plant.Finalize()

    scene = TrainScene(
        plant=plant,
        scene_graph=scene_graph,
        panda=panda,
        board_joint=board_joint,
        engine_body_index=engine.index(),
        pose=(x, y, yaw),
        cars=cars,
    )
    driver = cast(TrainSceneDriver, builder.AddSystem(TrainSceneDriver(plant, panda, board_joint)))
    driver.set_name("scene_driver")
    _, body_poses = ConnectKinematicPositions(builder, plant, scene_graph, driver.get_positions_output_port())
    scene.driver = driver
    scene.body_poses = body_poses
    return scene


# -- the driver ----------------------------------------------------------------------------------
@dataclass
class MotionPlan:
    """What the scene does: an arm trajectory and a board slide (either may be absent).

    Attributes:
        arm: the Panda's 9 joint positions over (absolute) time, or None to stay at home.
        board_start: when the board starts sliding (seconds), or None to stay.
        board_speed: its speed along +y (m/s).
        board_travel: how far it slides (m).
    """

    arm: Trajectory | None = None
    board_start: float | None = None
    board_speed: float = 0.15
    board_travel: float = BOARD_TRAVEL

    def board_position(self, time: float) -> float:
        if self.board_start is None or time <= self.board_start:
            return 0.0
        return min(self.board_travel, self.board_speed * (time - self.board_start))

    @property
    def end_time(self) -> float:
        """When the planned motion is over (0 when nothing moves)."""
        end = 0.0
        if self.arm is not None:
            end = self.arm.end_time()
        if self.board_start is not None:
            end = max(end, self.board_start + self.board_travel / self.board_speed)
        return end


@dataclass
class DriverState:
    """The driver's state: the plan, and the first contact (time, points or body names) if any."""

    plan: MotionPlan = field(default_factory=MotionPlan)
    contact_time: float | None = None
    contact_points_W: np.ndarray | None = None  # noqa: N815 - monogram frame suffix
    contact_bodies: tuple[str, ...] = ()


class TrainSceneDriver(LeafSystem):
    """The scene's positions over time: the Panda on its plan (stopping at contact), the board on its slide.

    .. pydrake_system::

        name: TrainSceneDriver
        input_ports:
        - contacts_W (optional)
        - contact_bodies (optional)
        output_ports:
        - positions

    ``positions`` is the plant's position vector: the Panda's 9 joints and the
    board's slide. The arm follows ``plan.arm``; every ``check_period`` seconds
    the driver reads ``contacts_W`` (the ContactSensor's (N, 3) contact points)
    and ``contact_bodies`` (its ContactBodiesMessage, the one report of a
    ``mode="link"`` sensor), whichever is connected, and at the first contact
    while the arm moves it records the time: from then
    on the arm holds still for ``hold`` seconds (the contact stays sensed, so
    the occupancy filter gets its occupied evidence on a few updates), then
    withdraws along the path it came, at the speed it came, back to where the
    plan started. ``positions`` depends on time and state only (never on the
    contacts directly), so the loop arm -> SceneGraph -> contacts -> driver has
    no algebraic loop. The plan is state: set it with :meth:`set_plan`.

    Args:
        plant: the kinematic plant.
        panda: the Panda's model instance.
        board_joint: the board's prismatic joint.
        check_period: how often contacts are checked (seconds).
        hold: how long the arm stays at the contact before withdrawing (seconds).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        panda: ModelInstanceIndex,
        board_joint: PrismaticJoint,
        *,
        check_period: float = 0.02,
        hold: float = 0.5,
    ):
        super().__init__()
        self._plant = plant
        self._panda = panda
        self._board_start = board_joint.position_start()
        self._num_positions = plant.num_positions()
        self._hold = float(hold)
        self._home = PANDA_HOME_POSITIONS.copy()
        self._contacts_port = self.DeclareAbstractInputPort("contacts_W", AbstractValue.Make(np.zeros((0, 3))))
        self._bodies_port = self.DeclareAbstractInputPort("contact_bodies", AbstractValue.Make(ContactBodiesMessage()))
        # An int, as pydrake's stubs of get_abstract_state take it (the ticket below takes an AbstractStateIndex).
        self._state_index = int(self.DeclareAbstractState(AbstractValue.Make(DriverState())))
        self.DeclarePeriodicUnrestrictedUpdateEvent(check_period, 0.0, self._CheckContact)
        self._positions_port = self.DeclareVectorOutputPort(
            "positions",
            self._num_positions,
            self._CalcPositions,
            prerequisites_of_calc={
                self.time_ticket(),
                self.abstract_state_ticket(AbstractStateIndex(self._state_index)),
            },
        )

    def get_contacts_input_port(self) -> InputPort:
        return self._contacts_port

    def get_contact_bodies_input_port(self) -> InputPort:
        return self._bodies_port

    def get_positions_output_port(self) -> OutputPort:
        return self._positions_port

    def driver_state(self, context: Context) -> DriverState:
        return cast(DriverState, context.get_abstract_state(self._state_index).get_value())

    def set_plan(self, context: Context, plan: MotionPlan) -> None:
        """Replace the plan (and forget any contact) in ``context``."""
        context.get_mutable_abstract_state(self._state_index).set_value(DriverState(plan=plan))

    def arm_positions(self, state: DriverState, time: float) -> np.ndarray:
        """The Panda's 9 positions at ``time`` under ``state`` (the plan, or the stop and withdrawal)."""
        arm = state.plan.arm
        if arm is None:
            return self._home
        if state.contact_time is None:
            tau = time
        else:
            tc = state.contact_time
            tau = tc if time <= tc + self._hold else tc - (time - tc - self._hold)
        tau = min(max(tau, arm.start_time()), arm.end_time())
        return np.asarray(arm.value(tau), dtype=float).reshape(-1)

    def withdrawn_time(self, state: DriverState) -> float | None:
        """When the arm is back where its plan started after a contact (None without a contact)."""
        if state.contact_time is None or state.plan.arm is None:
            return None
        return state.contact_time + self._hold + (state.contact_time - state.plan.arm.start_time())

    def _CheckContact(self, context: Context, state: State) -> None:
        current = cast(DriverState, context.get_abstract_state(self._state_index).get_value())
        arm = current.plan.arm
        if current.contact_time is not None or arm is None:
            return
        time = context.get_time()
        if not arm.start_time() <= time <= arm.end_time():
            return
        contacts = np.zeros((0, 3))
        if self._contacts_port.HasValue(context):
            contacts = np.asarray(self._contacts_port.Eval(context), dtype=float).reshape(-1, 3)
        bodies = ContactBodiesMessage()
        if self._bodies_port.HasValue(context):
            bodies = cast(ContactBodiesMessage, self._bodies_port.Eval(context))
        if contacts.shape[0] or bodies:
            updated = copy.copy(current)
            updated.contact_time = float(time)
            updated.contact_points_W = contacts.copy() if contacts.shape[0] else None
            updated.contact_bodies = tuple(bodies.body_names)
            state.get_mutable_abstract_state(self._state_index).set_value(updated)

    def _CalcPositions(self, context: Context, output: BasicVector) -> None:
        state = self.driver_state(context)
        time = context.get_time()
        q = np.zeros(self._num_positions)
        # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array matches
        # (here and in SetFromVector below).
        self._plant.SetPositionsInArray(self._panda, self.arm_positions(state, time), q)  # pyright: ignore[reportArgumentType]
        q[self._board_start] = state.plan.board_position(time)
        output.SetFromVector(q)  # pyright: ignore[reportArgumentType]


__all__ = [
    "BOARD_SIZE",
    "BOARD_TRAVEL",
    "BOARD_X",
    "CAMERA_EYE",
    "CAMERA_TARGET",
    "CAR_SIZE",
    "NOMINAL_TRAIN_POSE",
    "RESOLUTION",
    "SECOND_CAR_OFFSET",
    "AddTrainScene",
    "DriverState",
    "MotionPlan",
    "TrainScene",
    "TrainSceneDriver",
    "board_edge_y",
    "camera_pose",
    "engine_pose",
    "second_car_pose",
    "train_grid",
    "train_pose",
    "train_spec",
]
