"""The arm-sweep scene: a toy train in front of a Panda, a camera looking along it, and the belief stack.

The scene of ``examples/arm_sweep.py`` (the planned sweep through the engine's
shadow) and ``examples/plan_around_belief.py`` (a reach past a hidden second
car): :data:`TRAIN` (one car or two, 50/50), the camera (:data:`CAMERA_EYE`,
looking along the train, so the second car's place is in the engine's
shadow), the grid (:func:`arm_sweep_grid`), :func:`BuildArmSweepScenario`,
which adds the table-top scene (:func:`~drake_belief.systems.scenes.table_top.MakeTableTopScene`,
the engine the only body on the table) and the belief stack to a diagram, and
the planned sweep through the engine's shadow (:func:`plan_arm_sweep`,
:func:`look_and_plan_arm_sweep`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, System
from pydrake.systems.sensors import CameraInfo
from pydrake.trajectories import Trajectory

from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems.builder import AddBeliefStack, BeliefStack
from drake_belief.systems.hand import hand_rotation
from drake_belief.systems.helpers import camera_pose_looking_at
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.options import SweepOptions, VisualizerOptions
from drake_belief.systems.planning import BeliefPlanningModel
from drake_belief.systems.scenes.panda import PANDA_HAND_FRAME
from drake_belief.systems.scenes.table_top import (
    PANDA_HOME_POSITIONS,
    BuildPandaTablePlanningModel,
    MakeTableTopScene,
    SceneBox,
)
from drake_belief.systems.sensors import DetectableObject
from drake_belief.systems.sweep import SweepPlan, plan_disambiguating_sweep
from drake_belief.voxel_grid import VoxelGrid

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

# The sweeping hand in each pass's frame: pointing down, its finger-to-finger (y) axis across the pass.
R_PHAND = hand_rotation()

# Timeline (seconds): look until LOOK_UNTIL, then the planned sweep (approach, lower, pass, lift, home).
LOOK_UNTIL = 1.0

# A close view (Drake's z-up world frame): from inside the space the depth
# camera saw free, near the grid's corner on the camera's side, looking at the
# train. The example sets it first; the belief's visualiser then frames the
# whole grid from above at three quarters at its first publish (its default
# VisualizerOptions.camera_direction), so this view stays only with
# camera_direction=None.
VIEW_EYE = (0.69, -0.25, 0.13)
VIEW_TARGET = (0.48, 0.04, 0.06)


def train_type(label) -> int:
    """The type index of a fused hypothesis (its label is (type, sample))."""
    return label[0]


def fused_posterior(stack, root):
    """The core ``Posterior`` the stack's ``BeliefFusion`` holds at the root context ``root``."""
    return stack.fusion.EvalFusion(stack.fusion.GetMyContextFromRoot(root)).posterior


def arm_sweep_grid(resolution: float = 0.02) -> VoxelGrid:
    """The belief grid: the space around the train, 40 x 60 x 28 cm, at ``resolution`` (origin z = 22 mm).

    The grid starts one 2 cm layer above the table: the camera looks along the
    table top at a grazing angle, where the rendered depth scatters the table's
    points up to about 9 mm above it, which would otherwise mark a stripe of
    cells just above the table occupied.
    """
    lower, upper = np.array([0.3, -0.3, 0.022]), np.array([0.7, 0.3, 0.302])
    shape = np.ceil((upper - lower) / resolution - 1e-9).astype(int)
    return VoxelGrid(shape.tolist(), resolution, lower.tolist())


@dataclass
class ArmSweepScenario:
    """What :func:`BuildArmSweepScenario` built: the diagram, the belief stack, the scene's visualizer, the grid."""

    diagram: Diagram
    stack: BeliefStack
    illustration: MeshcatVisualizer | None
    grid: VoxelGrid

    def fused_posterior(self, root: Context):
        """The core ``Posterior`` the stack's ``BeliefFusion`` holds at the root context ``root``."""
        return fused_posterior(self.stack, root)


