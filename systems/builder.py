"""AddBeliefStack: wires a camera, the two filters, fusion and (optionally) the Meshcat visualiser.

Data flows one way (DESIGN.md)::

    SceneGraph ──query──> RgbdSensor ──depth, X_WC──────────────> OccupancyGridFilter ──occupancy──┐
        │                     └──label──> SimulatedObjectDetector ──> ObjectFilter ──object_belief─┤
        ├──query──> ContactSensor ──contacts_W──> OccupancyGridFilter                             v
        └──query──> OccupancyGridFilter (robot cells)                  BeliefFusion ──> MeshcatBeliefVisualizer
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    Meshcat,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from drake_belief.grid import OccupancyGrid, VoxelGrid
from drake_belief.systems.fusion_system import BeliefFusion
from drake_belief.systems.messages import ObjectSpec
from drake_belief.systems.object_filter import ObjectFilter, validate_object_specs
from drake_belief.systems.occupancy_filter import OccupancyGridFilter
from drake_belief.systems.sensors import ContactSensor, DetectableObject, SimulatedObjectDetector
from drake_belief.systems.visualizer import MeshcatBeliefVisualizer

DEFAULT_RENDERER_NAME = "drake_belief_vtk"


@dataclass
class BeliefStack:
    """The systems :func:`AddBeliefStack` added (all in the builder).

    Attributes:
        camera: the RgbdSensor (depth and label images, ``body_pose_in_world``).
        detector: the SimulatedObjectDetector (label image -> ``detections``).
        object_filter: the ObjectFilter (``detections`` -> ``object_belief``).
        contact_sensor: the ContactSensor (``query_object`` -> ``contacts_W``).
        occupancy_filter: the OccupancyGridFilter (-> ``occupancy``).
        fusion: the BeliefFusion (-> ``object_posterior``, ``occupancy_posterior``).
        visualizer: the MeshcatBeliefVisualizer, or None when built headless.
    """

    camera: RgbdSensor
    detector: SimulatedObjectDetector
    object_filter: ObjectFilter
    contact_sensor: ContactSensor
    occupancy_filter: OccupancyGridFilter
    fusion: BeliefFusion
    visualizer: MeshcatBeliefVisualizer | None = None


def MakeDepthCamera(
    camera_info: CameraInfo,
    *,
    renderer_name: str = DEFAULT_RENDERER_NAME,
    depth_range: tuple[float, float] = (0.1, 3.0),
) -> DepthRenderCamera:
    """A DepthRenderCamera with the given intrinsics and depth range (clipping just outside it)."""
    near, far = float(depth_range[0]), float(depth_range[1])
    if not 0.0 < near < far:
        raise ValueError(f"depth_range must be 0 < min < max, got {depth_range!r}")
    core = RenderCameraCore(renderer_name, camera_info, ClippingRange(0.5 * near, 1.5 * far), RigidTransform())
    return DepthRenderCamera(core, DepthRange(near, far))


def _check_detectable_objects(specs: tuple[ObjectSpec, ...], detectable_objects: Sequence[DetectableObject]) -> None:
    """Each detectable object names one of ``specs`` and gives one type likelihood per type."""
    types_of = {spec.name: spec.types for spec in specs}
    for k, detectable in enumerate(detectable_objects):
        name = getattr(detectable, "name", None)
        if name not in types_of:
            raise ValueError(
                f"detectable_objects[{k}] is named {name!r}, which is not among the objects {sorted(types_of)}")
        count = np.asarray(detectable.type_likelihoods).reshape(-1).shape[0]
        if count != len(types_of[name]):
            type_names = [t.name for t in types_of[name]]
            raise ValueError(
                f"detectable_objects[{k}] ({name!r}) has {count} type likelihoods, but object {name!r} has "
                f"{len(type_names)} types {type_names}")


def AddBeliefStack(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    *,
    objects: Sequence[ObjectSpec],
    detectable_objects: Sequence[DetectableObject],
    grid: VoxelGrid | OccupancyGrid,
    robot_model_instances: Sequence[ModelInstanceIndex],
    X_PC: RigidTransform,
    camera_parent_frame: Frame | None = None,
    camera_info: CameraInfo | None = None,
    depth_range: tuple[float, float] = (0.1, 3.0),
    renderer_name: str = DEFAULT_RENDERER_NAME,
    body_poses: OutputPort | None = None,
    period: float = 0.1,
    num_samples: int = 64,
    seed: int = 0,
    detector_noise: Sequence[float] = (0.005, 0.005, 0.005, 0.05),
    min_pixels: int = 20,
    occupancy_filter_options: dict | None = None,
    meshcat: Meshcat | None = None,
    visualizer_options: dict | None = None,
) -> BeliefStack:
    """Adds the belief stack: camera, detector, object filter, contact sensor, occupancy filter, fusion, visualiser.

    The camera is an RgbdSensor (depth image and label image) rendered by a VTK
    render engine ``renderer_name``, added to ``scene_graph`` unless it already
    has one of that name. Every filter and sensor updates every ``period``
    seconds. With ``meshcat=None`` everything builds headless (no visualiser);
    with a Meshcat, a MeshcatBeliefVisualizer draws the fused belief, publishing
    every ``period`` seconds.

    Args:
        builder: the DiagramBuilder that holds ``scene_graph`` (and usually ``plant``).
        plant: the finalised MultibodyPlant, registered with ``scene_graph``.
        scene_graph: the SceneGraph.
        objects: the ObjectSpecs of the objects to believe about.
        detectable_objects: what the simulated detector reports (names must be
            among ``objects``' names; type likelihoods one per type).
        grid: the occupancy grid's VoxelGrid (or an OccupancyGrid with its prior and evidence).
        robot_model_instances: the robot's model instances (its cells are swept,
            its own points in the depth image are dropped).
        X_PC: the camera body's pose in ``camera_parent_frame`` (RgbdSensor
            convention: +z forward, +y down; see scenes.camera_pose_looking_at).
        camera_parent_frame: a plant frame the camera is attached to (it moves
            with it), or None for the world.
        camera_info: the camera's intrinsics (default 160x120, 45 degree vertical field of view).
        depth_range: the depth camera's (min, max) range in metres; max is also
            the occupancy filter's max range.
        renderer_name: the SceneGraph renderer the camera uses.
        body_poses: an output port of every body's pose (ground truth, for the
            simulated detector); default: ``plant``'s ``body_poses`` output
            (then the plant must be a system of ``builder``).
        period: update period of the detector and the filters, in seconds.
        num_samples: pose samples per object type in fusion.
        seed: seed of the detector's noise and of fusion's samples.
        detector_noise: the detector's standard deviations (x, y, z in m, yaw in rad).
        min_pixels: label pixels an object needs to count as seen.
        occupancy_filter_options: extra keyword arguments of OccupancyGridFilter
            (e.g. ``prior``, ``robot_margin``).
        meshcat: a Meshcat to draw in, or None for none.
        visualizer_options: extra keyword arguments of MeshcatBeliefVisualizer.

    Returns:
        A :class:`BeliefStack` of the added systems.

    Raises:
        ValueError: a detectable object whose name is not among ``objects``'
            names, or whose type likelihoods are not one per type of that
            object (checked before anything is added to the builder).
    """
    specs = validate_object_specs(objects)
    _check_detectable_objects(specs, detectable_objects)
    if camera_info is None:
        camera_info = CameraInfo(160, 120, np.pi / 4)
    if not scene_graph.HasRenderer(renderer_name):
        scene_graph.AddRenderer(renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))

    if camera_parent_frame is None:
        parent_id, X_PB = scene_graph.world_frame_id(), X_PC
    else:
        parent_id = plant.GetBodyFrameIdOrThrow(camera_parent_frame.body().index())
        X_PB = camera_parent_frame.GetFixedPoseInBodyFrame().multiply(X_PC)
    camera = builder.AddSystem(
        RgbdSensor(parent_id, X_PB, MakeDepthCamera(camera_info, renderer_name=renderer_name, depth_range=depth_range))
    )
    camera.set_name("belief_camera")
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())

    detector = builder.AddSystem(SimulatedObjectDetector(
        plant, detectable_objects, period, seed=seed, noise=detector_noise, min_pixels=min_pixels))
    detector.set_name("object_detector")
    builder.Connect(camera.label_image_output_port(), detector.get_label_image_input_port())
    builder.Connect(body_poses if body_poses is not None else plant.get_body_poses_output_port(),
                    detector.get_body_poses_input_port())

    object_filter = builder.AddSystem(ObjectFilter(specs, period))
    object_filter.set_name("object_filter")
    builder.Connect(detector.get_detections_output_port(), object_filter.get_detections_input_port())

    contact_sensor = builder.AddSystem(ContactSensor(plant, robot_model_instances))
    contact_sensor.set_name("contact_sensor")
    builder.Connect(scene_graph.get_query_output_port(), contact_sensor.get_query_object_input_port())

    options = {"max_range": float(depth_range[1])}
    options.update(occupancy_filter_options or {})
    occupancy_filter = builder.AddSystem(
        OccupancyGridFilter(grid, camera_info, list(robot_model_instances), period, plant=plant, **options))
    occupancy_filter.set_name("occupancy_filter")
    builder.Connect(camera.depth_image_32F_output_port(), occupancy_filter.get_depth_image_input_port())
    # The depth image is in the sensor frame, which RgbdSensor puts at its body (X_BS = identity above).
    builder.Connect(camera.body_pose_in_world_output_port(), occupancy_filter.get_X_WC_input_port())
    builder.Connect(scene_graph.get_query_output_port(), occupancy_filter.get_query_object_input_port())
    builder.Connect(contact_sensor.get_contacts_output_port(), occupancy_filter.get_contacts_input_port())

    fusion = builder.AddSystem(BeliefFusion(specs, grid, num_samples=num_samples, seed=seed))
    fusion.set_name("belief_fusion")
    builder.Connect(object_filter.get_object_belief_output_port(), fusion.get_object_belief_input_port())
    builder.Connect(occupancy_filter.get_occupancy_output_port(), fusion.get_occupancy_input_port())

    visualizer = None
    if meshcat is not None:
        visualizer_kwargs = {"publish_period": period}
        visualizer_kwargs.update(visualizer_options or {})
        visualizer = builder.AddSystem(MeshcatBeliefVisualizer(meshcat, specs, **visualizer_kwargs))
        visualizer.set_name("belief_visualizer")
        builder.Connect(fusion.get_occupancy_posterior_output_port(), visualizer.occupancy_posterior_input_port)
        builder.Connect(fusion.get_object_posterior_output_port(), visualizer.object_posterior_input_port)

    return BeliefStack(
        camera=camera, detector=detector, object_filter=object_filter, contact_sensor=contact_sensor,
        occupancy_filter=occupancy_filter, fusion=fusion, visualizer=visualizer,
    )
