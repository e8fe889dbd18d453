"""SimulatedObjectDetector and ContactSensor on their own, and the detector behind a rendered camera."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import ModelInstanceIndex, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, ImageLabel16I, RgbdSensor

from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems import ContactSensor, ObjectFilter, SimulatedObjectDetector
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, AddPanda
from drake_belief.systems.sensors import DetectableObject


def scene(box_position=(0.5, 0.0, 0.05), with_camera=False):
    """A Panda and a welded 10 cm box; with a camera, no Panda but an RgbdSensor looking down at the box.

    (A continuous-time plant cannot simulate the Panda's finger coupler constraint.)
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    panda = None if with_camera else AddPanda(plant)
    box_instance = plant.AddModelInstance("box")
    box = plant.AddRigidBody("box", box_instance, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.1)))
    plant.RegisterVisualGeometry(box, RigidTransform(), Box(0.1, 0.1, 0.1), "box_visual", [0.8, 0.2, 0.2, 1.0])
    plant.RegisterCollisionGeometry(box, RigidTransform(), Box(0.1, 0.1, 0.1), "box_collision", CoulombFriction())
    plant.WeldFrames(plant.world_frame(), box.body_frame(), RigidTransform(RollPitchYaw(0, 0, 0.3), box_position))
    plant.Finalize()
    camera = None
    if with_camera:
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        core = RenderCameraCore("vtk", CameraInfo(64, 48, np.pi / 3), ClippingRange(0.05, 5.0), RigidTransform())
        X_WB = RigidTransform(RollPitchYaw(np.pi, 0.0, np.pi / 2), [box_position[0], box_position[1], 1.0])
        camera = builder.AddSystem(
            RgbdSensor(
                scene_graph.world_frame_id(),
                X_WB,
                ColorRenderCamera(core, False),
                DepthRenderCamera(core, DepthRange(0.05, 5.0)),
            )
        )
        builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    return builder, plant, scene_graph, panda, box, camera


def label_image(label, count, width=8, height=6):
    image = ImageLabel16I(width, height)
    image.mutable_data[:] = 0
    image.mutable_data.reshape(-1)[:count] = label
    return image


def make_detector(plant, box, **kwargs):
    objects = [DetectableObject("box", box, type_likelihoods=(0.7, 0.3))]
    return SimulatedObjectDetector(plant, objects, 0.1, **kwargs)


def test_detector_reports_a_noisy_pose_only_when_seen():
    _, plant, _, _, box, _ = scene()
    dut = make_detector(plant, box, seed=3, min_pixels=5)
    assert dut.get_input_port(0).get_name() == "label_image"
    assert dut.get_input_port(1).get_name() == "body_poses"
    assert dut.get_output_port(0).get_name() == "detections"
    context = dut.CreateDefaultContext()
    assert dut.get_output_port(0).Eval(context) == []
    poses = [RigidTransform()] * plant.num_bodies()
    poses[int(box.index())] = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.0, 0.05])
    dut.get_input_port(1).FixValue(context, poses)
    dut.get_input_port(0).FixValue(context, label_image(int(box.index()), 4))
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    assert dut.get_output_port(0).Eval(context) == []  # 4 pixels < 5
    dut.get_input_port(0).FixValue(context, label_image(int(box.index()), 5))
    context.SetTime(0.2)
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    (detection,) = dut.get_output_port(0).Eval(context)
    assert detection.object_name == "box" and detection.time == 0.2
    np.testing.assert_allclose(detection.pose, [0.5, 0.0, 0.05, 0.3], atol=0.2)
    assert not np.allclose(detection.pose, [0.5, 0.0, 0.05, 0.3])  # noisy
    np.testing.assert_allclose(detection.covariance, np.diag([0.005, 0.005, 0.005, 0.05]) ** 2)
    np.testing.assert_allclose(detection.type_likelihoods, [0.7, 0.3])
    # Reproducible: the noise depends on (seed, step), not on the context or on the call count.
    other = make_detector(plant, box, seed=3, min_pixels=5)
    other_context = other.CreateDefaultContext()
    other.get_input_port(1).FixValue(other_context, poses)
    other.get_input_port(0).FixValue(other_context, label_image(int(box.index()), 5))
    other.CalcForcedUnrestrictedUpdate(other_context, other_context.get_mutable_state())
    other.CalcForcedUnrestrictedUpdate(other_context, other_context.get_mutable_state())
    np.testing.assert_array_equal(other.get_output_port(0).Eval(other_context)[0].pose, detection.pose)


