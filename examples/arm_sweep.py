"""Toy train and arm sweep: not seeing the second car, and not touching it either.

A toy train stands on a table in front of a Franka Panda. It is either one car
(the engine) or two (the engine and a second car coupled behind it): the
object filter holds both types, 50/50. A camera looks along the train, so it
sees the engine's front and the free space around it, but the place where the
second car would stand lies in the engine's shadow: the camera cannot tell
the types apart (docs/design.md, "Robot evidence"; Sec. VI-C of Wong,
Kaelbling and Lozano-Perez, ICRA 2014).

Then the arm sweeps its hand through that shadow, beside the engine, and
touches nothing. The sweep is planned on the fused belief after the look
(``plan_disambiguating_sweep``): the cells where the two types disagree, hand
passes through them, the risky ones and those that would touch the engine
rejected, the one with the most expected information about the type per
second chosen. The cells wholly inside the hand during the sweep held no
object; fusion, asked after the sweep, rules out every two-car pose whose
second car covers one of them, and concludes the one-car type.

The arm is kinematic (a joint trajectory through waypoints found by inverse
kinematics; nothing integrates its dynamics). The example prints the plan and
the fused type probabilities before the sweep and at the end.

Example:
    python examples/arm_sweep.py                      # headless, prints the probabilities
    python examples/arm_sweep.py --meshcat            # watch it in a browser (localhost)
    python examples/arm_sweep.py --html sweep.html    # save a standalone HTML replay
    python examples/arm_sweep.py --snapshot-html end.html                 # the scene at the end, still
    python examples/arm_sweep.py --duration 1 --snapshot-html before.html  # ... just before the sweep

``--snapshot-html`` records nothing: it draws the state at ``--duration`` and
writes the Meshcat's current scene as a standalone HTML page with no animation
(about 3 MB, against the replay's 20 MB).
Every view (live or saved) opens with the Meshcat camera inside the seen free
space, looking at the train (see ``VIEW_EYE``); zoom out to see the grid from outside.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo

from drake_belief.systems import (
    AddBeliefStack,
    BoxPart,
    DetectableObject,
    ObjectSpec,
    ObjectType,
    SweepOptions,
    VisualizerOptions,
    VoxelGrid,
)
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.planning import (
    BeliefPlanningModel,
    BuildBeliefPlanningModel,
    SweepPlan,
    plan_disambiguating_sweep,
)
from drake_belief.systems.scenes import (
    PANDA_HOME_POSITIONS,
    AddPanda,
    MakeTableTopScene,
    SceneBox,
    camera_pose_looking_at,
)

# The train. The grid's cell boundaries are at whole multiples of 2 cm in x
# and y and at 2 mm + 2 cm multiples in z (from 22 mm up); every face of a car lies 3 mm
# outside a boundary, so the cells of its footprint (centres inside it) are
# wholly inside the box: no camera ray crosses them, and the hits on a face
# land in the cells just outside. The footprint then never contradicts the
# camera (a cell half in the box would be both seen free and covered).
CAR_SIZE = (0.086, 0.106, 0.085)
ENGINE_CENTER = (0.5, -0.07, 0.0425)  # the object frame O is the engine's centre; the engine stands on z = 0
SECOND_CAR_OFFSET_Y = 0.126  # the second car's centre in O (a 2 cm coupling gap)
X_OSecondCar = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, SECOND_CAR_OFFSET_Y], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
TRAIN = ObjectSpec(
    name="train",
    types=(
        ObjectType("one_car", (BoxPart(CAR_SIZE),)),
        ObjectType("two_cars", (BoxPart(CAR_SIZE), BoxPart(CAR_SIZE, X_OSecondCar))),
    ),
    type_prior=(0.5, 0.5),
    initial_pose=(*ENGINE_CENTER, 0.0),
    initial_covariance=np.diag([0.03**2, 0.03**2, 0.005**2, 0.1**2]),
)

# The detector's standard deviations (x, y, z in m, yaw in rad), the library's
# default. Fusion gives both types the same pose draws, so before the sweep the
# types differ only where a sampled second car would poke into space the camera
# saw free: P(one_car) starts a little above 0.5.
DETECTOR_NOISE = (0.005, 0.005, 0.005, 0.05)

# The camera looks along the train at the engine's mid-height: the second car
# would be wholly hidden behind the engine.
CAMERA_EYE = (0.5, -0.75, 0.0425)
CAMERA_TARGET = (0.5, 0.0, 0.0425)

# The sweep is planned (``plan_disambiguating_sweep``): after the look, the
# fused belief says where the two types disagree (the second car's place in
# the engine's shadow); the planner tries straight hand passes through it, the
# hand pointing down with its long axis (its finger-to-finger y axis) along y,
# keeps those whose collision risk with anything but the train is low and that
# stay off the engine (where both types agree), and picks the one whose cells
# wholly inside the hand tell the types apart best per second.
R_WHand = RotationMatrix(np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]))

# Timeline (seconds): look until LOOK_UNTIL, then the planned sweep (approach, lower, pass, lift, home).
LOOK_UNTIL = 1.0
TABLE_SIZE = (0.9, 1.2, 0.05)  # MakeTableTopScene's default table, top at z = 0
TABLE_CENTER_XY = (0.65, 0.0)

# The Meshcat's initial view (Drake's z-up world frame): from inside the space
# the depth camera saw free, near the grid's corner on the camera's side. The
# voxel mesh's faces point outwards and are drawn front side only, so from
# outside the yellow free cells hide everything in the grid, while from in
# here they are invisible: the engine's cells, the boxes of both types, the
# labels (they read along +x, so from this side) and the Panda show. Zoom out
# to see the free space itself.
VIEW_EYE = (0.69, -0.25, 0.13)
VIEW_TARGET = (0.48, 0.04, 0.06)


@dataclass
class ArmSweepResult:
    """What :func:`run` measured.

    Attributes:
        type_names: the train's type names.
        before: fused type probabilities just before the arm moves (at
            ``before_time``), or at the end when the run is shorter.
        after: fused type probabilities at the end (``duration``).
        before_time: when ``before`` was taken.
        swept_cells: cells the robot swept without contact by the end.
        html_out: the written replay, or None.
        snapshot_html_out: the written snapshot, or None.
        plan: the planned sweep with every candidate's figures (None for a run within the look).
    """

    type_names: tuple[str, ...]
    before: np.ndarray
    after: np.ndarray
    before_time: float
    swept_cells: int
    html_out: Path | None
    snapshot_html_out: Path | None = None
    plan: SweepPlan | None = None


def _add_table(plant: MultibodyPlant) -> None:
    """The scene's table as collision geometry of a planning plant (the belief grid starts above it)."""
    X_WT = RigidTransform([TABLE_CENTER_XY[0], TABLE_CENTER_XY[1], -0.5 * TABLE_SIZE[2]])
    plant.RegisterCollisionGeometry(plant.world_body(), X_WT, Box(*TABLE_SIZE), "table", ProximityProperties())


