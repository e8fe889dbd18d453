"""Fixtures shared by the tests of the Drake systems."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.geometry import QueryObject, SceneGraph
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Context, Diagram, DiagramBuilder


@dataclass
class PandaWorld:
    """A Panda alone in a plant with a SceneGraph, and a diagram context to pose it in."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    instance: ModelInstanceIndex
    diagram: Diagram
    context: Context

    def query_at(self, q: np.ndarray) -> QueryObject:
        """The SceneGraph's query object with the Panda at joint positions ``q``."""
        self.plant.SetPositions(self.plant.GetMyMutableContextFromRoot(self.context), q)
        return self.scene_graph.get_query_output_port().Eval(self.scene_graph.GetMyContextFromRoot(self.context))


@pytest.fixture(scope="session")
def panda() -> PandaWorld:
    from drake_belief.systems.scenes import AddPanda

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = AddPanda(plant)
    plant.Finalize()
    diagram = builder.Build()
    return PandaWorld(plant, scene_graph, instance, diagram, diagram.CreateDefaultContext())


@pytest.fixture(scope="session")
def panda_robot_diagram():
    """(RobotDiagram, model instance) of a Panda alone, collision geometry only: what planning queries take."""
    from pydrake.planning import RobotDiagramBuilder

    from drake_belief.systems.scenes import AddPanda

    builder = RobotDiagramBuilder(0.0)
    instance = AddPanda(builder.plant(), visuals="none")
    builder.plant().Finalize()
    return builder.Build(), instance
