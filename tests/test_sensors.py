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
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, ImageLabel16I, RgbdSensor

from drake_belief.errors import InvalidParameterError
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems import ContactBodiesMessage, ContactSensor, ObjectFilter, SimulatedObjectDetector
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


# -- detector errors: misses, wrong names, clutter -----------------------------------------------------
def seen_box(plant, box, **kwargs):
    """A detector that sees the box (5 label pixels) at its true pose, and its context."""
    dut = make_detector(plant, box, min_pixels=5, **kwargs)
    context = dut.CreateDefaultContext()
    poses = [RigidTransform()] * plant.num_bodies()
    poses[int(box.index())] = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.0, 0.05])
    dut.get_input_port(1).FixValue(context, poses)
    dut.get_input_port(0).FixValue(context, label_image(int(box.index()), 5))
    return dut, context


def update(dut, context, step):
    context.SetTime(0.1 * step)
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    return dut.get_output_port(0).Eval(context)


CLUTTER_REGION = ((1.0, 1.0, 0.0), (2.0, 1.5, 0.2))  # far from the box at (0.5, 0, 0.05)


def test_detector_misses_the_stated_fraction_and_keeps_the_others_noise():
    _, plant, _, _, box, _ = scene()
    dut, context = seen_box(plant, box, seed=2, detection_probability=0.7)
    exact, exact_context = seen_box(plant, box, seed=2)
    steps, reported = 1000, 0
    for k in range(steps):
        detections = update(dut, context, k)
        always = update(exact, exact_context, k)
        if detections:
            reported += 1
            # A miss does not change the pose noise of what is reported.
            np.testing.assert_array_equal(detections[0].pose, always[0].pose)
    # Binomial(1000, 0.7): standard deviation 0.0145.
    assert reported / steps == pytest.approx(0.7, abs=0.05)
    assert dut.detector_state(context).num_missed == steps - reported
    assert exact.detector_state(exact_context).num_missed == 0


def test_detector_clutter_is_poisson_in_its_region():
    _, plant, _, _, box, _ = scene()
    dut, context = seen_box(plant, box, seed=4, clutter_rate=2.0, clutter_region=CLUTTER_REGION)
    counts, clutter = [], []
    for k in range(500):
        detections = update(dut, context, k)
        far = [d for d in detections if d.pose[0] >= 1.0]
        counts.append(len(far))
        clutter.extend(far)
        assert len(detections) - len(far) == 1  # the true report, somewhere in the list
        assert all(d.time == pytest.approx(0.1 * k) and d.object_name == "box" for d in detections)
    assert np.mean(counts) == pytest.approx(2.0, abs=0.2) and np.var(counts) == pytest.approx(2.0, rel=0.25)
    poses = np.array([d.pose for d in clutter])
    lower, upper = np.array(CLUTTER_REGION)
    assert np.all(poses[:, :3] >= lower) and np.all(poses[:, :3] <= upper)
    assert np.all((poses[:, 3] >= -np.pi) & (poses[:, 3] < np.pi))
    np.testing.assert_allclose(clutter[0].covariance, np.diag([0.005, 0.005, 0.005, 0.05]) ** 2)
    assert dut.detector_state(context).num_clutter == len(clutter)


def test_detector_wrong_object_reports_carry_the_other_name():
    _, plant, _, _, box, _ = scene()
    objects = [
        DetectableObject("box", box, type_likelihoods=(0.7, 0.3)),
        DetectableObject("other", plant.world_body(), labels=(999,), type_likelihoods=(0.5, 0.5)),
    ]
    dut = SimulatedObjectDetector(plant, objects, 0.1, min_pixels=5, wrong_object_probability=1.0)
    context = dut.CreateDefaultContext()
    poses = [RigidTransform()] * plant.num_bodies()
    dut.get_input_port(1).FixValue(context, poses)
    dut.get_input_port(0).FixValue(context, label_image(int(box.index()), 5))
    (detection,) = update(dut, context, 0)
    assert detection.object_name == "other"
    np.testing.assert_allclose(detection.type_likelihoods, [0.5, 0.5])
    assert dut.detector_state(context).num_wrong_object == 1
    # With one object there is no other name to report.
    single, single_context = seen_box(plant, box, wrong_object_probability=1.0)
    assert update(single, single_context, 0)[0].object_name == "box"


def test_object_filter_rejects_and_counts_clutter_outside_the_gate_and_converges():
    _, plant, _, _, box, _ = scene()
    for region, exact in ((CLUTTER_REGION, True), (((0.3, -0.2, 0.0), (0.7, 0.2, 0.1)), False)):
        dut, context = seen_box(plant, box, seed=1, detection_probability=0.8, clutter_rate=1.0, clutter_region=region)
        object_filter = ObjectFilter([BOX_SPEC_2], 0.1)
        filter_context = object_filter.CreateDefaultContext()
        true_reports = 0
        for k in range(60):
            detections = update(dut, context, k)
            true_reports += sum(abs(d.pose[0] - 0.5) < 0.05 and abs(d.pose[1]) < 0.05 for d in detections)
            object_filter.get_input_port(0).FixValue(filter_context, detections)
            filter_context.SetTime(0.1 * k)
            object_filter.CalcForcedUnrestrictedUpdate(filter_context, filter_context.get_mutable_state())
        counts = dut.detector_state(context)
        belief = object_filter.get_object_belief_output_port().Eval(filter_context)
        state = object_filter.get_filter_state(filter_context)
        assert counts.num_missed > 0 and counts.num_clutter > 20
        np.testing.assert_array_equal(belief.rejected_detections, state.num_rejected)
        if exact:  # every clutter report far outside the gate: each one rejected and counted, every true one taken
            assert int(state.num_rejected[0]) == counts.num_clutter
            assert int(state.num_detections[0]) == true_reports == 60 - counts.num_missed
        else:  # clutter around the box too: most of it is still rejected, and the filter still converges
            assert int(state.num_rejected[0]) >= 0.8 * counts.num_clutter
        np.testing.assert_allclose(belief.means[0][0][:3], [0.5, 0.0, 0.05], atol=0.01)