def planning_model() -> BeliefPlanningModel:
    """The planning plant: the Panda and the table (no belief boxes), with its collision checker."""
    return BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")], boxes=np.zeros((0, 2, 3)), add_environment=_add_table
    )


def plan_sweep(posterior, grid: VoxelGrid, model: BeliefPlanningModel | None = None) -> SweepPlan:
    """The sweep that best settles the train's type, planned on the belief after the look.

    Starts from the home pose at ``LOOK_UNTIL`` and returns home at the end.
    """
    model = planning_model() if model is None else model
    query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
    screen = RobotCellQuery(model.diagram, model.robot_model_instances, grid, max_step=2 * grid.resolution)
    return plan_disambiguating_sweep(
        posterior,
        query,
        PANDA_HOME_POSITIONS,
        object=0,
        key=train_type,
        checker=model.checker,
        screen_query=screen,
        options=SweepOptions(
            R_WHand=R_WHand, start_time=LOOK_UNTIL, axes=(0,), num_offsets=5, hand_height_offsets=(0.04, 0.05, 0.06)
        ),
    )


def train_type(label) -> int:
    """The type index of a fused hypothesis (its label is (type, sample))."""
    return label[0]


def fused_posterior(stack, root):
    """The core ``Posterior`` the stack's ``BeliefFusion`` holds at the root context ``root``."""
    return stack.fusion.EvalFusion(stack.fusion.GetMyContextFromRoot(root)).posterior


def train_grid(resolution: float) -> VoxelGrid:
    """The belief grid: the space around the train, 40 x 60 x 28 cm, at ``resolution`` (origin z = 22 mm).

    The grid starts one 2 cm layer above the table: the camera looks along the
    table top at a grazing angle, where the rendered depth scatters the table's
    points up to about 9 mm above it, which would otherwise mark a stripe of
    cells just above the table occupied.
    """
    lower, upper = np.array([0.3, -0.3, 0.022]), np.array([0.7, 0.3, 0.302])
    shape = np.ceil((upper - lower) / resolution - 1e-9).astype(int)
    return VoxelGrid(shape, resolution, lower)