def BuildArmSweepScenario(
    trajectory: Trajectory | None = None,
    *,
    resolution: float = 0.02,
    camera_size: tuple[int, int] = (160, 120),
    period: float = 0.1,
    num_samples: int = 64,
    seed: int = 0,
    viewer: Meshcat | None = None,
    saving: bool = False,
    model: BeliefPlanningModel | None = None,
) -> ArmSweepScenario:
    """The simulated scene and belief stack, the Panda following ``trajectory`` (None: at home).

    The occupancy filter sweeps the cells wholly inside the Panda along its
    motion between updates (linear in joint space between them), from the
    planning model's :class:`RobotCellQuery`, as the planner predicts them: a
    trajectory with a knot at every update of the filter
    (:func:`~drake_belief.systems.robot_motion.align_knots`) is recorded as planned.

    Args:
        trajectory: the Panda's 9 joint positions over time, or None to stay at home.
        resolution: the grid's cell edge (m).
        camera_size: the depth camera's width and height in pixels.
        period: the update period of the detector and the filters (s).
        num_samples: pose samples per type in fusion.
        seed: the detector's and fusion's seed.
        viewer: draw the scene and the belief in this Meshcat.
        saving: the Meshcat is saved to a page (the belief is drawn at most 5 times a second).
        model: the Panda's planning model (default: the Panda and the table, built anew).
    """
    builder = DiagramBuilder()
    # pydrake's stubs type the position as an ndarray only (pybind11 takes any 3-sequence).
    X_WE = RigidTransform(ENGINE_CENTER)  # pyright: ignore[reportCallIssue, reportArgumentType]
    scene = MakeTableTopScene(
        builder,
        objects=[SceneBox("engine", CAR_SIZE, X_WE, (0.2, 0.3, 0.8, 1.0))],
        panda_trajectory=trajectory,
    )
    illustration = None
    if viewer is not None:
        illustration = MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, viewer, MeshcatVisualizerParams())
    grid = arm_sweep_grid(resolution)
    width, height = camera_size
    model = BuildPandaTablePlanningModel() if model is None else model
    assert scene.position_source is not None, "the kinematic Panda has a positions source"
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
        robot_query=RobotCellQuery(model.diagram, model.robot_model_instances, grid),
        robot_positions=cast(System, scene.position_source).get_output_port(),
        meshcat=viewer,
        # A replay keeps one voxel mesh per drawn frame: 5 per second keeps a 6 s replay near 20 MB.
        visualizer_options=VisualizerOptions(publish_period=max(period, 0.2)) if saving else None,
    )
    diagram = builder.Build()
    return ArmSweepScenario(diagram, stack, illustration, grid)


def plan_arm_sweep(posterior, grid: VoxelGrid, model: BeliefPlanningModel | None = None) -> SweepPlan:
    """The sweep that best settles the train's type, planned on the belief after the look.

    The library's :func:`~drake_belief.systems.sweep.plan_disambiguating_sweep`:
    after the look, the fused belief says where the two types disagree (the
    second car's place in the engine's shadow); the planner tries straight hand
    passes along and across the train through it, the hand pointing down with
    its long axis (its finger-to-finger y axis) across the pass
    (:data:`R_PHAND`), shortens those that would touch what was seen
    occupied, keeps those whose
    collision risk with anything but the train is low and that stay off the
    engine (where both types agree), and picks the one whose cells wholly inside
    the hand tell the types apart best per second. Starts from the home pose at
    ``LOOK_UNTIL`` and returns home at the end.

    Args:
        posterior: the fused posterior after the look.
        grid: the belief grid.
        model: the planning model (default: the Panda and the table, built anew).
    """
    model = BuildPandaTablePlanningModel() if model is None else model
    query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
    screen = RobotCellQuery(model.diagram, model.robot_model_instances, grid, max_step=2 * grid.resolution)
    return plan_disambiguating_sweep(
        posterior,
        query,
        PANDA_HOME_POSITIONS.tolist(),
        hand_frame=PANDA_HAND_FRAME,
        object=0,
        key=train_type,
        checker=model.checker,
        screen_query=screen,
        options=SweepOptions(R_PHand=R_PHAND, start_time=LOOK_UNTIL),
    )


def look_and_plan_arm_sweep(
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
    model = BuildPandaTablePlanningModel()
    scenario = BuildArmSweepScenario(
        None,
        resolution=resolution,
        camera_size=camera_size,
        period=period,
        num_samples=num_samples,
        seed=seed,
        model=model,
    )
    simulator = Simulator(scenario.diagram)
    simulator.AdvanceTo(LOOK_UNTIL)
    posterior = fused_posterior(scenario.stack, simulator.get_context())
    return posterior, plan_arm_sweep(posterior, scenario.grid, model)


__all__ = [
    "CAMERA_EYE",
    "CAMERA_TARGET",
    "CAR_SIZE",
    "DETECTOR_NOISE",
    "ENGINE_CENTER",
    "LOOK_UNTIL",
    "R_PHAND",
    "SECOND_CAR_OFFSET_Y",
    "TRAIN",
    "VIEW_EYE",
    "VIEW_TARGET",
    "ArmSweepScenario",
    "BuildArmSweepScenario",
    "arm_sweep_grid",
    "fused_posterior",
    "look_and_plan_arm_sweep",
    "plan_arm_sweep",
    "train_type",
]