BOX_SPEC_2 = ObjectSpec(
    name="box",
    types=(ObjectType("small", (BoxPart((0.1, 0.1, 0.1)),)), ObjectType("tall", (BoxPart((0.1, 0.1, 0.2)),))),
    type_prior=(0.5, 0.5),
    initial_pose=(0.5, 0.0, 0.05, 0.3),
    initial_covariance=np.diag([0.05**2, 0.05**2, 0.01**2, 0.3**2]),
)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"detection_probability": 1.5}, r"detection_probability must be a number in \[0, 1\], got 1.5"),
        ({"detection_probability": float("nan")}, "detection_probability must be a number in"),
        ({"wrong_object_probability": -0.1}, "wrong_object_probability must be a number in"),
        ({"clutter_rate": -1.0, "clutter_region": CLUTTER_REGION}, "clutter_rate must be a non-negative number"),
        ({"clutter_rate": True, "clutter_region": CLUTTER_REGION}, "clutter_rate must be a non-negative .* got True"),
        ({"clutter_rate": float("inf"), "clutter_region": CLUTTER_REGION}, "got inf"),
        ({"clutter_rate": 0.5}, "clutter_rate 0.5 needs a clutter_region"),
        ({"clutter_region": ((0, 0, 1), (1, 1, 0))}, "lower < upper"),
        ({"clutter_region": "table"}, "clutter_region must be .lower, upper."),
    ],
)
def test_detector_bad_error_parameters_are_named(kwargs, match):
    _, plant, _, _, box, _ = scene()
    with pytest.raises(InvalidParameterError, match=match):
        make_detector(plant, box, **kwargs)


# -- contact sensor: links --------------------------------------------------------------------------
def contact_query(box_position, positions):
    builder, plant, scene_graph, panda, _, _ = scene(box_position=box_position)
    diagram = builder.Build()
    diagram_context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(diagram_context), panda, positions)
    query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(diagram_context))
    return plant, panda, query_object


def test_contact_sensor_link_mode_reports_bodies_not_points():
    plant, panda, query_object = contact_query((0.0, 0.0, 0.5), np.zeros(9))  # the box inside the arm
    point, link = ContactSensor(plant, [panda]), ContactSensor(plant, [panda], mode="link")
    assert point.mode == "point" and link.mode == "link"
    assert link.get_contact_bodies_output_port().get_name() == "contact_bodies"
    reports = {}
    for dut in (point, link):
        context = dut.CreateDefaultContext()
        assert not dut.get_contact_bodies_output_port().Eval(context)  # unconnected: no contact
        dut.get_query_object_input_port().FixValue(context, query_object)
        reports[dut.mode] = (
            dut.get_contacts_output_port().Eval(context),
            dut.get_contact_bodies_output_port().Eval(context),
        )
    points, bodies = reports["link"]
    assert points.shape == (0, 3)  # a link sensor does not say where
    assert isinstance(bodies, ContactBodiesMessage) and bodies
    assert reports["point"][0].shape[0] >= 1 and reports["point"][1] == bodies  # the same bodies in both modes
    assert list(bodies.body_indices) == sorted(bodies.body_indices)
    robot_bodies = {int(b) for b in plant.GetBodyIndices(panda)}
    assert set(bodies.body_indices) <= robot_bodies
    assert bodies.body_names == tuple(plant.get_body(BodyIndex(b)).name() for b in bodies.body_indices)
    # The bodies named are those of the pairs between a robot geometry and the box.
    touching = set()
    inspector = query_object.inspector()
    for pair in query_object.ComputePointPairPenetration():
        for mine, theirs in ((pair.id_A, pair.id_B), (pair.id_B, pair.id_A)):
            body, other = (plant.GetBodyFromFrameId(inspector.GetFrameId(g)) for g in (mine, theirs))
            if int(body.index()) in robot_bodies and int(other.index()) not in robot_bodies:
                touching.add(int(body.index()))
    assert set(bodies.body_indices) == touching


def test_contact_sensor_link_mode_without_contact_and_bad_mode():
    plant, panda, query_object = contact_query((2.0, 2.0, 0.05), PANDA_HOME_POSITIONS)
    dut = ContactSensor(plant, [panda], mode="link")
    context = dut.CreateDefaultContext()
    dut.get_query_object_input_port().FixValue(context, query_object)
    assert dut.get_contact_bodies_output_port().Eval(context) == ContactBodiesMessage((), ())
    with pytest.raises(
        InvalidParameterError, match=r"ContactSensor mode must be one of \('point', 'link'\), got 'torque'"
    ):
        ContactSensor(plant, [panda], mode="torque")
