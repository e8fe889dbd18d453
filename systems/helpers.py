"""Generic Drake helpers for a belief stack on any robot: a camera pose looking at a point, a kinematic plant's driver.

- :func:`camera_pose_looking_at`: the pose X_WC of an ``RgbdSensor`` body at an
  eye point looking at a target (Drake's camera convention: +z forward, +y down);
- :func:`ConnectKinematicPositions` and :class:`BodyPosesFromPositions`: drive
  a plant that nothing integrates (a kinematic scene) from a positions port:
  the geometry poses in SceneGraph and the bodies' world poses, which
  ``AddBeliefStack`` reads as ``body_poses``.

Nothing here knows a robot or a scene; the demo scenes
(:mod:`drake_belief.systems.scenes`) use these with the Panda's values.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from drake_belief.errors import InvalidGeometryError, InvalidParameterError


class BodyPosesFromPositions(LeafSystem):
    """The body poses of a plant at given positions, for a plant that is not simulated.

    .. pydrake_system::

        name: BodyPosesFromPositions
        input_ports:
        - position
        output_ports:
        - body_poses

    ``position`` is the plant's position vector; ``body_poses`` is a list of
    RigidTransform X_WB indexed by BodyIndex, like MultibodyPlant's own
    ``body_poses`` output. The system keeps a plant Context as scratch space
    (as Drake's MultibodyPositionToGeometryPose does): it is overwritten from
    the input in every calculation, so it holds no state between them.

    Args:
        plant: a finalised MultibodyPlant (it must outlive this system).
    """

    def __init__(self, plant: MultibodyPlant):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._position_port = self.DeclareVectorInputPort("position", plant.num_positions())
        self._body_poses_port = self.DeclareAbstractOutputPort(
            "body_poses",
            lambda: AbstractValue.Make([RigidTransform()] * plant.num_bodies()),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcBodyPoses,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.input_port_ticket(self._position_port.get_index())},
        )

    def get_position_input_port(self) -> InputPort:
        return self._position_port

    def get_body_poses_output_port(self) -> OutputPort:
        return self._body_poses_port

    def _CalcBodyPoses(self, context: Context, output: AbstractValue) -> None:
        positions = cast(np.ndarray, self._position_port.Eval(context))
        # pydrake's stubs type the vector as ndarray[float64, ...] (float64 as the shape), which no array matches.
        self._plant.SetPositions(self._plant_context, positions)  # pyright: ignore[reportArgumentType]
        output.set_value(list(self._plant.get_body_poses_output_port().Eval(self._plant_context)))


def ConnectKinematicPositions(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    positions: OutputPort,
    *,
    geometry_pose_name: str = "to_geometry_pose",
    body_poses_name: str = "body_poses",
) -> tuple[MultibodyPositionToGeometryPose, BodyPosesFromPositions]:
    """Drive a plant that nothing integrates (a kinematic scene) from a positions port.

    The positions set the geometry poses in ``scene_graph`` (``MultibodyPositionToGeometryPose``)
    and the bodies' world poses (:class:`BodyPosesFromPositions`, which stands in for the
    plant's ``body_poses`` output).

    Returns:
        (the MultibodyPositionToGeometryPose, the BodyPosesFromPositions), both added to ``builder``.
    """
    source_id = plant.get_source_id()
    if source_id is None:
        raise InvalidParameterError(f"plant {plant.get_name()!r} is not registered as a source of a SceneGraph")
    to_pose = cast(MultibodyPositionToGeometryPose, builder.AddSystem(MultibodyPositionToGeometryPose(plant)))
    to_pose.set_name(geometry_pose_name)
    builder.Connect(positions, to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(source_id))
    body_poses = cast(BodyPosesFromPositions, builder.AddSystem(BodyPosesFromPositions(plant)))
    body_poses.set_name(body_poses_name)
    builder.Connect(positions, body_poses.get_position_input_port())
    return to_pose, body_poses


def camera_pose_looking_at(
    eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)
) -> RigidTransform:
    """Pose X_WC of an RgbdSensor body at ``eye`` looking at ``target`` (camera +z forward, +y down).

    Raises:
        InvalidGeometryError (a ValueError): eye, target or up not three finite numbers, eye and target
            coincide, or the view direction is parallel to ``up``.
    """
    eye_array, target_array, up_array = _point(eye, "eye"), _point(target, "target"), _point(up, "up")
    forward = target_array - eye_array
    if np.linalg.norm(forward) < 1e-12:
        raise InvalidGeometryError(f"camera eye {tuple(eye)} and target {tuple(target)} coincide")
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up_array)
    if np.linalg.norm(right) < 1e-9:
        raise InvalidGeometryError(f"view direction {tuple(forward)} is parallel to up {tuple(up)}")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    # pydrake's stubs type matrices and vectors as ndarray[float64, ...] (float64 as the shape), which no array matches.
    return RigidTransform(RotationMatrix(np.column_stack([right, down, forward])), eye_array)  # pyright: ignore[reportCallIssue, reportArgumentType]


def _point(value: object, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        array = np.zeros(0)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidGeometryError(f"camera {name} must be three finite numbers, got {value!r}")
    return array


__all__ = ["BodyPosesFromPositions", "ConnectKinematicPositions", "camera_pose_looking_at"]
