"""AddBeliefStack with your own detector and camera ports, every mistake refused before anything is added."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import RenderEngineVtkParams
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
from pydrake.systems.sensors import CameraInfo, ImageDepth16U, ImageDepth32F, RgbdSensor

from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.objects import BoxPart, Detection, ObjectSpec, ObjectType
from drake_belief.systems import AddBeliefStack, DepthNoise, DepthNoiseOptions, MakeDepthCamera, VoxelGrid
from drake_belief.systems.scenes import MakeTableTopScene, SceneBox, camera_pose_looking_at
from drake_belief.systems.sensors import DetectableObject

BOX_SIZE = (0.07, 0.07, 0.07)
SPEC = ObjectSpec(
    name="box",
    types=(ObjectType("small", (BoxPart(BOX_SIZE),)),),
    type_prior=(1.0,),
    initial_pose=(0.5, 0.0, 0.035, 0.0),
    initial_covariance=np.diag([0.01, 0.01, 0.01, 0.1]),
)
GRID = VoxelGrid((16, 20, 8), 0.04, (0.2, -0.4, 0.0))
INFO = CameraInfo(32, 24, np.pi / 4)
X_WCamera = camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04))


def a_detection() -> Detection:
    return Detection("box", np.array([0.5, 0.0, 0.035, 0.0]), np.diag([1e-4, 1e-4, 1e-4, 1e-2]), np.array([1.0]))


def user_setup():
    """A table-top scene, your camera (an RgbdSensor of yours) and your detector (a constant list of Detection)."""
    builder = DiagramBuilder()
    scene = MakeTableTopScene(builder, objects=[SceneBox("box", BOX_SIZE, RigidTransform([0.5, 0.0, 0.035]))])
    from pydrake.geometry import MakeRenderEngineVtk

    scene.scene_graph.AddRenderer("mine", MakeRenderEngineVtk(RenderEngineVtkParams()))
    camera = builder.AddSystem(
        RgbdSensor(scene.scene_graph.world_frame_id(), X_WCamera, MakeDepthCamera(INFO, renderer_name="mine"))
    )
    builder.Connect(scene.scene_graph.get_query_output_port(), camera.query_object_input_port())
    detector = builder.AddSystem(ConstantValueSource(AbstractValue.Make([a_detection()])))
    return builder, scene, camera, detector


def common(scene) -> dict:
    return dict(objects=[SPEC], grid=GRID, robot_model_instances=scene.robot_model_instances, period=0.1)


def test_your_detector_and_camera_feed_the_filters():
    builder, scene, camera, detector = user_setup()
    count = len(builder.GetSystems())
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **common(scene),
        detections=detector.get_output_port(),
        depth_image=camera.depth_image_32F_output_port(),
        X_WC=camera.body_pose_in_world_output_port(),
        camera_info=INFO,
        num_samples=8,
        static_geometry=[scene.table],
    )
    assert stack.camera is None and stack.detector is None
    assert len(stack.occupancy_filter.static_geometry_ids) == 1  # the table's box
    assert len(builder.GetSystems()) == count + 4  # object filter, contact sensor, occupancy filter, fusion
    assert not scene.scene_graph.HasRenderer("drake_belief_vtk")  # no camera of the stack's: no renderer
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.35)
    context = simulator.get_context()
    belief = stack.object_filter.get_object_belief_output_port().Eval(stack.object_filter.GetMyContextFromRoot(context))
    assert belief.num_detections[0] >= 3
    occupancy = stack.occupancy_filter.get_occupancy_output_port().Eval(
        stack.occupancy_filter.GetMyContextFromRoot(context)
    )
    assert np.asarray(occupancy.occupancy.observed).sum() > 50  # your camera's depth was integrated


def test_your_detector_with_the_stacks_camera_and_your_camera_through_depth_noise():
    builder, scene, camera, detector = user_setup()
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **common(scene),
        detections=detector.get_output_port(),
        X_PC=X_WCamera,
        camera_info=INFO,
    )
    assert isinstance(stack.camera, RgbdSensor) and stack.detector is None
    mine = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **common(scene),
        detections=detector.get_output_port(),
        depth_image=camera.depth_image_32F_output_port(),
        X_WC=camera.body_pose_in_world_output_port(),
        camera_info=INFO,
        depth_noise=DepthNoiseOptions(dropout=0.5),
        name="mine",
    )
    assert mine.camera is None and isinstance(mine.depth_noise, DepthNoise)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    depth = mine.occupancy_filter.get_depth_image_input_port().Eval(mine.occupancy_filter.GetMyContextFromRoot(context))
    assert np.isnan(np.asarray(depth.data)).mean() == pytest.approx(0.5, abs=0.15)  # through the noise


def test_a_depth_image_in_millimetres_is_converted_to_metres():
    builder, scene, camera, detector = user_setup()
    millimetres = ImageDepth16U(32, 24)
    millimetres.mutable_data[:] = 1500
    millimetres.mutable_data[0, :3, 0] = (0, 65535, 2000)  # too close, too far, 2 m
    source = ConstantValueSource(AbstractValue.Make(millimetres))
    builder.AddSystem(source)
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **common(scene),
        detections=detector.get_output_port(),
        depth_image=source.get_output_port(),
        X_WC=camera.body_pose_in_world_output_port(),
        camera_info=INFO,
    )
    assert stack.depth_converter is not None and stack.depth_converter.get_name() == "belief_depth_to_32f"
    context = builder.Build().CreateDefaultContext()
    depth = stack.occupancy_filter.get_depth_image_input_port().Eval(
        stack.occupancy_filter.GetMyContextFromRoot(context)
    )
    assert isinstance(depth, ImageDepth32F)
    values = np.asarray(depth.data)[:, :, 0]
    np.testing.assert_array_equal(values[0, :3], [0.0, np.inf, 2.0])
    assert (values[1:] == 1.5).all()


def _mistakes(builder, scene, camera, detector):
    """(keyword arguments, error type, message pattern) of every refused call."""
    other = DiagramBuilder().AddSystem(ConstantValueSource(AbstractValue.Make([])))
    vector = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
    image16 = builder.AddSystem(ConstantValueSource(AbstractValue.Make(ImageDepth16U(16, 12))))
    wrong_size = builder.AddSystem(ConstantValueSource(AbstractValue.Make(ImageDepth32F(64, 48))))
    a_list = builder.AddSystem(ConstantValueSource(AbstractValue.Make([])))
    a_dict = builder.AddSystem(ConstantValueSource(AbstractValue.Make({"box": 1})))
    detectable = [DetectableObject("box", scene.plant.GetBodyByName("box").index(), type_likelihoods=(1.0,))]
    depth = camera.depth_image_32F_output_port()
    pose = camera.body_pose_in_world_output_port()
    mine = dict(detections=detector.get_output_port())
    yours = dict(mine, depth_image=depth, X_WC=pose, camera_info=INFO)
    return [
        (dict(mine, detectable_objects=detectable, X_PC=X_WCamera), InvalidParameterError, "not both"),
        (dict(X_PC=X_WCamera), InvalidParameterError, "give detectable_objects .* or detections"),
        (dict(detections=detector, X_PC=X_WCamera), InvalidTypeError, "detections must be an OutputPort"),
        (dict(detections=vector.get_output_port(), X_PC=X_WCamera), InvalidTypeError, "vector-valued"),
        (dict(detections=other.get_output_port(), X_PC=X_WCamera), InvalidParameterError, "not of a system in"),
        (dict(detections=depth, X_PC=X_WCamera), InvalidTypeError, "detections must carry a list"),
        (dict(detections=a_dict.get_output_port(), X_PC=X_WCamera), InvalidTypeError, "carries dict"),
        (dict(mine), InvalidParameterError, "X_PC .* is needed"),
        (dict(mine, depth_image=depth, camera_info=INFO), InvalidParameterError, "depth_image was given without X_WC"),
        (dict(mine, X_WC=pose, X_PC=X_WCamera), InvalidParameterError, "X_WC was given without depth_image"),
        (dict(yours, camera_info=None), InvalidParameterError, "depth_image needs camera_info"),
        (dict(yours, depth_image=image16.get_output_port()), InvalidParameterError, "16x12 pixels.*32x24"),
        (dict(yours, depth_image=pose), InvalidTypeError, "depth_image must carry an ImageDepth32F .* RigidTransform"),
        (dict(yours, depth_image=wrong_size.get_output_port()), InvalidParameterError, "64x48 pixels.*32x24"),
        (dict(yours, X_WC=vector.get_output_port()), InvalidTypeError, "X_WC must be an abstract-valued"),
        (dict(yours, X_WC=a_list.get_output_port()), InvalidTypeError, "X_WC must carry a RigidTransform"),
        (dict(yours, X_PC=X_WCamera), InvalidParameterError, "leave them None"),
        (
            dict(depth_image=depth, X_WC=pose, camera_info=INFO, detectable_objects=detectable),
            InvalidParameterError,
            "label image",
        ),
        (dict(yours, static_geometry=["table"]), InvalidParameterError, r"static_geometry\[0\] must be"),
    ]


def test_every_mistake_is_refused_by_name_and_the_builder_is_left_as_it_was():
    builder, scene, camera, detector = user_setup()
    mistakes = _mistakes(builder, scene, camera, detector)
    count = len(builder.GetSystems())
    for arguments, error, pattern in mistakes:
        with pytest.raises(error, match=pattern):
            AddBeliefStack(builder, scene.plant, scene.scene_graph, **common(scene), **arguments)
        assert len(builder.GetSystems()) == count, pattern
        assert not scene.scene_graph.HasRenderer("drake_belief_vtk"), pattern
    # The ports are still free to use: a correct call afterwards builds.
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **common(scene),
        detections=detector.get_output_port(),
        depth_image=camera.depth_image_32F_output_port(),
        X_WC=camera.body_pose_in_world_output_port(),
        camera_info=INFO,
    )
    builder.Build()
    assert stack.camera is None