def test_detector_with_nothing_connected_detects_nothing():
    _, plant, _, _, box, _ = scene()
    dut = make_detector(plant, box)
    simulator = Simulator(dut)
    simulator.AdvanceTo(0.3)
    assert dut.get_output_port(0).Eval(simulator.get_context()) == []


def test_detector_bad_object_is_named():
    _, plant, _, _, _, _ = scene()
    with pytest.raises(ValueError, match="object 'ghost'"):
        SimulatedObjectDetector(plant, [DetectableObject("ghost", 999)], 0.1)


@pytest.mark.parametrize(
    "objects, kwargs, match",
    [
        ([], {"period": True}, "SimulatedObjectDetector period"),
        ([], {"period": float("nan")}, "SimulatedObjectDetector period"),
        ([], {"seed": True}, "seed"),
        ([], {"min_pixels": 0}, "min_pixels"),
    ],
)
def test_detector_bad_parameters_are_rejected(objects, kwargs, match):
    _, plant, _, _, _, _ = scene()
    arguments = {"period": 0.1, **kwargs}
    period = arguments.pop("period")
    with pytest.raises(ValueError, match=match):
        SimulatedObjectDetector(plant, objects, period, **arguments)


@pytest.mark.parametrize(
    "likelihoods, match",
    [(("likely",), r"type_likelihoods \('likely',\) are not"), ((np.nan,), "bad type_likelihoods")],
)
def test_detectable_object_bad_likelihoods_are_rejected_at_construction(likelihoods, match):
    with pytest.raises(ValueError, match=match):
        DetectableObject("box", 1, type_likelihoods=likelihoods)


def test_detector_behind_a_rendered_camera_feeds_the_object_filter():
    builder, plant, _, _, box, camera = scene(with_camera=True)
    detector = builder.AddSystem(make_detector(plant, box, min_pixels=10))
    builder.Connect(camera.label_image_output_port(), detector.get_input_port(0))
    builder.Connect(plant.get_body_poses_output_port(), detector.get_input_port(1))
    spec = ObjectSpec(
        "box",
        (ObjectType("cube", (BoxPart((0.1, 0.1, 0.1)),)), ObjectType("slab", (BoxPart((0.2, 0.1, 0.1)),))),
        (0.5, 0.5),
    )
    object_filter = builder.AddSystem(ObjectFilter([spec], 0.1))
    builder.Connect(detector.get_output_port(0), object_filter.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.45)
    belief = object_filter.get_output_port(0).Eval(object_filter.GetMyContextFromRoot(simulator.get_context()))
    # Detections at 0.0 ... 0.4 reach the filter one step later: 4 of them.
    assert belief.num_detections.tolist() == [4]
    np.testing.assert_allclose(belief.means[0][0], [0.5, 0.0, 0.05, 0.3], atol=0.02)
    assert belief.type_probabilities[0][0] > 0.9


def test_contact_sensor_reports_robot_world_contacts_only():
    builder, plant, scene_graph, panda, _, _ = scene(box_position=(0.0, 0.0, 0.5))  # inside the arm
    dut = ContactSensor(plant, [panda])
    assert dut.get_input_port(0).get_name() == "query_object"
    assert dut.get_output_port(0).get_name() == "contacts_W"
    diagram = builder.Build()
    diagram_context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(diagram_context), panda, np.zeros(9))
    query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(diagram_context))
    context = dut.CreateDefaultContext()
    assert dut.get_output_port(0).Eval(context).shape == (0, 3)  # unconnected
    dut.get_input_port(0).FixValue(context, query_object)
    contacts = dut.get_output_port(0).Eval(context)
    assert contacts.ndim == 2 and contacts.shape[1] == 3 and contacts.shape[0] >= 1
    assert np.all(np.abs(contacts - [0.0, 0.0, 0.5]) < 0.15)
    # Box far away: the arm's own overlapping links are not contacts.
    builder, plant, scene_graph, panda, _, _ = scene(box_position=(2.0, 2.0, 0.05))
    diagram = builder.Build()
    diagram_context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(diagram_context), panda, PANDA_HOME_POSITIONS)
    dut = ContactSensor(plant, [panda])
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(
        context, scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(diagram_context))
    )
    assert dut.get_output_port(0).Eval(context).shape == (0, 3)


def test_contact_sensor_unknown_instance_is_named():
    _, plant, _, _, _, _ = scene()
    with pytest.raises(ValueError, match="robot model instance 99 does not exist"):
        ContactSensor(plant, [ModelInstanceIndex(99)])