def _build(trajectory, *, resolution, camera_size, period, num_samples, seed, viewer=None, saving=False):
    """The simulated scene and belief stack, the Panda following ``trajectory`` (None: at home)."""
    builder = DiagramBuilder()
    scene = MakeTableTopScene(
        builder,
        objects=[SceneBox("engine", CAR_SIZE, RigidTransform(ENGINE_CENTER), (0.2, 0.3, 0.8, 1.0))],
        panda_trajectory=trajectory,
        table_size=TABLE_SIZE,
        table_center_xy=TABLE_CENTER_XY,
    )
    illustration = None
    if viewer is not None:
        illustration = MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, viewer, MeshcatVisualizerParams())
    grid = train_grid(resolution)
    width, height = camera_size
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        objects=[TRAIN],
        detectable_objects=[
            DetectableObject("train", scene.plant.GetBodyByName("engine").index(), type_likelihoods=(1.0, 1.0))
        ],  # it sees the engine only
        grid=grid,
        robot_model_instances=scene.robot_model_instances,
        X_PC=camera_pose_looking_at(CAMERA_EYE, CAMERA_TARGET),
        camera_info=CameraInfo(int(width), int(height), np.pi / 4),
        depth_range=(0.1, 2.0),
        body_poses=scene.body_poses_output_port,
        period=period,
        num_samples=num_samples,
        seed=seed,
        detector_noise=DETECTOR_NOISE,
        meshcat=viewer,
        # A replay keeps one voxel mesh per drawn frame: 5 per second keeps a 6 s replay near 20 MB.
        visualizer_options=VisualizerOptions(publish_period=max(period, 0.2)) if saving else None,
    )
    diagram = builder.Build()
    return diagram, stack, illustration, grid


