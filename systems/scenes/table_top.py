"""Demo scenes for the belief stack: a Panda at a table with box objects, and a camera pose.

Demo helpers, kept out of ``drake_belief.systems`` (whose names are the belief
stack itself): :func:`MakeTableTopScene`, :class:`SceneBox`, the table as planning geometry
(:func:`AddTableCollision`, :func:`BuildPandaTablePlanningModel`), and, from
:mod:`drake_belief.systems.scenes.panda`, :func:`AddPanda` and :func:`panda_urdf_path`. The Panda comes from the
``example-robot-data`` package, which the ``panda`` extra installs
(``pip install "drake-belief[panda]"``).

:func:`MakeTableTopScene` builds the plant and SceneGraph. The Panda is
*kinematic* by default: its joint positions come from a trajectory (or stay
at a fixed configuration) through a MultibodyPositionToGeometryPose system
straight into SceneGraph, so nothing integrates the arm's dynamics. This is
the cheapest reliable way to sweep an arm through space in a perception
demo; pass ``time_step`` to get an ordinary simulated plant instead (then the
caller drives the robot).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from pydrake.geometry import Box, ProximityProperties, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.trajectories import Trajectory

from drake_belief.errors import InvalidParameterError
from drake_belief.systems.helpers import BodyPosesFromPositions, ConnectKinematicPositions, camera_pose_looking_at
from drake_belief.systems.planning import BeliefPlanningModel, BuildBeliefPlanningModel
from drake_belief.systems.scenes.panda import AddPanda, panda_urdf_path

# A comfortable Panda configuration: elbow up, hand above the table in front of the base.
PANDA_HOME_POSITIONS = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785, 0.02, 0.02])
# The demo table: its full edge lengths and its centre in x, y; its top face is at z = 0.
TABLE_SIZE = (0.9, 1.2, 0.05)
TABLE_CENTER_XY = (0.65, 0.0)
TABLE_COLOR = (0.55, 0.4, 0.3, 1.0)


@dataclass(frozen=True)
class SceneBox:
    """A box of the scene, welded to the world.

    Attributes:
        name: model instance and body name (unique in the plant).
        size: full edge lengths in metres.
        X_WB: pose of the box's centre.
        rgba: colour.
    """

    name: str
    size: tuple[float, float, float]
    X_WB: RigidTransform
    rgba: tuple[float, float, float, float] = (0.8, 0.4, 0.1, 1.0)


@dataclass
class TableTopScene:
    """What :func:`MakeTableTopScene` built.

    Attributes:
        plant: the MultibodyPlant (finalised). With a kinematic Panda it is
            not a system of the diagram; ``position_source`` drives SceneGraph.
        scene_graph: the SceneGraph (in the diagram).
        panda: the Panda's model instance.
        table: the table's model instance.
        objects: model instance of each SceneBox, by name.
        X_WC: suggested camera body pose (RgbdSensor convention: +z forward,
            +y down) looking at the objects.
        position_source: the TrajectorySource / ConstantVectorSource of the
            plant positions (None when the plant is simulated).
        to_geometry_pose: the MultibodyPositionToGeometryPose (None when simulated).
        body_poses: the BodyPosesFromPositions giving the kinematic plant's body
            poses (None when simulated); see ``body_poses_output_port``.
        robot_model_instances: the robot's model instances (the Panda).
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    panda: ModelInstanceIndex
    table: ModelInstanceIndex
    objects: dict[str, ModelInstanceIndex]
    X_WC: RigidTransform
    position_source: object | None = None
    to_geometry_pose: MultibodyPositionToGeometryPose | None = None
    body_poses: BodyPosesFromPositions | None = None
    robot_model_instances: list[ModelInstanceIndex] = field(default_factory=list)

    @property
    def body_poses_output_port(self) -> OutputPort:
        """Every body's pose in the world (the plant's ``body_poses`` output, or the kinematic stand-in's)."""
        if self.body_poses is not None:
            return self.body_poses.get_body_poses_output_port()
        return self.plant.get_body_poses_output_port()


