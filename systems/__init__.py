"""Drake systems of drake-belief: filters, fusion, sensors, visualisation, builders."""

from drake_belief.systems.builder import AddBeliefStack, BeliefStack
from drake_belief.systems.fusion_system import BeliefFusion
from drake_belief.systems.object_filter import ObjectFilter
from drake_belief.systems.occupancy_filter import OccupancyGridFilter
from drake_belief.systems.robot_geometry import cells_inside
from drake_belief.systems.robots import AddPanda, panda_urdf_path
from drake_belief.systems.scenes import MakeTableTopScene
from drake_belief.systems.sensors import ContactSensor, SimulatedObjectDetector
from drake_belief.systems.visualizer import MeshcatBeliefVisualizer

__all__ = [
    "AddBeliefStack",
    "AddPanda",
    "BeliefFusion",
    "BeliefStack",
    "ContactSensor",
    "MakeTableTopScene",
    "MeshcatBeliefVisualizer",
    "ObjectFilter",
    "OccupancyGridFilter",
    "SimulatedObjectDetector",
    "cells_inside",
    "panda_urdf_path",
]
