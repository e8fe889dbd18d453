"""Drake systems of drake-belief: filters, fusion, sensors, visualisation, and the builder that wires them.

Everything a user of :func:`AddBeliefStack` needs is here: the systems, the
object model (:class:`ObjectSpec`, :class:`ObjectType` and its parts :class:`BoxPart`,
:class:`CylinderPart`, :class:`SpherePart`, :class:`CapsulePart`, :class:`MeshPart`;
:func:`ObjectTypeFromBody` makes a type from a body's collision geometry), what
the simulated detector reports (:class:`DetectableObject`, :class:`Detection`),
the messages on the ports, and the grid types the stack takes
(:class:`VoxelGrid`, :class:`OccupancyGrid`, the core's own). Planning with
the belief: the cells a motion sweeps (:class:`RobotCellQuery`), its collision
risk, belief obstacles in a planning plant (:func:`BuildBeliefPlanningModel`)
and the sweep that settles a question (:func:`plan_disambiguating_sweep`). Generic
helpers for any robot: :func:`camera_pose_looking_at`, :func:`MakeDepthCamera`,
:func:`ConnectKinematicPositions` (a kinematic plant driven from a positions port) and
:func:`hand_ik`; the core ``Posterior`` of a fusion is ``BeliefFusion.EvalPosterior(context)``. Options are
typed, frozen and checked when made (:class:`OccupancyFilterOptions`,
:class:`VisualizerOptions`, :class:`SweepOptions`, :class:`DensePoseOptions`,
:class:`DepthNoiseOptions`). Your own detector and camera plug into
:func:`AddBeliefStack` as ports (``detections=``, ``depth_image=`` with ``X_WC=``), and
known static geometry (a table) as ``static_geometry=`` (:func:`static_geometry_ids`).
:class:`DepthNoise` gives a rendered depth image a structured-light camera's noise and invalid pixels. The demo scene
(a Panda at a table) is in :mod:`drake_belief.systems.scenes`.
"""

from drake_belief import OccupancyGrid, VoxelGrid
from drake_belief.objects import BoxPart, Detection, ObjectSpec, ObjectType
from drake_belief.parts import CapsulePart, CylinderPart, MeshPart, SpherePart
from drake_belief.systems.actions import ActionChoice, choose_action, key_coverage
from drake_belief.systems.builder import AddBeliefStack, BeliefStack, MakeDepthCamera
from drake_belief.systems.depth_noise import DepthNoise, DepthNoiseOptions
from drake_belief.systems.fusion_system import BeliefFusion, DensePoseOptions
from drake_belief.systems.hand import capsule_swept_cells, hand_rotation
from drake_belief.systems.helpers import BodyPosesFromPositions, ConnectKinematicPositions, camera_pose_looking_at
from drake_belief.systems.messages import (
    ContactBodiesMessage,
    ObjectBeliefMessage,
    ObjectPosteriorMessage,
    OccupancyMessage,
    OccupancyPosteriorMessage,
)
from drake_belief.systems.motion import MotionCells, RobotCellQuery
from drake_belief.systems.motion_risk import motion_collision_probability
from drake_belief.systems.object_filter import ObjectFilter
from drake_belief.systems.object_types import ObjectTypeFromBody
from drake_belief.systems.occupancy_filter import OccupancyGridFilter
from drake_belief.systems.options import OccupancyFilterOptions, SweepOptions, VisualizerOptions
from drake_belief.systems.own_sensors import DepthImageTo32F
from drake_belief.systems.planning import (
    AddBoxObstacles,
    BeliefPlanningModel,
    BuildBeliefPlanningModel,
    ThresholdAtPriorWarning,
    belief_box_padding,
    belief_obstacle_mask,
)
from drake_belief.systems.replay import BeliefReplayRecorder
from drake_belief.systems.risk_planning import PlanUnderRisk, RiskPlan, cell_risks
from drake_belief.systems.robot_geometry import cells_inside
from drake_belief.systems.robot_motion import RobotMotionEvidence, align_knots
from drake_belief.systems.sensors import ContactSensor, DetectableObject, SimulatedObjectDetector
from drake_belief.systems.static_geometry import static_geometry_ids
from drake_belief.systems.sweep import SweepCandidate, SweepPlan, hand_ik, plan_disambiguating_sweep
from drake_belief.systems.sweep_candidates import class_coverage, cleared_share, disagreement_map
from drake_belief.systems.visualizer import MeshcatBeliefVisualizer
from drake_belief.systems.voxel_view import framing_camera_pose

__all__ = [
    "PlanUnderRisk",
    "RiskPlan",
    "cell_risks",
    "ActionChoice",
    "AddBeliefStack",
    "AddBoxObstacles",
    "BeliefFusion",
    "BeliefPlanningModel",
    "BeliefReplayRecorder",
    "BeliefStack",
    "BodyPosesFromPositions",
    "BoxPart",
    "CapsulePart",
    "CylinderPart",
    "MeshPart",
    "SpherePart",
    "BuildBeliefPlanningModel",
    "ConnectKinematicPositions",
    "ContactBodiesMessage",
    "ContactSensor",
    "DepthImageTo32F",
    "DepthNoise",
    "DepthNoiseOptions",
    "DensePoseOptions",
    "DetectableObject",
    "Detection",
    "MakeDepthCamera",
    "MeshcatBeliefVisualizer",
    "ObjectTypeFromBody",
    "MotionCells",
    "ObjectBeliefMessage",
    "ObjectFilter",
    "ObjectPosteriorMessage",
    "ObjectSpec",
    "ObjectType",
    "OccupancyGrid",
    "OccupancyFilterOptions",
    "OccupancyGridFilter",
    "OccupancyMessage",
    "OccupancyPosteriorMessage",
    "RobotCellQuery",
    "RobotMotionEvidence",
    "SimulatedObjectDetector",
    "SweepCandidate",
    "SweepOptions",
    "SweepPlan",
    "ThresholdAtPriorWarning",
    "VisualizerOptions",
    "VoxelGrid",
    "belief_box_padding",
    "align_knots",
    "belief_obstacle_mask",
    "camera_pose_looking_at",
    "framing_camera_pose",
    "capsule_swept_cells",
    "cells_inside",
    "choose_action",
    "class_coverage",
    "cleared_share",
    "disagreement_map",
    "hand_ik",
    "hand_rotation",
    "key_coverage",
    "motion_collision_probability",
    "plan_disambiguating_sweep",
    "static_geometry_ids",
]