def AddWeldedBox(plant: MultibodyPlant, box: SceneBox) -> ModelInstanceIndex:
    """Adds ``box`` to ``plant`` as a model instance of one body, welded to the world.

    The body (named ``box.name``) has a collision and a visual box; the visual
    one has the illustration and perception roles, so cameras see and label it.

    Returns:
        The new model instance.
    """
    instance = plant.AddModelInstance(box.name)
    # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array matches.
    inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(*box.size))  # pyright: ignore[reportArgumentType]
    body = plant.AddRigidBody(box.name, instance, inertia)
    shape = Box(*box.size)
    plant.RegisterCollisionGeometry(body, RigidTransform(), shape, f"{box.name}_collision", CoulombFriction(0.5, 0.5))
    # MultibodyPlant gives a visual geometry both the illustration and the
    # perception role (label = the body's index), so cameras see and label it.
    rgba = np.asarray(box.rgba)
    plant.RegisterVisualGeometry(body, RigidTransform(), shape, f"{box.name}_visual", rgba)  # pyright: ignore[reportArgumentType]
    plant.WeldFrames(plant.world_frame(), body.body_frame(), box.X_WB)
    return instance


def table_scene_box(
    table_size: Sequence[float] = TABLE_SIZE, table_center_xy: Sequence[float] = TABLE_CENTER_XY
) -> SceneBox:
    """The demo table as a :class:`SceneBox`: edge lengths ``table_size``, centre ``table_center_xy``, top at z = 0."""
    if len(table_size) != 3:
        raise InvalidParameterError(f"table_size must be three edge lengths, got {tuple(table_size)}")
    size = (float(table_size[0]), float(table_size[1]), float(table_size[2]))
    # pydrake's stubs type the position as an ndarray only (pybind11 takes any 3-sequence).
    X_WT = RigidTransform([table_center_xy[0], table_center_xy[1], -0.5 * size[2]])  # pyright: ignore[reportCallIssue, reportArgumentType]
    return SceneBox("table", size, X_WT, TABLE_COLOR)


def AddTableCollision(
    plant: MultibodyPlant,
    table_size: Sequence[float] = TABLE_SIZE,
    table_center_xy: Sequence[float] = TABLE_CENTER_XY,
) -> None:
    """Registers the demo table as collision geometry of ``plant``'s world body (a planning plant's environment)."""
    box = table_scene_box(table_size, table_center_xy)
    plant.RegisterCollisionGeometry(plant.world_body(), box.X_WB, Box(*box.size), "table", ProximityProperties())


def BuildPandaTablePlanningModel(
    table_size: Sequence[float] = TABLE_SIZE, table_center_xy: Sequence[float] = TABLE_CENTER_XY
) -> BeliefPlanningModel:
    """The planning plant of the demo scenes: the Panda (no visuals) and the table, with its collision checker.

    The belief's boxes are left out (none are given): the planners read the
    belief themselves. About a second to build.
    """
    return BuildBeliefPlanningModel(
        lambda plant: [AddPanda(plant, visuals="none")],
        boxes=np.zeros((0, 2, 3)),
        add_environment=lambda plant: AddTableCollision(plant, table_size, table_center_xy),
    )


