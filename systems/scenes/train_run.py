"""The toy-train scenario run: build the diagram, look, act by a strategy, look on; P(one car) at every step.

The paper's robot demonstration (Sec. VI-C and Fig. 6 of Wong, Kaelbling and
Lozano-Perez, "Not Seeing Is Also Believing", ICRA 2014) as a Drake
simulation, on the scene of :mod:`drake_belief.systems.scenes.train`. A toy
train stands on a table; a camera across the table sees the engine's front,
and a board hides where a second car would stand. The object filter holds
both types (one car, two cars) at equal prior, and the occupancy grid
(1 m x 0.4 m x 0.2 m at 2 cm, 10^4 cells) what the camera and the arm found.
Fusion, asked at every step, gives P(one car):

- at the first look the question is open (the board hides the answer);
- ``strategy="board"``: the board slides away; the camera sees free space
  where the second car would be (one car), or sees the car (two cars);
- ``strategy="sweep"``: the Panda sweeps its hand through the board's shadow,
  where the types disagree. The cells wholly inside the hand held nothing
  (no contact): that rules the second car out. If the car is there the hand
  touches it: the contact is occupied evidence, the arm stops and withdraws
  (``contact="link"``: the arm knows only which link touched, a contact set);
- ``strategy="none"``: look on;
- ``strategy="auto"``: choose among looking, the board and the sweep by
  expected information gain per second of action
  (:func:`drake_belief.systems.actions.choose_action`).

:func:`run_train_scenario` is the run (``examples/train_demo.py`` is its
command line, with pictures; the evaluation harness calls it per scene);
:func:`build_train_scenario` builds the simulation alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.sensors import CameraInfo

from drake_belief.errors import InconsistentEvidenceError, InvalidParameterError
from drake_belief.grid import OccupancyGrid
from drake_belief.objects import ObjectSpec
from drake_belief.sensor_model import SensorModel
from drake_belief.systems._checks import check_unit_interval
from drake_belief.systems.builder import AddBeliefStack, BeliefStack
from drake_belief.systems.depth_noise import DepthNoiseOptions
from drake_belief.systems.messages import OccupancyMessage
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.options import OccupancyFilterOptions
from drake_belief.systems.planning import BeliefPlanningModel
from drake_belief.systems.replay import BeliefReplayRecorder
from drake_belief.systems.scenes import train as train_scene
from drake_belief.systems.scenes.train_actions import LOOK_DURATION, choose_train_action
from drake_belief.systems.scenes.train_result import Stage, TrainScenarioResult, sensor_report
from drake_belief.systems.scenes.train_sweep import TrainSweep, plan_sweep, planning_model
from drake_belief.systems.sensors import CONTACT_MODES, DetectableObject, check_clutter_rate
from drake_belief.voxel_grid import VoxelGrid

STRATEGIES = ("board", "sweep", "none", "auto")
ACTIONS = ("look", "board", "sweep")

# Timeline: the first look ends at LOOK_UNTIL; the action starts then.
LOOK_UNTIL = 1.0
SETTLE = 0.5  # seconds of looking on after the action
BOARD_SPEED = 0.15  # m/s (0.45 m of travel: 3 s)
PERIOD = 0.1  # camera, detector and filters at 10 Hz
PROGRESS_EVERY = 0.5  # seconds of simulated time between progress lines

# The sensor model: OctoMap's, except that a cell seen free keeps at least 0.4
# (OctoMap: 0.12). At 2 cm a ray that crosses a cell says that the ray's part of
# the cell is empty, not the whole cell: a cell that a car's face passes through
# is crossed by rays that graze the car (through the gap between the cars, past
# its ends) although the car is there. With OctoMap's clamp every such cell of a
# true hypothesis' footprint costs it a factor 0.24, with this one 0.8, while a
# car's whole volume seen free (some 90 cells) still costs a false hypothesis
# 0.8^90 ~ 2e-9. Swept cells (wholly inside the robot) keep the grid's 0.001.
SENSOR_MODEL = SensorModel(clamping_min=0.4)
# Cells within this distance of a contact point get the contact's occupied
# evidence: the point is on the touched surface, and the object's cells are the
# cell there and the next one in.
CONTACT_RADIUS = 2.5 * train_scene.RESOLUTION
# A link contact's set (``--contact link``): the cells within (sqrt(3)/2) res + this of the touching
# body's geometry at the update, minus the swept ones (OccupancyFilterOptions.link_contact_padding).
LINK_CONTACT_PADDING = 0.5 * train_scene.RESOLUTION

# The demo's sensor errors when their flags are given without a value (each is off by default):
# a structured-light camera's depth (DepthNoiseOptions' Kinect v1 defaults: sigma(z) = 1.425e-3 z^2 m,
# 2 % invalid pixels, 50 % at depth edges), a detector that misses one seen object in five and
# reports one clutter object (at a random pose over the table) every ten frames.
DEFAULT_DEPTH_NOISE = DepthNoiseOptions()
DEFAULT_MISS_RATE = 0.2
DEFAULT_CLUTTER_RATE = 0.1

# The replay opens on its last frame (the answer) and does not play by itself:
# play it from Meshcat's controls (Open Controls > Animation > play).
AUTOPLAY = False
REPLAY_PERIOD = 0.5  # seconds between the replay's belief frames

# A close view: from inside the space the camera saw free, beside the engine,
# looking along the train. It is set first; the belief's visualiser (live) or
# replay recorder (--html) then frames the whole grid from above at three
# quarters (their default VisualizerOptions.camera_direction), so this view
# stays only with camera_direction=None.
VIEW_EYE = (0.66, -0.30, 0.08)
VIEW_TARGET = (0.48, 0.02, 0.04)


# -- the diagram ---------------------------------------------------------------------------------------
class WithoutRobotEvidence(LeafSystem):
    """The occupancy message with the robot's evidence removed (the ``robot_evidence=False`` ablation).

    .. pydrake_system::

        name: WithoutRobotEvidence
        input_ports:
        - occupancy
        output_ports:
        - occupancy

    The output is the input's grid with the swept mask cleared and no robot
    cells, so fusion sees the camera's evidence only (contacts, which the
    sweep on one car never makes, stay in the grid's log-odds and contact sets).
    """

    def __init__(self, grid: VoxelGrid):
        super().__init__()
        model = OccupancyMessage(OccupancyGrid(grid), np.zeros(grid.shape, dtype=bool))
        self._input = self.DeclareAbstractInputPort("occupancy", AbstractValue.Make(model))
        self._output = self.DeclareAbstractOutputPort(
            "occupancy",
            lambda: AbstractValue.Make(model),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._Calc,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.input_port_ticket(self._input.get_index())},
        )
        self._no_cells = np.zeros(grid.shape, dtype=bool)
        self._no_cells.setflags(write=False)

    def get_occupancy_input_port(self) -> InputPort:
        return self._input

    def get_occupancy_output_port(self) -> OutputPort:
        return self._output

    def _Calc(self, context: Context, output: AbstractValue) -> None:
        message = cast(OccupancyMessage, self._input.Eval(context))
        grid = message.occupancy
        if np.any(grid.swept):
            grid = grid.copy()
            grid.set_swept(self._no_cells)
        output.set_value(OccupancyMessage(grid, self._no_cells, message.contact_sets))


@dataclass
class TrainScenario:
    """The built simulation (see :func:`build_train_scenario`)."""

    diagram: object
    simulator: Simulator
    scene: train_scene.TrainScene
    stack: BeliefStack
    grid: VoxelGrid
    spec: ObjectSpec
    num_samples: int
    seed: int
    robot_evidence: bool
    meshcat: Meshcat | None = None
    illustration: MeshcatVisualizer | None = None
    ablation: WithoutRobotEvidence | None = None
    recorder: BeliefReplayRecorder | None = None
    planning_model: BeliefPlanningModel | None = None

    @property
    def context(self):
        return self.simulator.get_context()

    def occupancy(self) -> OccupancyMessage:
        """What fusion is given (after the ablation, if any)."""
        system = self.ablation if self.ablation is not None else self.stack.occupancy_filter
        return cast(
            OccupancyMessage, system.get_occupancy_output_port().Eval(system.GetMyContextFromRoot(self.context))
        )

    def fusion_result(self):
        fusion = self.stack.fusion
        return fusion.EvalFusion(fusion.GetMyContextFromRoot(self.context))

    def belief(self):
        system = self.stack.object_filter
        return system.get_object_belief_output_port().Eval(system.GetMyContextFromRoot(self.context))

    def posterior(self):
        """The core Posterior that BeliefFusion holds now (the hypotheses with their footprints)."""
        return self.fusion_result().posterior

    def driver_state(self) -> train_scene.DriverState:
        driver = self.scene.driver
        assert driver is not None, "AddTrainScene sets the driver"
        return driver.driver_state(driver.GetMyContextFromRoot(self.context))

    def set_plan(self, plan: train_scene.MotionPlan) -> None:
        driver = self.scene.driver
        assert driver is not None, "AddTrainScene sets the driver"
        driver.set_plan(driver.GetMyMutableContextFromRoot(self.simulator.get_mutable_context()), plan)


def build_train_scenario(
    *,
    cars: int,
    seed: int,
    camera_size: tuple[int, int] = (160, 120),
    num_samples: int = 64,
    robot_evidence: bool = True,
    meshcat: Meshcat | None = None,
    record: bool = False,
    depth_noise: DepthNoiseOptions | None = None,
    miss_rate: float = 0.0,
    clutter_rate: float = 0.0,
    contact: str = "point",
) -> TrainScenario:
    """Builds the scene, the belief stack and the simulator (see the module docstring).

    Args:
        cars: the true train's cars (1 or 2).
        seed: the scene (:func:`~drake_belief.systems.scenes.train.train_pose`), the detector's and fusion's seed.
        camera_size: the camera's width and height in pixels.
        num_samples: pose samples per type in fusion.
        robot_evidence: False for the ablation that ignores the arm's cells.
        meshcat: draw the scene there. Without ``record`` the library's
            MeshcatBeliefVisualizer draws the belief live; with it, a
            :class:`~drake_belief.systems.replay.BeliefReplayRecorder` collects the
            belief's colours for a small replay, and the scene's MeshcatVisualizer
            its bodies.
        record: record a replay into ``meshcat`` (which must be given).
        depth_noise: the camera's depth errors (``DEFAULT_DEPTH_NOISE``: a
            structured-light camera's), or None for exact depth.
        miss_rate: the probability that the detector misses the train when it sees it.
        clutter_rate: the detector's mean clutter reports per frame (a train at a random pose over the table).
        contact: how the arm senses a contact: ``"point"`` (where) or ``"link"`` (which link only; the
            occupancy filter keeps a contact set, and the driver stops on ``contact_bodies``).

    Raises:
        InvalidParameterError: ``record`` without a ``meshcat``, or a bad ``cars``, ``seed`` or ``contact``.
    """
    if record and meshcat is None:
        raise InvalidParameterError("record=True needs a meshcat to record into, got meshcat=None")
    builder = DiagramBuilder()
    pose = train_scene.train_pose(seed)
    scene = train_scene.AddTrainScene(builder, cars=cars, pose=pose)
    grid = train_scene.train_grid()
    spec = train_scene.train_spec()
    illustration = None
    if meshcat is not None:
        # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array matches.
        meshcat.SetCameraPose(np.array(VIEW_EYE), np.array(VIEW_TARGET))  # pyright: ignore[reportArgumentType]
        illustration = MeshcatVisualizer.AddToBuilder(
            builder, scene.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=0.1 if record else 1 / 32)
        )
    width, height = camera_size
    # The Panda's model the planner uses: the occupancy filter sweeps the cells its query finds along the
    # arm's motion between updates (the planner's own prediction of them).
    model = planning_model()
    assert scene.driver is not None, "AddTrainScene sets the driver"
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        objects=[spec],
        detectable_objects=[DetectableObject("train", scene.engine_body_index, type_likelihoods=(1.0, 1.0))],
        grid=grid,
        robot_model_instances=scene.robot_model_instances,
        X_PC=train_scene.camera_pose(),
        camera_info=CameraInfo(int(width), int(height), np.pi / 4),
        depth_range=(0.1, 2.0),
        body_poses=scene.body_poses_output_port,
        period=PERIOD,
        num_samples=num_samples,
        seed=seed,
        detection_probability=1.0 - float(miss_rate),
        clutter_rate=clutter_rate,
        depth_noise=depth_noise,
        occupancy_filter_options=OccupancyFilterOptions(
            sensor_model=SENSOR_MODEL, contact_radius=CONTACT_RADIUS, link_contact_padding=LINK_CONTACT_PADDING
        ),
        robot_query=RobotCellQuery(model.diagram, model.robot_model_instances, grid),
        robot_positions=scene.driver.get_positions_output_port(),
        meshcat=meshcat if not record else None,
        contact_mode=contact,
    )
    if contact == "link":
        sensed, driver_input = (
            stack.contact_sensor.get_contact_bodies_output_port(),
            scene.driver.get_contact_bodies_input_port(),
        )
    else:
        sensed, driver_input = stack.contact_sensor.get_contacts_output_port(), scene.driver.get_contacts_input_port()
    builder.Connect(sensed, driver_input)
    ablation = None
    if not robot_evidence:
        ablation = cast(WithoutRobotEvidence, builder.AddSystem(WithoutRobotEvidence(grid)))
        ablation.set_name("without_robot_evidence")
        builder.Disconnect(stack.occupancy_filter.get_occupancy_output_port(), stack.fusion.get_occupancy_input_port())
        builder.Connect(stack.occupancy_filter.get_occupancy_output_port(), ablation.get_occupancy_input_port())
        builder.Connect(ablation.get_occupancy_output_port(), stack.fusion.get_occupancy_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    # record without a meshcat was refused above
    recorder = BeliefReplayRecorder(meshcat, grid, len(spec.types)) if record and meshcat is not None else None
    return TrainScenario(
        diagram,
        simulator,
        scene,
        stack,
        grid,
        spec,
        num_samples,
        seed,
        robot_evidence,
        meshcat,
        illustration,
        ablation,
        recorder,
        model,
    )


# -- the actions -------------------------------------------------------------------------------------------
SweepPlanner = Callable[..., TrainSweep]
# The sweep planner: the posterior in, the Panda's trajectory out (the library's
# ``plan_disambiguating_sweep``, wrapped for the driver by :func:`plan_sweep`).
SWEEP_PLANNER: SweepPlanner = plan_sweep


# -- the run -----------------------------------------------------------------------------------------------
MIN_CAMERA_PIXELS, MAX_CAMERA_PIXELS = 8, 4096  # the camera's width and height, each


def check_scenario_arguments(
    *,
    cars: int,
    strategy: str,
    seed: int,
    board_speed: float,
    camera_size: tuple[int, int] = (160, 120),
    num_samples: int = 64,
    depth_noise: DepthNoiseOptions | None = None,
    miss_rate: float = 0.0,
    clutter_rate: float = 0.0,
    contact: str = "point",
) -> None:
    """Checks :func:`run_train_scenario`'s scene arguments (a caller may check them before writing anything).

    Raises:
        InvalidParameterError: a bad strategy, number of cars, seed, board speed, camera size (two integers
            from MIN_CAMERA_PIXELS to MAX_CAMERA_PIXELS), number of samples (a positive integer), depth noise
            (a DepthNoiseOptions or None), miss rate (in [0, 1]), clutter rate (non-negative) or contact mode
            (one of ``CONTACT_MODES``).
    """

    def integer(value: object) -> bool:
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)

    size = tuple(camera_size) if isinstance(camera_size, (tuple, list, np.ndarray)) else ()
    if len(size) != 2 or not all(integer(v) and MIN_CAMERA_PIXELS <= v <= MAX_CAMERA_PIXELS for v in size):
        raise InvalidParameterError(
            f"camera_size must be two integers (W, H) from {MIN_CAMERA_PIXELS} to {MAX_CAMERA_PIXELS}, "
            f"got {camera_size!r}"
        )
    if not integer(num_samples) or num_samples < 1:
        raise InvalidParameterError(f"num_samples must be a positive integer, got {num_samples!r}")
    if strategy not in STRATEGIES:
        raise InvalidParameterError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    if cars not in (1, 2):
        raise InvalidParameterError(f"cars must be 1 or 2, got {cars!r}")
    if not (isinstance(board_speed, (int, float)) and math.isfinite(board_speed) and board_speed > 0):
        raise InvalidParameterError(f"board_speed must be a positive number of m/s, got {board_speed!r}")
    train_scene.train_pose(seed)  # checks the seed
    if depth_noise is not None and not isinstance(depth_noise, DepthNoiseOptions):
        raise InvalidParameterError(f"depth_noise must be a DepthNoiseOptions or None, got {depth_noise!r}")
    check_unit_interval(miss_rate, "miss_rate")
    check_clutter_rate(clutter_rate)
    if not isinstance(contact, str) or contact not in CONTACT_MODES:
        raise InvalidParameterError(f"contact must be one of {CONTACT_MODES}, got {contact!r}")


def run_train_scenario(
    *,
    cars: int = 1,
    strategy: str = "auto",
    seed: int = 0,
    board_speed: float = BOARD_SPEED,
    robot_evidence: bool = True,
    camera_size: tuple[int, int] = (160, 120),
    num_samples: int = 64,
    meshcat: Meshcat | None = None,
    record: bool = False,
    verbose: bool = True,
    depth_noise: DepthNoiseOptions | None = None,
    miss_rate: float = 0.0,
    clutter_rate: float = 0.0,
    contact: str = "point",
) -> TrainScenarioResult:
    """Runs the scenario: look, act by ``strategy``, look on; P(one car) at every filter step.

    Args:
        cars: the true train's cars (1 or 2).
        strategy: "board", "sweep", "none" or "auto". When the planner finds
            no pass worth taking, "sweep" looks on instead and "auto" chooses
            between looking and the board; the report's ``sweep`` says so
            (``found`` False, and the planner's ``reason``).
        seed: the scene (0: the default pose; N: a random pose) and the detector's and fusion's seed.
        board_speed: the board's speed in m/s.
        robot_evidence: False for the ablation that ignores the arm's cells.
        camera_size: the camera's width and height in pixels.
        num_samples: pose samples per type in fusion.
        meshcat: draw in this Meshcat: live, in real time, without ``record``.
        record: record a replay into ``meshcat`` (as fast as it simulates); the
            recording is published when the run ends (``meshcat.StaticHtml()`` is then the replay's page).
        verbose: print the stages and progress.
        depth_noise, miss_rate, clutter_rate: the sensors' errors, as
            :func:`build_train_scenario` (all off by default).
        contact: ``"point"`` (default) or ``"link"``, as :func:`build_train_scenario`.

    Returns:
        A :class:`TrainScenarioResult`; its :meth:`~TrainScenarioResult.report` is the
        JSON report (``truth_cars``, ``strategy``, ``seed``, ``times``,
        ``p_one_car``, ``p_one_car_initial``, ``p_one_car_final``, ``contact``,
        ``chosen_action``, ``realtime_factor``, ``consistent``, ``stages``,
        ``choice`` (auto's gains), ``sweep`` (the planner's figures),
        ``sensors`` (the sensor errors asked for, and what the detector and the
        object filter's gate counted), ...). For
        the same arguments every field is the same from run to run (the scene,
        the detector, fusion and the planner are seeded or deterministic),
        except the wall-clock ones: ``realtime_factor``, ``wall_seconds`` and ``planning_seconds``.
        Safe to call from worker processes (nothing global is changed; Meshcat
        only with ``meshcat``).

    Raises:
        InvalidParameterError: a bad strategy, number of cars, speed, seed, camera
            size or number of samples, or ``record`` without a ``meshcat`` (checked
            before anything is simulated).
        InconsistentEvidenceError: the evidence ruled out every hypothesis on the way.
    """
    check_scenario_arguments(
        cars=cars,
        strategy=strategy,
        seed=seed,
        board_speed=board_speed,
        camera_size=camera_size,
        num_samples=num_samples,
        depth_noise=depth_noise,
        miss_rate=miss_rate,
        clutter_rate=clutter_rate,
        contact=contact,
    )
    if record and meshcat is None:
        raise InvalidParameterError("record=True needs a meshcat to record into, got meshcat=None")
    say = print if verbose else (lambda *args, **kwargs: None)

    demo = build_train_scenario(
        cars=cars,
        seed=seed,
        camera_size=camera_size,
        num_samples=num_samples,
        robot_evidence=robot_evidence,
        meshcat=meshcat,
        record=record,
        depth_noise=depth_noise,
        miss_rate=miss_rate,
        clutter_rate=clutter_rate,
        contact=contact,
    )
    simulator = demo.simulator
    if meshcat is not None and not record:
        simulator.set_target_realtime_rate(1.0)
    if demo.meshcat is not None:
        say(f"Meshcat: {demo.meshcat.web_url()}")
    if record:
        assert demo.illustration is not None, "a meshcat (which record needs) gets the illustration"
        demo.illustration.StartRecording()

    times: list[float] = []
    p_one: list[float] = []
    stages: list[Stage] = []
    consistent = True
    last_progress = [-1.0]

    def sample(label: str = "") -> float:
        nonlocal consistent
        result = demo.fusion_result()
        if not result.object_posterior.consistent:
            consistent = False
            raise InconsistentEvidenceError([0], ["train"], result.object_posterior.message)
        value = float(result.object_posterior.type_probabilities[0][0])
        now = float(demo.context.get_time())
        if not times or now > times[-1] + 1e-9:
            times.append(now)
            p_one.append(value)
            if demo.recorder is not None and (
                not demo.recorder.times or now >= demo.recorder.times[-1] + REPLAY_PERIOD - 1e-9
            ):
                demo.recorder.add(now, result.occupancy_posterior)
        if now >= last_progress[0] + PROGRESS_EVERY - 1e-9:
            last_progress[0] = now
            say(f"  t = {now:4.1f} s  P(one car) = {value:.3f}{'  ' + label if label else ''}")
        return value

    def stage(name: str) -> Stage:
        value = sample()
        taken = Stage(name, float(demo.context.get_time()), value, demo.fusion_result().occupancy_posterior)
        stages.append(taken)
        say(f"{name} (t = {taken.time:.1f} s): P(one car) = {value:.3f}")
        return taken

    def advance(until: float, label: str) -> None:
        now = demo.context.get_time()
        for t in np.arange(now + PERIOD, until + 1e-9, PERIOD):
            simulator.AdvanceTo(float(t))
            sample(label)
            if demo.driver_state().contact_time is not None and not any(s.name == "contact" for s in stages):
                stage("contact")

    wall_start = time.perf_counter()
    simulator.Initialize()
    advance(LOOK_UNTIL, "looking")
    stage("first look")
    marks = {"first look": LOOK_UNTIL}

    action = strategy
    choice = sweep = None
    posterior = None
    planning_start = time.perf_counter()
    if strategy in ("sweep", "auto"):
        posterior = demo.posterior()
        # Knots on the filters' updates: the filter records the motion as the planner predicted it.
        sweep = SWEEP_PLANNER(posterior, start_time=LOOK_UNTIL, model=demo.planning_model, period=PERIOD)
        if not sweep.found:
            say(f"sweep: no pass worth taking ({sweep.figures.get('reason')}); looking on instead")
            if strategy == "sweep":
                action = "look"
    if strategy == "auto":
        assert posterior is not None, "the auto strategy asks for the posterior above"
        found = sweep if sweep is not None and sweep.found else None
        choice = choose_train_action(
            posterior, demo.occupancy(), found, board_speed=board_speed, train_pose=demo.scene.pose
        )
        action = choice.action
        say(f"auto: expected information gain per second: {choice.reason}; chose {action!r}")
    planning = time.perf_counter() - planning_start  # the simulation waits while the robot plans
    plan = train_scene.MotionPlan(board_speed=board_speed)
    if action == "board":
        plan.board_start = LOOK_UNTIL
        end = LOOK_UNTIL + train_scene.BOARD_TRAVEL / board_speed
    elif action == "sweep":
        assert sweep is not None and sweep.trajectory is not None, "the sweep is taken only when a pass was found"
        plan.arm = sweep.trajectory
        end = sweep.trajectory.end_time()
    else:
        end = LOOK_UNTIL + LOOK_DURATION
    demo.set_plan(plan)
    marks[f"{action} starts" if action not in ("none", "look") else "looking on"] = LOOK_UNTIL

    doing = "looking on" if action in ("none", "look") else action
    middle = LOOK_UNTIL + 0.5 * (end - LOOK_UNTIL)
    if action == "sweep" and sweep is not None:  # the hand in the shadow: the middle of the pass
        middle = 0.5 * (sweep.figures["pass_start"] + sweep.figures["pass_end"])
    advance(middle, doing)
    if demo.driver_state().contact_time is None:
        stage(f"during {doing}")
    advance(end, doing)
    contact_time = demo.driver_state().contact_time
    if contact_time is not None:
        marks["contact"] = contact_time
        driver = demo.scene.driver
        assert driver is not None, "AddTrainScene sets the driver"
        withdrawn = driver.withdrawn_time(demo.driver_state())
        assert withdrawn is not None, "the driver records a contact only while the arm follows a plan"
        end = max(end, withdrawn)
        advance(end, "withdrawing")
    marks["done"] = end
    advance(end + SETTLE, "looking on")
    final = stage(f"after {doing}")
    wall = time.perf_counter() - wall_start
    simulated = float(demo.context.get_time())

    if record:
        assert demo.recorder is not None and demo.meshcat is not None and demo.illustration is not None
        demo.recorder.add(simulated, demo.fusion_result().occupancy_posterior)
        demo.recorder.send()
        if not AUTOPLAY:
            demo.meshcat.get_mutable_recording().set_autoplay(False)
        demo.illustration.StopRecording()
        demo.illustration.PublishRecording()
    detector = demo.stack.detector
    assert detector is not None  # the train scene's stack adds its simulated detector
    result = TrainScenarioResult(
        truth_cars=cars,
        strategy=strategy,
        seed=seed,
        times=times,
        p_one_car=p_one,
        p_one_car_initial=stages[0].p_one_car,
        p_one_car_final=final.p_one_car,
        contact=contact_time is not None,
        chosen_action=choice.action if choice else None,
        realtime_factor=simulated / (wall - planning),
        consistent=consistent,
        robot_evidence=robot_evidence,
        train_pose=demo.scene.pose,
        stages=[{"name": s.name, "time": s.time, "p_one_car": s.p_one_car} for s in stages],
        choice=choice.as_dict() if choice else None,
        sweep=sweep.figures if sweep else None,
        contact_time=contact_time,
        simulated_seconds=simulated,
        wall_seconds=wall,
        planning_seconds=planning,
        action_time=simulated - LOOK_UNTIL - SETTLE,
        snapshots=stages,
        marks=marks,
        replay_frames=len(demo.recorder.frames) if demo.recorder is not None else 0,
        replay_meshes=demo.recorder.num_meshes if demo.recorder is not None else 0,
        sensors=sensor_report(
            detector.detector_state(detector.GetMyContextFromRoot(demo.context)),
            demo.stack.object_filter.get_filter_state(demo.stack.object_filter.GetMyContextFromRoot(demo.context)),
            depth_noise,
            miss_rate,
            clutter_rate,
        )
        | {"contact": contact, "contact_sets": [int(cells.size) for cells in demo.occupancy().contact_sets]},
    )
    say(
        f"truth: {cars} car{'s' if cars == 2 else ''}; P(one car): first look {result.p_one_car_initial:.3f}, "
        f"final {result.p_one_car_final:.3f}; contact: {result.contact}; "
        f"{simulated:.1f} s simulated in {wall - planning:.1f} s (real-time factor {result.realtime_factor:.2f}), "
        f"planning {planning:.1f} s"
    )
    if depth_noise is not None or miss_rate or clutter_rate:
        counts = result.sensors or {}
        say(
            f"sensors: depth noise {'on' if depth_noise is not None else 'off'}, miss rate {miss_rate:g}, "
            f"clutter rate {clutter_rate:g}; detector missed {counts.get('detector_missed')}, reported "
            f"{counts.get('detector_clutter')} clutter; the filter integrated {counts.get('detections_integrated')} "
            f"detections and its gate rejected {counts.get('rejected_detections')}"
        )
    return result


__all__ = [
    "ACTIONS",
    "BOARD_SPEED",
    "CONTACT_MODES",
    "CONTACT_RADIUS",
    "LINK_CONTACT_PADDING",
    "DEFAULT_CLUTTER_RATE",
    "DEFAULT_DEPTH_NOISE",
    "DEFAULT_MISS_RATE",
    "LOOK_DURATION",
    "LOOK_UNTIL",
    "MAX_CAMERA_PIXELS",
    "MIN_CAMERA_PIXELS",
    "PERIOD",
    "SENSOR_MODEL",
    "SETTLE",
    "STRATEGIES",
    "TrainScenario",
    "WithoutRobotEvidence",
    "build_train_scenario",
    "check_scenario_arguments",
    "run_train_scenario",
]