def look_and_plan(
    *,
    resolution: float = 0.02,
    camera_size: tuple[int, int] = (160, 120),
    period: float = 0.1,
    num_samples: int = 64,
    seed: int = 0,
):
    """Simulate the look (the arm at home until ``LOOK_UNTIL``), fuse, and plan the sweep.

    Returns:
        (posterior at ``LOOK_UNTIL``, the :class:`SweepPlan`).
    """
    diagram, stack, _, grid = _build(
        None, resolution=resolution, camera_size=camera_size, period=period, num_samples=num_samples, seed=seed
    )
    simulator = Simulator(diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(stack, simulator.get_context())
    return posterior, plan_sweep(posterior, grid)


def run(
    *,
    duration: float | None = None,
    meshcat: bool = False,
    html_out: str | Path | None = None,
    snapshot_html_out: str | Path | None = None,
    resolution: float = 0.02,
    camera_size: tuple[int, int] = (160, 120),
    period: float = 0.1,
    num_samples: int = 64,
    seed: int = 0,
    verbose: bool = True,
) -> ArmSweepResult:
    """Simulate the train, the camera and the planned sweep; return the type probabilities before and after.

    The look is simulated first (to ``LOOK_UNTIL``) to plan the sweep on its
    fused belief; then the whole run, with the planned trajectory, is
    simulated (the same up to ``LOOK_UNTIL``: the simulation is deterministic).

    Args:
        duration: simulated seconds (default: to the end of the planned sweep;
            a value up to ``LOOK_UNTIL`` makes a smoke test that plans nothing).
        meshcat: draw in a Meshcat on localhost, in real time, for a person to watch.
        html_out: write a standalone HTML replay there (records the run; needs no browser).
        snapshot_html_out: write a standalone HTML page of the scene at ``duration`` there
            (no recording; not together with ``html_out``).
        resolution: the grid's cell edge in metres (cells wholly inside the hand
            are needed, so the sweep rules the second car out at 2 cm and finer).
        camera_size: the depth camera's width and height in pixels.
        period: the update period of the detector and the filters.
        num_samples: pose samples per type in fusion.
        seed: the detector's and fusion's seed.
        verbose: print the probabilities, the plan (and the Meshcat URL).

    Returns:
        An :class:`ArmSweepResult`.
    """
    if duration is not None and not duration > 0:
        raise ValueError(f"duration must be positive, got {duration!r}")
    if html_out is not None and snapshot_html_out is not None:
        raise ValueError("give html_out or snapshot_html_out, not both (a replay's page holds every frame)")
    saving = html_out is not None or snapshot_html_out is not None
    options = dict(resolution=resolution, camera_size=camera_size, period=period, num_samples=num_samples, seed=seed)
    plan = None
    trajectory = None
    if duration is None or duration > LOOK_UNTIL:
        _, plan = look_and_plan(**options)
        if plan.trajectory is None:
            raise RuntimeError("no sweep candidate passed: " + "; ".join(f"{c.rejected}" for c in plan.candidates))
        trajectory = plan.trajectory
        if verbose:
            best = plan.best
            print(
                f"planned sweep: pass along {'xy'[best.axis]} at {'yx'[best.axis]} = {best.offset:.3f} m, "
                f"hand height {best.height:.3f} m: {best.gain:.3f} bits in {best.duration:.2f} s, "
                f"risk {best.risk:.3g} ({len(plan.candidates)} candidates, "
                f"{sum(c.rejected is None for c in plan.candidates)} kept)"
            )
    if duration is None:
        duration = trajectory.end_time()
    viewer = None
    if meshcat or saving:
        viewer = Meshcat(MeshcatParams(host="localhost"))
        viewer.SetCameraPose(np.array(VIEW_EYE), np.array(VIEW_TARGET))
    diagram, stack, illustration, grid = _build(trajectory, viewer=viewer, saving=saving, **options)
    simulator = Simulator(diagram)
    if meshcat and not saving:
        simulator.set_target_realtime_rate(1.0)
    if html_out is not None:
        illustration.StartRecording()
        stack.visualizer.StartRecording()
    if verbose and viewer is not None:
        print(f"Meshcat: {viewer.web_url()}")

    fusion = stack.fusion
    names = tuple(t.name for t in TRAIN.types)

    def type_probabilities() -> np.ndarray:
        fusion_context = fusion.GetMyContextFromRoot(simulator.get_context())
        posterior = fusion.get_object_posterior_output_port().Eval(fusion_context)
        return np.array(posterior.type_probabilities[0], dtype=float)

    before_time = min(LOOK_UNTIL, float(duration))
    simulator.AdvanceTo(before_time)
    before = type_probabilities()
    if verbose:
        print(f"before the sweep (t = {before_time:.2f} s): " + _format(names, before))
    simulator.AdvanceTo(float(duration))
    after = type_probabilities()
    occupancy = stack.occupancy_filter.get_occupancy_output_port().Eval(
        stack.occupancy_filter.GetMyContextFromRoot(simulator.get_context())
    )
    swept_cells = int(np.count_nonzero(occupancy.occupancy.swept))
    if verbose:
        print(
            f"after the sweep  (t = {float(duration):.2f} s): "
            + _format(names, after)
            + f"  ({swept_cells} cells swept without contact)"
        )

    written = snapshot = None
    if snapshot_html_out is not None:
        diagram.ForcedPublish(simulator.get_context())  # draw the state at ``duration`` exactly
        snapshot = Path(snapshot_html_out)
        snapshot.write_text(viewer.StaticHtml())
        if verbose:
            print(f"wrote {snapshot}")
    if html_out is not None:
        illustration.StopRecording()
        illustration.PublishRecording()
        stack.visualizer.StopRecording()
        stack.visualizer.PublishRecording()
        written = Path(html_out)
        written.write_text(viewer.StaticHtml())
        if verbose:
            print(f"wrote {written}")
    return ArmSweepResult(names, before, after, before_time, swept_cells, written, snapshot, plan)


def _format(names: Sequence[str], probabilities: np.ndarray) -> str:
    return ", ".join(f"P({name}) = {p:.3f}" for name, p in zip(names, probabilities))


def main(argv: Sequence[str] | None = None) -> ArmSweepResult:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: to the end of the planned sweep)"
    )
    parser.add_argument("--meshcat", action="store_true", help="draw in Meshcat (localhost) in real time")
    parser.add_argument("--html", type=Path, default=None, metavar="FILE", help="save a standalone HTML replay")
    parser.add_argument(
        "--snapshot-html",
        type=Path,
        default=None,
        metavar="FILE",
        help="save the scene at the end (--duration) as a standalone HTML page, no replay",
    )
    parser.add_argument("--resolution", type=float, default=0.02, help="grid cell edge in metres (default: 0.02)")
    parser.add_argument("--seed", type=int, default=0, help="detector and fusion seed (default: 0)")
    args = parser.parse_args(argv)
    result = run(
        duration=args.duration,
        meshcat=args.meshcat,
        html_out=args.html,
        snapshot_html_out=args.snapshot_html,
        resolution=args.resolution,
        seed=args.seed,
    )
    if args.meshcat and sys.stdin.isatty():
        input("Press Enter to exit (the Meshcat closes with this process).")
    return result


if __name__ == "__main__":
    main()