def MakeTableTopScene(
    builder: DiagramBuilder,
    *,
    objects: Sequence[SceneBox] = (),
    table_size: tuple[float, float, float] = TABLE_SIZE,
    table_center_xy: tuple[float, float] = TABLE_CENTER_XY,
    panda_trajectory: Trajectory | None = None,
    panda_positions: Sequence[float] | None = None,
    time_step: float | None = None,
    camera_eye: Sequence[float] = (0.5, -0.8, 0.25),
    camera_target: Sequence[float] = (0.5, 0.0, 0.05),
) -> TableTopScene:
    """Adds a Panda beside a table (top at z = 0) with welded box objects, and picks a camera pose.

    Every geometry is simple (boxes, and the Panda's spheres and cylinders) and
    has the proximity, illustration and perception roles, so the contact
    queries, Meshcat and the cameras all see the same scene. The objects are
    welded: the belief stack's objects are static.

    Args:
        builder: the DiagramBuilder.
        objects: boxes to put in the scene (welded; give ``X_WB`` on the table).
        table_size: the table's full edge lengths; its top face is at z = 0.
        table_center_xy: the table's centre in x, y; the Panda's base is at the origin, beside the
            default table (its base spheres would otherwise sink into it).
        panda_trajectory: kinematic mode: the Panda's 9 joint positions (7 arm,
            2 fingers) over time; held at its end value afterwards.
        panda_positions: kinematic mode without a trajectory: fixed joint
            positions (default PANDA_HOME_POSITIONS).
        time_step: None (default) for a kinematic Panda; otherwise the
            simulated plant's time step (0 for continuous), the plant is
            added to the builder with its geometry connected, and the caller
            drives the robot.
        camera_eye, camera_target: where the suggested camera pose X_WC looks from and at.

    Returns:
        A :class:`TableTopScene`.

    Raises:
        FileNotFoundError: the Panda model is not installed (the message names
            the ``panda`` extra); raised before anything is added to ``builder``.
    """
    try:
        panda_urdf_path()
    except FileNotFoundError as error:
        raise FileNotFoundError(
            'the demo scene needs the Panda of example-robot-data: pip install "drake-belief[panda]" '
            f"(or pip install example-robot-data). {error}"
        ) from None
    kinematic = time_step is None
    if kinematic:
        plant = MultibodyPlant(0.0)
        scene_graph = cast(SceneGraph, builder.AddSystem(SceneGraph()))
        plant.RegisterAsSourceForSceneGraph(scene_graph)
    else:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    scene_graph.set_name("scene_graph")
    panda = AddPanda(plant)
    table = AddWeldedBox(plant, table_scene_box(table_size, table_center_xy))
    instances = {box.name: AddWeldedBox(plant, box) for box in objects}
    plant.Finalize()

    scene = TableTopScene(
        plant=plant,
        scene_graph=scene_graph,
        panda=panda,
        table=table,
        objects=instances,
        X_WC=camera_pose_looking_at(camera_eye, camera_target),
        robot_model_instances=[panda],
    )
    if kinematic:
        if panda_trajectory is not None:
            if panda_trajectory.rows() != plant.num_positions():
                raise InvalidParameterError(
                    f"panda_trajectory has {panda_trajectory.rows()} rows; "
                    f"the plant has {plant.num_positions()} positions"
                )
            source = builder.AddSystem(TrajectorySource(panda_trajectory))
        else:
            positions = np.asarray(PANDA_HOME_POSITIONS if panda_positions is None else panda_positions, dtype=float)
            if positions.shape != (plant.num_positions(),):
                raise InvalidParameterError(
                    f"panda_positions must have {plant.num_positions()} entries, got {positions.shape}"
                )
            # pydrake's stubs type the vector as ndarray[float64, ...] (float64 as the shape), which no array matches.
            source = builder.AddSystem(ConstantVectorSource(positions))  # pyright: ignore[reportArgumentType]
        source.set_name("panda_positions")
        to_pose, body_poses = ConnectKinematicPositions(
            builder, plant, scene_graph, source.get_output_port(), geometry_pose_name="panda_to_geometry_pose"
        )
        scene.position_source = source
        scene.to_geometry_pose = to_pose
        scene.body_poses = body_poses
    elif panda_trajectory is not None or panda_positions is not None:
        raise InvalidParameterError("panda_trajectory / panda_positions need the kinematic Panda (time_step=None)")
    return scene


__all__ = [
    "PANDA_HOME_POSITIONS",
    "TABLE_CENTER_XY",
    "TABLE_COLOR",
    "TABLE_SIZE",
    "AddTableCollision",
    "AddWeldedBox",
    "BuildPandaTablePlanningModel",
    "MakeTableTopScene",
    "SceneBox",
    "TableTopScene",
    "table_scene_box",
]
