"""The toy train: one car or two? Settled by moving the board, by sweeping the arm, or by the robot's choice.

The paper's robot demonstration (Sec. VI-C and Fig. 6 of Wong, Kaelbling and
Lozano-Perez, "Not Seeing Is Also Believing", ICRA 2014) as a Drake simulation.
A toy train stands on a table; a camera across the table sees the engine's
front, and a board hides where a second car would stand. The object filter
holds both types (one car, two cars) at equal prior, and the occupancy grid
(1 m x 0.4 m x 0.2 m at 2 cm, 10^4 cells) what the camera and the arm found.
Fusion, asked at every step, gives P(one car):

- at the first look the question is open (the board hides the answer);
- ``--strategy board``: the board slides away; the camera sees free space
  where the second car would be (one car), or sees the car (two cars);
- ``--strategy sweep``: the Panda sweeps its hand through the board's shadow,
  where the types disagree. The cells wholly inside the hand held nothing
  (no contact): that rules the second car out. If the car is there the hand
  touches it: the contact is occupied evidence, the arm stops and withdraws;
- ``--strategy none``: look on;
- ``--strategy auto``: choose among looking, the board and the sweep by
  expected information gain per second of action (it prints the gains).

Example:
    python examples/train_demo.py                                 # one car, auto
    python examples/train_demo.py --cars 2 --strategy sweep       # the contact path
    python examples/train_demo.py --strategy board --seed 3 --out pictures --report report.json
    python examples/train_demo.py --strategy sweep --html replay.html   # a standalone Meshcat replay
    python examples/train_demo.py --meshcat                       # watch live (localhost), in real time

The pictures (``--out``) are the paper's Fig. 6(e)-(i): the grid seen from
above, its vertical axis collapsed; yellow: seen free (or swept by the arm);
black: seen occupied; blue: inferred from one car; green: inferred from two
cars; red: the robot; darker where more likely. The robot stands below each
picture, the camera and the board above it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling modules, when imported from elsewhere

import train_belief  # noqa: E402
import train_scene  # noqa: E402
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder, LeafSystem  # noqa: E402
from pydrake.systems.sensors import CameraInfo  # noqa: E402

from drake_belief.errors import InconsistentEvidenceError, InvalidParameterError  # noqa: E402
from drake_belief.grid import SensorModel  # noqa: E402
from drake_belief.planning import expected_information_gain  # noqa: E402
from drake_belief.systems import AddBeliefStack, OccupancyFilterOptions  # noqa: E402
from drake_belief.systems.messages import OccupancyMessage  # noqa: E402
from drake_belief.systems.planning import class_coverage  # noqa: E402
from drake_belief.systems.sensors import DetectableObject  # noqa: E402
from drake_belief.systems.visualizer import FREE_COLOR, OCCUPIED_COLOR, ROBOT_COLOR, type_color  # noqa: E402

STRATEGIES = ("board", "sweep", "none", "auto")
ACTIONS = ("look", "board", "sweep")

# Timeline: the first look ends at LOOK_UNTIL; the action starts then.
LOOK_UNTIL = 1.0
SETTLE = 0.5  # seconds of looking on after the action
LOOK_DURATION = 2.0  # the "look" action (and the "none" strategy) looks on this long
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

FIGURE_DPI = 110
# The replay opens on its last frame (the answer) and does not play by itself:
# play it from Meshcat's controls (Open Controls > Animation > play).
AUTOPLAY = False
REPLAY_PERIOD = 0.5  # seconds between the replay's belief frames

# The Meshcat's initial view: from inside the space the camera saw free, beside
# the engine, looking along the train. Voxel faces point outwards and are drawn
# front side only, so from in here the yellow free cells are invisible and the
# train's cells (blue, green), the black board and the red arm show; zoom out to
# see the free space itself.
VIEW_EYE = (0.66, -0.30, 0.08)
VIEW_TARGET = (0.48, 0.02, 0.04)


# -- bad input ---------------------------------------------------------------------------------------
def check_writable_file(path: Path | None, argument: str) -> None:
    """Fails now (before the simulation) when ``path`` could not be written.

    Raises:
        InvalidParameterError: the parent is not a writable directory, or the path is a directory.
    """
    if path is None:
        return
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InvalidParameterError(f"{argument} {str(path)!r} is a directory, not a file")
    if not parent.is_dir():
        raise InvalidParameterError(f"{argument} {str(path)!r}: the directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InvalidParameterError(f"{argument} {str(path)!r} is not writable")


def prepare_out_dir(path: Path | None) -> None:
    """Creates ``--out`` (with its parents) and checks that files can be written there.

    Raises:
        InvalidParameterError: it cannot be created or written to.
    """
    if path is None:
        return
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InvalidParameterError(f"--out {str(path)!r} cannot be created: {error.strerror}") from None
    if not os.access(path, os.W_OK):
        raise InvalidParameterError(f"--out {str(path)!r} is not writable")


# -- the diagram ---------------------------------------------------------------------------------------
class WithoutRobotEvidence(LeafSystem):
    """The occupancy message with the robot's evidence removed (the ``--no-robot-evidence`` ablation).

    .. pydrake_system::

        name: WithoutRobotEvidence
        input_ports:
        - occupancy
        output_ports:
        - occupancy

    The output is the input's grid with the swept mask cleared and no robot
    cells, so fusion sees the camera's evidence only (contacts, which the
    sweep on one car never makes, stay in the grid's log-odds).
    """

    def __init__(self, grid):
        super().__init__()
        from drake_belief.grid import OccupancyGrid

        model = OccupancyMessage(OccupancyGrid(grid), np.zeros(grid.shape, dtype=bool))
        from pydrake.common.value import AbstractValue

        self._input = self.DeclareAbstractInputPort("occupancy", AbstractValue.Make(model))
        self._output = self.DeclareAbstractOutputPort(
            "occupancy",
            lambda: AbstractValue.Make(model),
            self._Calc,
            prerequisites_of_calc={self.input_port_ticket(self._input.get_index())},
        )
        self._no_cells = np.zeros(grid.shape, dtype=bool)
        self._no_cells.setflags(write=False)

    def get_occupancy_input_port(self):
        return self._input

    def get_occupancy_output_port(self):
        return self._output

    def _Calc(self, context, output) -> None:
        message = self._input.Eval(context)
        grid = message.occupancy
        if np.any(grid.swept):
            grid = grid.copy()
            grid.set_swept(self._no_cells)
        output.set_value(OccupancyMessage(grid, self._no_cells))


@dataclass
class Demo:
    """The built simulation (see :func:`build`)."""

    diagram: object
    simulator: Simulator
    scene: train_scene.TrainScene
    stack: object
    grid: object
    spec: object
    num_samples: int
    seed: int
    robot_evidence: bool
    meshcat: Meshcat | None = None
    illustration: MeshcatVisualizer | None = None
    ablation: WithoutRobotEvidence | None = None
    recorder: ReplayRecorder | None = None

    @property
    def context(self):
        return self.simulator.get_context()

    def occupancy(self) -> OccupancyMessage:
        """What fusion is given (after the ablation, if any)."""
        system = self.ablation if self.ablation is not None else self.stack.occupancy_filter
        return system.get_occupancy_output_port().Eval(system.GetMyContextFromRoot(self.context))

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
        return driver.driver_state(driver.GetMyContextFromRoot(self.context))

    def set_plan(self, plan: train_scene.MotionPlan) -> None:
        driver = self.scene.driver
        driver.set_plan(driver.GetMyMutableContextFromRoot(self.simulator.get_mutable_context()), plan)


def build(
    *,
    cars: int,
    seed: int,
    camera_size: tuple[int, int] = (160, 120),
    num_samples: int = 64,
    robot_evidence: bool = True,
    meshcat: bool = False,
    record: bool = False,
) -> Demo:
    """Builds the scene, the belief stack and the simulator (see the module docstring).

    With ``meshcat`` (and no ``record``) the library's MeshcatBeliefVisualizer
    draws live; with ``record`` a :class:`ReplayRecorder` collects the belief's
    colours for a small replay, and the scene's MeshcatVisualizer its bodies.
    """
    builder = DiagramBuilder()
    pose = train_scene.train_pose(seed)
    scene = train_scene.AddTrainScene(builder, cars=cars, pose=pose)
    grid = train_scene.train_grid()
    spec = train_scene.train_spec()
    viewer = illustration = None
    if meshcat or record:
        viewer = Meshcat(MeshcatParams(host="localhost"))
        viewer.SetCameraPose(np.array(VIEW_EYE), np.array(VIEW_TARGET))
        illustration = MeshcatVisualizer.AddToBuilder(
            builder, scene.scene_graph, viewer, MeshcatVisualizerParams(publish_period=0.1 if record else 1 / 32)
        )
    width, height = camera_size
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
        occupancy_filter_options=OccupancyFilterOptions(sensor_model=SENSOR_MODEL, contact_radius=CONTACT_RADIUS),
        meshcat=viewer if meshcat and not record else None,
    )
    builder.Connect(stack.contact_sensor.get_contacts_output_port(), scene.driver.get_contacts_input_port())
    ablation = None
    if not robot_evidence:
        ablation = builder.AddSystem(WithoutRobotEvidence(grid))
        ablation.set_name("without_robot_evidence")
        builder.Disconnect(stack.occupancy_filter.get_occupancy_output_port(), stack.fusion.get_occupancy_input_port())
        builder.Connect(stack.occupancy_filter.get_occupancy_output_port(), ablation.get_occupancy_input_port())
        builder.Connect(ablation.get_occupancy_output_port(), stack.fusion.get_occupancy_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    recorder = ReplayRecorder(viewer, grid, len(spec.types)) if record else None
    return Demo(
        diagram,
        simulator,
        scene,
        stack,
        grid,
        spec,
        num_samples,
        seed,
        robot_evidence,
        viewer,
        illustration,
        ablation,
        recorder,
    )


# -- the actions -------------------------------------------------------------------------------------------
SweepPlanner = Callable[..., train_belief.TrainSweep]
# The sweep planner: the posterior in, the Panda's trajectory out (the library's
# ``plan_disambiguating_sweep``, wrapped for the driver by train_belief.plan_sweep).
SWEEP_PLANNER: SweepPlanner = train_belief.plan_sweep


def revealed_cells(demo: Demo, occupancy: OccupancyMessage) -> np.ndarray:
    """Flat cells the camera would see once the board is gone: unobserved cells whose sight line crosses the board.

    A cell counts when the segment from the camera to its centre passes through
    the board's rectangle (at its current place) and, past the board, through no
    cell that the grid holds occupied (p_j >= 0.5, e.g. the engine's visible face).
    """
    grid = demo.grid
    eye = np.asarray(train_scene.CAMERA_EYE)
    centres = grid.cell_centers().reshape(-1, 3)
    observed = np.asarray(occupancy.occupancy.observed).reshape(-1)
    probabilities = occupancy.occupancy.probabilities().reshape(-1)
    candidates = np.flatnonzero(~observed)
    edge = train_scene.board_edge_y(demo.scene.pose)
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
    blocked = np.zeros(candidates.shape[0], dtype=bool)
    occupied = observed & (probabilities >= 0.5)
    for f in np.linspace(0.02, 0.98, 60):
        points = eye + f * (centres[candidates] - eye)
        inside = grid.contains_point(points)
        flat = np.full(points.shape[0], -1)
        flat[inside] = grid.point_to_flat_index(points[inside])
        # The board's own cells (it stands in the grid's last row) do not count: it is what moves away.
        past_board = points[:, 0] < train_scene.BOARD_X - 0.5 * train_scene.BOARD_SIZE[0] - grid.resolution
        hit = inside & past_board & (flat != candidates)
        blocked[hit] |= occupied[flat[hit]]
    return candidates[~blocked]


@dataclass
class Choice:
    """What ``auto`` computed: per action, the expected gain (bits), its duration (s) and the rate."""

    action: str
    gains: dict[str, float]
    durations: dict[str, float]
    rates: dict[str, float]
    reason: str

    def as_dict(self) -> dict:
        return {
            "action": self.action,
            "gains_bits": self.gains,
            "durations_s": self.durations,
            "bits_per_second": self.rates,
            "reason": self.reason,
        }


def sweep_stuff_cells(posterior) -> np.ndarray:
    """Where the sweep's contact may come from stuff: cells observed (or swept) with p_j >= 0.5.

    The reading :func:`~drake_belief.systems.planning.plan_disambiguating_sweep`
    uses (its ``stuff_threshold``): the board and the engine's seen face count,
    cells seen free and the unobserved shadow do not (counted at the prior, the
    shadow's hundreds of cells would make contact with *something* all but certain).
    """
    known = posterior.observed | posterior.swept
    return known & (posterior.evidence_probabilities() >= 0.5)


def choose_action(demo: Demo, posterior, sweep: train_belief.TrainSweep | None, *, board_speed: float) -> Choice:
    """Expected information gain per second of each action (look on, move the board, sweep), best first.

    Every gain is the library's :func:`~drake_belief.expected_information_gain`
    of the type (:func:`train_belief.type_key`) for a binary outcome over a cell set:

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
    """
    occupancy = demo.occupancy()
    gains, durations, notes = {}, {}, {}
    gains["look"] = 0.0
    durations["look"] = LOOK_DURATION
    class_probability, coverage = class_coverage(posterior, 0, train_belief.type_key)
    disagree = (
        np.flatnonzero(np.abs(coverage[1] - coverage[0]) >= 0.05)
        if coverage.shape[0] == 2
        else np.zeros(0, dtype=np.int64)
    )
    revealed = np.intersect1d(revealed_cells(demo, occupancy), disagree)
    no_stuff = np.zeros(demo.grid.shape, dtype=bool)
    gains["board"] = expected_information_gain(posterior, revealed, 0, train_belief.type_key, stuff_cells=no_stuff)
    durations["board"] = train_scene.BOARD_TRAVEL / board_speed
    notes["board"] = f" ({revealed.size} revealed cells where the types disagree)"
    if sweep is not None:
        stuff = sweep_stuff_cells(posterior)
        gains["sweep"] = expected_information_gain(
            posterior, sweep.swept_cells, 0, train_belief.type_key, stuff_cells=stuff
        )
        durations["sweep"] = sweep.figures["duration"]
        notes["sweep"] = (
            f" ({sweep.swept_cells.size} cells inside the arm, "
            f"{int(np.count_nonzero(stuff.reshape(-1)[sweep.swept_cells]))} of them seen occupied)"
        )
    rates = {a: gains[a] / durations[a] for a in gains}
    best = max(rates, key=lambda a: (rates[a], a != "look"))
    if rates[best] <= 0:
        best = "look"
    reason = ", ".join(
        f"{a}: {gains[a]:.3f} bit in {durations[a]:.1f} s = {rates[a]:.3f} bit/s{notes.get(a, '')}" for a in gains
    )
    return Choice(best, gains, durations, rates, reason)


# -- pictures (in the belief visualiser's colours) ------------------------------------------------------------


def top_down_rgb(posterior_message, *, min_probability: float = 0.02, surface_layers: int = 1) -> np.ndarray:
    """(nx, ny, 3) picture of the grid from above (Fig. 6(e)-(i)): the vertical axis collapsed.

    Per column: red if a cell is inside the robot, else black if one is seen
    occupied (the grid's p_j >= 0.5) above the table's ``surface_layers``, else the colour of the likelier type
    covering it (blue one car, green two cars) shaded by P(a cell of the column
    is that type's), darker where more likely, else yellow if one is seen free
    or swept, else white (unknown).
    """
    observed = np.asarray(posterior_message.observed, dtype=bool)
    p = np.asarray(posterior_message.grid_probabilities)
    swept = np.asarray(posterior_message.swept, dtype=bool) if posterior_message.swept is not None else False
    free = ((observed & (p < 0.5)) | swept).any(axis=2)
    # The first layer holds the table's own surface (see train_scene.train_spec): not drawn black.
    occupied = (observed & (p >= 0.5) & ~swept)[:, :, surface_layers:].any(axis=2)
    robot = np.asarray(posterior_message.robot_cells, dtype=bool).any(axis=2)
    type_cells = np.asarray(posterior_message.object_type_cells[0], dtype=np.float64).max(axis=3)  # (T, nx, ny)
    image = np.ones(free.shape + (3,))
    image[free] = FREE_COLOR
    best = np.argmax(type_cells, axis=0)
    value = np.take_along_axis(type_cells, best[None], axis=0)[0]
    inferred = value >= min_probability
    for t in range(type_cells.shape[0]):
        rgb = np.array(type_color(t))
        mask = inferred & (best == t)
        shade = 0.25 + 0.75 * value[mask]
        image[mask] = (1.0 - shade[:, None]) * 1.0 + shade[:, None] * rgb * (1.15 - 0.5 * value[mask][:, None])
    image[occupied] = OCCUPIED_COLOR
    image[robot] = ROBOT_COLOR
    return np.clip(image, 0.0, 1.0)


@dataclass
class Stage:
    """A picture's moment: name, time, P(one car) and the occupancy posterior then."""

    name: str
    time: float
    p_one_car: float
    occupancy_posterior: object


def write_pictures(out: Path, stages: Sequence[Stage], times, p_one, marks: dict[str, float], title: str) -> list[Path]:
    """The Fig. 6-style pictures of each stage, all stages side by side, and the P(one car) plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    grid = stages[0].occupancy_posterior.grid
    lower, upper = grid.lower, grid.upper
    extent = (lower[1], upper[1], lower[0], upper[0])  # y across, x up: the robot below
    figure, axes = plt.subplots(1, len(stages), figsize=(3.3 * len(stages), 2.2), squeeze=False)
    for k, (stage, axis) in enumerate(zip(stages, axes[0])):
        picture = top_down_rgb(stage.occupancy_posterior)
        axis.imshow(picture, origin="lower", extent=extent, interpolation="nearest")
        letter = chr(ord("a") + k)
        axis.set_title(
            f"({letter}) {stage.name}, t = {stage.time:.1f} s\nP(one car) = {stage.p_one_car:.2f}", fontsize=8
        )
        axis.set_xlabel("y (m)", fontsize=7)
        axis.set_ylabel("x (m)", fontsize=7)
        axis.tick_params(labelsize=6)
        single, single_axis = plt.subplots(figsize=(4.4, 2.3))
        single_axis.imshow(picture, origin="lower", extent=extent, interpolation="nearest")
        single_axis.set_title(f"{stage.name}, t = {stage.time:.1f} s: P(one car) = {stage.p_one_car:.2f}", fontsize=8)
        single_axis.set_xlabel("y (m)", fontsize=7)
        single_axis.set_ylabel("x (m)", fontsize=7)
        single_axis.tick_params(labelsize=6)
        single.tight_layout()
        path = out / f"train_stage_{k}_{stage.name.replace(' ', '_')}.png"
        single.savefig(path, dpi=FIGURE_DPI)
        plt.close(single)
        written.append(path)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    path = out / "train_stages.png"
    figure.savefig(path, dpi=FIGURE_DPI)
    plt.close(figure)
    written.append(path)

    figure, axis = plt.subplots(figsize=(5.0, 2.6))
    axis.plot(times, p_one, color="tab:blue", lw=1.5)
    axis.axhline(0.5, color="0.6", lw=0.8, ls=":")
    moments: dict[float, list[str]] = {}
    for name, moment in marks.items():
        moments.setdefault(round(float(moment), 3), []).append(name)
    for k, (moment, names) in enumerate(sorted(moments.items())):
        axis.axvline(moment, color="0.3", lw=0.8, ls="--")
        axis.text(moment, 1.02 + 0.06 * (k % 2), " / ".join(names), fontsize=7, ha="center", va="bottom")
    axis.set_ylim(-0.02, 1.2)
    axis.set_xlabel("simulated time (s)", fontsize=8)
    axis.set_ylabel("P(one car)", fontsize=8)
    axis.set_title(title, fontsize=8, pad=14)
    axis.tick_params(labelsize=7)
    figure.tight_layout()
    path = out / "train_p_one_car.png"
    figure.savefig(path, dpi=FIGURE_DPI)
    plt.close(figure)
    written.append(path)
    return written


# -- the run -----------------------------------------------------------------------------------------------
@dataclass
class TrainDemoResult:
    """What :func:`run` measured (the report's content).

    ``realtime_factor`` is simulated seconds per wall-clock second of the
    simulation itself; the simulation waits while the robot plans (the sweep,
    ``auto``'s gains), and that time is ``planning_seconds``, apart
    (``wall_seconds`` holds both).
    """

    truth_cars: int
    strategy: str
    seed: int
    times: list[float]
    p_one_car: list[float]
    p_one_car_initial: float
    p_one_car_final: float
    contact: bool
    chosen_action: str | None
    realtime_factor: float
    consistent: bool
    robot_evidence: bool
    train_pose: tuple[float, float, float]
    stages: list[dict] = field(default_factory=list)
    choice: dict | None = None
    sweep: dict | None = None
    contact_time: float | None = None
    simulated_seconds: float = 0.0
    wall_seconds: float = 0.0
    planning_seconds: float = 0.0
    written: list[str] = field(default_factory=list)

    def report(self) -> dict:
        return {
            "truth_cars": self.truth_cars,
            "strategy": self.strategy,
            "seed": self.seed,
            "times": self.times,
            "p_one_car": self.p_one_car,
            "p_one_car_initial": self.p_one_car_initial,
            "p_one_car_final": self.p_one_car_final,
            "contact": self.contact,
            "contact_time": self.contact_time,
            "chosen_action": self.chosen_action,
            "realtime_factor": self.realtime_factor,
            "simulated_seconds": self.simulated_seconds,
            "wall_seconds": self.wall_seconds,
            "planning_seconds": self.planning_seconds,
            "consistent": self.consistent,
            "robot_evidence": self.robot_evidence,
            "train_pose": list(self.train_pose),
            "stages": self.stages,
            "choice": self.choice,
            "sweep": self.sweep,
        }


def run(
    *,
    cars: int = 1,
    strategy: str = "auto",
    seed: int = 0,
    board_speed: float = BOARD_SPEED,
    robot_evidence: bool = True,
    meshcat: bool = False,
    html_out: str | Path | None = None,
    out: str | Path | None = None,
    report_out: str | Path | None = None,
    camera_size: tuple[int, int] = (160, 120),
    num_samples: int = 64,
    verbose: bool = True,
) -> TrainDemoResult:
    """Runs the demo: look, act by ``strategy``, look on; P(one car) at every filter step.

    Args:
        cars: the true train's cars (1 or 2).
        strategy: "board", "sweep", "none" or "auto".
        seed: the scene (0: the default pose; N: a random pose) and the detector's and fusion's seed.
        board_speed: the board's speed in m/s.
        robot_evidence: False for the ablation that ignores the arm's cells.
        meshcat: draw live in a Meshcat (localhost), in real time.
        html_out: write a standalone Meshcat replay there.
        out: write the pictures into this directory (created).
        report_out: write the JSON report there.
        camera_size: the camera's width and height in pixels.
        num_samples: pose samples per type in fusion.
        verbose: print the stages and progress.

    Returns:
        A :class:`TrainDemoResult`; its :meth:`~TrainDemoResult.report` is the
        ``--report`` JSON (``truth_cars``, ``strategy``, ``seed``, ``times``,
        ``p_one_car``, ``p_one_car_initial``, ``p_one_car_final``, ``contact``,
        ``chosen_action``, ``realtime_factor``, ``consistent``, ``stages``,
        ``choice`` (auto's gains), ``sweep`` (the planner's figures), ...). For
        the same arguments every field is the same from run to run (the scene,
        the detector, fusion and the planner are seeded or deterministic),
        except the wall-clock ones: ``realtime_factor`` and ``wall_seconds``.
        Safe to call from worker processes (nothing global is changed; Meshcat
        only with ``meshcat`` or ``html_out``).

    Raises:
        InvalidParameterError: a bad strategy, number of cars, speed or output path
            (checked before anything is simulated).
        InconsistentEvidenceError: the evidence ruled out every hypothesis on the way.
    """
    if strategy not in STRATEGIES:
        raise InvalidParameterError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    if cars not in (1, 2):
        raise InvalidParameterError(f"cars must be 1 or 2, got {cars!r}")
    if not (isinstance(board_speed, (int, float)) and math.isfinite(board_speed) and board_speed > 0):
        raise InvalidParameterError(f"board_speed must be a positive number of m/s, got {board_speed!r}")
    train_scene.train_pose(seed)  # checks the seed
    out = None if out is None else Path(out)
    html_out = None if html_out is None else Path(html_out)
    report_out = None if report_out is None else Path(report_out)
    prepare_out_dir(out)
    check_writable_file(html_out, "--html")
    check_writable_file(report_out, "--report")
    say = print if verbose else (lambda *args, **kwargs: None)

    demo = build(
        cars=cars,
        seed=seed,
        camera_size=camera_size,
        num_samples=num_samples,
        robot_evidence=robot_evidence,
        meshcat=meshcat,
        record=html_out is not None,
    )
    simulator = demo.simulator
    if meshcat and html_out is None:
        simulator.set_target_realtime_rate(1.0)
    if demo.meshcat is not None:
        say(f"Meshcat: {demo.meshcat.web_url()}")
    if html_out is not None:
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
        sweep = SWEEP_PLANNER(posterior, start_time=LOOK_UNTIL)
        if sweep.figures.get("planner") != "plan_disambiguating_sweep":
            say(
                f"sweep: the planner rejected every pass ({sweep.figures.get('fallback_because')}); "
                f"using the scripted pass"
            )
    if strategy == "auto":
        choice = choose_action(demo, posterior, sweep, board_speed=board_speed)
        action = choice.action
        say(f"auto: expected information gain per second: {choice.reason}; chose {action!r}")
    planning = time.perf_counter() - planning_start  # the simulation waits while the robot plans
    plan = train_scene.MotionPlan(board_speed=board_speed)
    if action == "board":
        plan.board_start = LOOK_UNTIL
        end = LOOK_UNTIL + train_scene.BOARD_TRAVEL / board_speed
    elif action == "sweep":
        plan.arm = sweep.trajectory
        end = sweep.trajectory.end_time()
    else:
        end = LOOK_UNTIL + LOOK_DURATION
    demo.set_plan(plan)
    marks[f"{action} starts" if action not in ("none", "look") else "looking on"] = LOOK_UNTIL

    doing = "looking on" if action in ("none", "look") else action
    middle = LOOK_UNTIL + 0.5 * (end - LOOK_UNTIL)
    if action == "sweep":  # the hand in the shadow: the middle of the pass
        middle = 0.5 * (sweep.figures["pass_start"] + sweep.figures["pass_end"])
    advance(middle, doing)
    if demo.driver_state().contact_time is None:
        stage(f"during {doing}")
    advance(end, doing)
    contact_time = demo.driver_state().contact_time
    if contact_time is not None:
        marks["contact"] = contact_time
        end = max(end, demo.scene.driver.withdrawn_time(demo.driver_state()))
        advance(end, "withdrawing")
    marks["done"] = end
    advance(end + SETTLE, "looking on")
    final = stage(f"after {doing}")
    wall = time.perf_counter() - wall_start
    simulated = float(demo.context.get_time())

    if html_out is not None:
        demo.recorder.add(simulated, demo.fusion_result().occupancy_posterior)
        demo.recorder.send()
        if not AUTOPLAY:
            demo.meshcat.get_mutable_recording().set_autoplay(False)
        demo.illustration.StopRecording()
        demo.illustration.PublishRecording()
    result = TrainDemoResult(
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
        train_pose=tuple(demo.scene.pose),
        stages=[{"name": s.name, "time": s.time, "p_one_car": s.p_one_car} for s in stages],
        choice=choice.as_dict() if choice else None,
        sweep=sweep.figures if sweep else None,
        contact_time=contact_time,
        simulated_seconds=simulated,
        wall_seconds=wall,
        planning_seconds=planning,
    )
    say(
        f"truth: {cars} car{'s' if cars == 2 else ''}; P(one car): first look {result.p_one_car_initial:.3f}, "
        f"final {result.p_one_car_final:.3f}; contact: {result.contact}; "
        f"{simulated:.1f} s simulated in {wall - planning:.1f} s (real-time factor {result.realtime_factor:.2f}), "
        f"planning {planning:.1f} s"
    )
    if html_out is not None:
        html_out.write_text(demo.meshcat.StaticHtml())
        result.written.append(str(html_out))
        say(
            f"wrote {html_out} ({html_out.stat().st_size / 1e6:.1f} MB: {len(demo.recorder.frames)} belief frames "
            f"in {demo.recorder.num_meshes} meshes)"
        )
    if out is not None:
        title = (
            f"{cars} car{'s' if cars == 2 else ''}, strategy {strategy}"
            + (f" (chose {action})" if strategy == "auto" else "")
            + f", seed {seed}"
        )
        for path in write_pictures(out, stages, times, p_one, marks, title):
            result.written.append(str(path))
            say(f"wrote {path}")
    if report_out is not None:
        report_out.write_text(json.dumps(result.report(), indent=1))
        result.written.append(str(report_out))
        say(f"wrote {report_out}")
    return result


class ReplayRecorder:
    """A small Meshcat replay of the belief: every cell drawn once per stretch of time it keeps its colour.

    MeshcatBeliefVisualizer's replay keeps one whole voxel mesh per drawn frame
    (the arm-sweep example's 6 s replay is 19 MB). Here each cell's colour
    (the visualiser's :func:`~drake_belief.systems.visualizer.cell_categories`)
    is recorded at every frame; a cell's history splits into runs of one colour,
    and the runs that start and end at the same frames share one mesh, visible
    from the run's start to its end (Meshcat animates visibility, not geometry).
    A cell that keeps its colour is drawn once, so the page grows with what
    changes, not with the number of frames. The page opens on the last frame
    (every mesh's visibility is also set to its final value).
    """

    def __init__(self, meshcat: Meshcat, grid, num_types: int, *, prefix: str = "/belief_replay"):
        from drake_belief.systems import visualizer

        self._visualizer = visualizer
        self._meshcat = meshcat
        self._grid = grid
        self._prefix = prefix
        self._palette = visualizer.category_colors(num_types)
        self.times: list[float] = []
        self.frames: list[np.ndarray] = []
        self.num_meshes = 0

    def add(self, time_s: float, occupancy_posterior) -> None:
        """Records the colours at ``time_s`` (a frame equal to the last one is skipped)."""
        categories = self._visualizer.cell_categories(occupancy_posterior).reshape(-1)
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
            vertices, faces, colors = self._visualizer.voxel_surface_mesh(
                drawn.reshape(self._grid.shape), self._palette, self._grid.resolution, self._grid.origin
            )
            path = f"{self._prefix}/run_{begin:03d}_{end:03d}"
            meshcat.SetTriangleColorMesh(
                f"{path}/voxels", vertices, faces, colors, side=Meshcat.SideOfFaceToRender.kFrontSide
            )
            meshcat.SetProperty(path, "visible", begin == 0, 0.0)
            if begin > 0:
                meshcat.SetProperty(path, "visible", True, self.times[begin])
            if end < count:
                meshcat.SetProperty(path, "visible", False, self.times[end])
            self.num_meshes += 1


def main(argv: Sequence[str] | None = None) -> TrainDemoResult:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cars", type=int, choices=(1, 2), default=1, help="the true train's cars (default: 1)")
    parser.add_argument("--strategy", choices=STRATEGIES, default="auto", help="how to settle it (default: auto)")
    parser.add_argument("--seed", type=int, default=0, help="0: the default scene; N: a random train pose")
    parser.add_argument("--board-speed", type=float, default=BOARD_SPEED, help="m/s (default: %(default)s)")
    parser.add_argument("--meshcat", action="store_true", help="draw in Meshcat (localhost) in real time")
    parser.add_argument("--html", type=Path, default=None, metavar="FILE", help="save a standalone HTML replay")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="write the pictures there")
    parser.add_argument("--report", type=Path, default=None, metavar="FILE", help="write a JSON report there")
    parser.add_argument("--no-robot-evidence", action="store_true", help="ablation: ignore the arm's cells")
    parser.add_argument(
        "--camera-size",
        type=int,
        nargs=2,
        default=(160, 120),
        metavar=("W", "H"),
        help="camera pixels (default: 160 120)",
    )
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"argument --seed: must be >= 0, got {args.seed}")
    try:
        result = run(
            cars=args.cars,
            strategy=args.strategy,
            seed=args.seed,
            board_speed=args.board_speed,
            robot_evidence=not args.no_robot_evidence,
            meshcat=args.meshcat,
            html_out=args.html,
            out=args.out,
            report_out=args.report,
            camera_size=tuple(args.camera_size),
        )
    except InvalidParameterError as error:
        parser.error(str(error))
    if args.meshcat and sys.stdin.isatty():
        input("Press Enter to exit (the Meshcat closes with this process).")
    return result


if __name__ == "__main__":
    main()
