"""AddBeliefStack: wires a camera, the two filters, fusion and (optionally) the Meshcat visualiser.

Data flows one way (docs/design.md)::

    SceneGraph ──query──> RgbdSensor ──depth, X_WC──────────────> OccupancyGridFilter ──occupancy──┐
        │                     └──label──> SimulatedObjectDetector ──> ObjectFilter ──object_belief─┤
        ├──query──> ContactSensor ──contacts_W──> OccupancyGridFilter                             v
        │           (contact_mode="link": ──contact_bodies──>)
        └──query──> OccupancyGridFilter (robot cells)                  BeliefFusion ──> MeshcatBeliefVisualizer
    robot positions ──robot_positions──> OccupancyGridFilter (the motion's swept cells, with a robot query)

With ``depth_noise`` a DepthNoise system sits on the depth image's way (RgbdSensor ──> DepthNoise ──> filter).
With ``detections=`` (your detector's output port) no SimulatedObjectDetector is added: the port feeds the
ObjectFilter; with ``depth_image=`` and ``X_WC=`` (your camera's ports) no RgbdSensor is added: they feed the
OccupancyGridFilter (through DepthImageTo32F for a depth image in millimetres, and DepthNoise when asked for).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import cast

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
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from drake_belief import OccupancyGrid, VoxelGrid
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.objects import ObjectSpec
from drake_belief.systems._checks import as_rigid_transform, check_period
from drake_belief.systems.depth_noise import DepthNoise, DepthNoiseOptions
from drake_belief.systems.fusion_system import DEFAULT_CONTACT_STUFF_DENSITY, BeliefFusion
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.object_filter import ObjectFilter
from drake_belief.systems.occupancy_filter import OccupancyGridFilter
from drake_belief.systems.options import OccupancyFilterOptions, VisualizerOptions, check_options
from drake_belief.systems.own_sensors import DepthImageTo32F, check_own_sensors
from drake_belief.systems.sensors import ContactSensor, DetectableObject, SimulatedObjectDetector
from drake_belief.systems.visualizer import MeshcatBeliefVisualizer

__all__ = [
    "DEFAULT_RENDERER_NAME",
    "DEFAULT_STACK_NAME",
    "AddBeliefStack",
    "BeliefStack",
    "MakeDepthCamera",
]

DEFAULT_RENDERER_NAME = "drake_belief_vtk"


@dataclass
class BeliefStack:
    """The systems :func:`AddBeliefStack` added (all in the builder).

    Attributes:
        camera: the RgbdSensor (depth and label images, ``body_pose_in_world``),
            or None when the stack was given your camera's ``depth_image`` and ``X_WC``.
        detector: the SimulatedObjectDetector (label image -> ``detections``),
            or None when the stack was given your detector's ``detections``.
        object_filter: the ObjectFilter (``detections`` -> ``object_belief``).
        contact_sensor: the ContactSensor (``query_object`` -> ``contacts_W`` or, in
            ``contact_mode="link"``, ``contact_bodies``).
        occupancy_filter: the OccupancyGridFilter (-> ``occupancy``).
        fusion: the BeliefFusion (-> ``object_posterior``, ``occupancy_posterior``).
        visualizer: the MeshcatBeliefVisualizer, or None when built headless.
        depth_noise: the DepthNoise between the camera and the occupancy filter, or None (exact depth).
        depth_converter: the DepthImageTo32F (millimetres to metres) after your
            camera's ImageDepth16U port, or None.
    """

    camera: RgbdSensor | None
    detector: SimulatedObjectDetector | None
    object_filter: ObjectFilter
    contact_sensor: ContactSensor
    occupancy_filter: OccupancyGridFilter
    fusion: BeliefFusion
    visualizer: MeshcatBeliefVisualizer | None = None
    depth_noise: DepthNoise | None = None
    depth_converter: DepthImageTo32F | None = None


def MakeDepthCamera(
    camera_info: CameraInfo,
    *,
    renderer_name: str = DEFAULT_RENDERER_NAME,
    depth_range: tuple[float, float] = (0.1, 3.0),
) -> DepthRenderCamera:
    """A DepthRenderCamera with the given intrinsics and depth range (clipping just outside it)."""
    near, far = float(depth_range[0]), float(depth_range[1])
    if not 0.0 < near < far:
        raise InvalidParameterError(f"depth_range must be 0 < min < max, got {depth_range!r}")
    core = RenderCameraCore(renderer_name, camera_info, ClippingRange(0.5 * near, 1.5 * far), RigidTransform())
    return DepthRenderCamera(core, DepthRange(near, far))


def _check_detectable_objects(specs: tuple[ObjectSpec, ...], detectable_objects: Sequence[DetectableObject]) -> None:
    """Each detectable object names one of ``specs`` and gives one type likelihood per type."""
    types_of = {spec.name: spec.types for spec in specs}
    for k, detectable in enumerate(detectable_objects):
        name = getattr(detectable, "name", None)
        if name not in types_of:
            raise InvalidParameterError(
                f"detectable_objects[{k}] is named {name!r}, which is not among the objects {sorted(types_of)}"
            )
        count = np.asarray(detectable.type_likelihoods).reshape(-1).shape[0]
        if count != len(types_of[name]):
            type_names = [t.name for t in types_of[name]]
            raise InvalidParameterError(
                f"detectable_objects[{k}] ({name!r}) has {count} type likelihoods, but object {name!r} has "
                f"{len(type_names)} types {type_names}"
            )


# The systems one stack adds, as (BeliefStack attribute, name suffix): stack "belief" names its camera "belief_camera".
_SYSTEM_SUFFIXES = (
    ("camera", "camera"),
    ("detector", "object_detector"),
    ("object_filter", "object_filter"),
    ("contact_sensor", "contact_sensor"),
    ("occupancy_filter", "occupancy_filter"),
    ("fusion", "fusion"),
    ("visualizer", "visualizer"),
    ("depth_noise", "depth_noise"),
    ("depth_converter", "depth_to_32f"),
)
DEFAULT_STACK_NAME = "belief"


def _system_names(stack_name: str) -> dict[str, str]:
    return {attribute: f"{stack_name}_{suffix}" for attribute, suffix in _SYSTEM_SUFFIXES}


def _in_builder(builder: DiagramBuilder, system: object) -> bool:
    return any(candidate is system for candidate in builder.GetSystems())


def _stack_name(builder: DiagramBuilder, name: str | None) -> str:
    """``name`` checked against the builder's system names, or the first free default: belief, belief_2, ..."""
    taken = {system.get_name() for system in builder.GetSystems()}
    if name is None:
        candidates = (DEFAULT_STACK_NAME if k == 1 else f"{DEFAULT_STACK_NAME}_{k}" for k in range(1, len(taken) + 2))
        return next(c for c in candidates if taken.isdisjoint(_system_names(c).values()))
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f"AddBeliefStack name must be a non-empty string, got {name!r}")
    clash = sorted(taken.intersection(_system_names(name).values()))
    if clash:
        raise InvalidParameterError(
            f"AddBeliefStack name {name!r}: the builder already has systems named {clash} (another stack of that "
            "name?); give another name"
        )
    return name


def _check_depth_range(depth_range: tuple[float, float]) -> tuple[float, float]:
    try:
        near, far = (float(v) for v in depth_range)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"depth_range must be (min, max) in metres, got {depth_range!r}") from None
    if not (math.isfinite(near) and math.isfinite(far) and 0.0 < near < far):
        raise InvalidParameterError(f"depth_range must be 0 < min < max, finite, got {depth_range!r}")
    return near, far


def AddBeliefStack(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    *,
    objects: Sequence[ObjectSpec],
    detectable_objects: Sequence[DetectableObject] | None = None,
    grid: VoxelGrid | OccupancyGrid,
    robot_model_instances: Sequence[ModelInstanceIndex],
    X_PC: RigidTransform | np.ndarray | None = None,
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
    detection_probability: float = 1.0,
    wrong_object_probability: float = 0.0,
    clutter_rate: float = 0.0,
    occupancy_filter_options: OccupancyFilterOptions | None = None,
    robot_query: RobotCellQuery | None = None,
    robot_positions: OutputPort | None = None,
    meshcat: Meshcat | None = None,
    visualizer_options: VisualizerOptions | None = None,
    name: str | None = None,
    depth_noise: DepthNoiseOptions | None = None,
    contact_mode: str = "point",
    contact_stuff_density: float | None = DEFAULT_CONTACT_STUFF_DENSITY,
    detections: OutputPort | None = None,
    depth_image: OutputPort | None = None,
    X_WC: OutputPort | None = None,  # noqa: N803 (monogram pose name)
    static_geometry: Sequence[object] = (),
) -> BeliefStack:
    """Adds the belief stack: camera, detector, object filter, contact sensor, occupancy filter, fusion, visualiser.

    **Your own detector and camera.** ``detections=`` (an output port of your
    detector, carrying a list of :class:`~drake_belief.systems.Detection`)
    feeds the ObjectFilter and no SimulatedObjectDetector is added (then leave
    ``detectable_objects`` None; ``body_poses`` and the detector's noise
    arguments are not used). ``depth_image=`` (an ImageDepth32F port in
    metres, or ImageDepth16U in millimetres, converted)
    with ``X_WC=`` (a RigidTransform port: the pose of the depth image's
    optical frame in the world) and ``camera_info=`` (its intrinsics) feed the
    OccupancyGridFilter and no RgbdSensor is added (then leave ``X_PC`` and
    ``camera_parent_frame`` None, and give ``detections`` too: the simulated
    detector reads the stack's own camera's label image). Each port is checked
    (its system is in ``builder``, it is abstract-valued, its value is of the
    type the stack's input takes) before anything is added, and it is wired
    only into systems this call adds, whose inputs are free; the
    :class:`BeliefStack`'s ``camera`` / ``detector`` is then None.

    **Known static geometry.** ``static_geometry=`` (GeometryIds, model
    instances or bodies of ``plant``: their collision geometries, e.g. the
    table) is known, not believed: depth points within the options'
    ``static_margin`` of it carve free space but mark nothing occupied, and
    the cells wholly inside it are marked swept
    (:mod:`~drake_belief.systems.static_geometry`).

    The camera is an RgbdSensor (depth image and label image) rendered by a VTK
    render engine ``renderer_name``, added to ``scene_graph`` unless it already
    has one of that name. Every filter and sensor updates every ``period``
    seconds. With ``meshcat=None`` everything builds headless (no visualiser);
    with a Meshcat, a MeshcatBeliefVisualizer draws the fused belief, publishing
    every ``period`` seconds.

    One builder can hold several stacks (two cameras, two robots): each call's
    systems are named ``<name>_camera``, ``<name>_object_detector``,
    ``<name>_object_filter``, ``<name>_contact_sensor``,
    ``<name>_occupancy_filter``, ``<name>_fusion`` and ``<name>_visualizer``,
    and the visualiser draws under the Meshcat path ``/<name>`` (unless
    ``visualizer_options`` gives a ``prefix``).

    Options are typed (:class:`~drake_belief.systems.OccupancyFilterOptions`,
    :class:`~drake_belief.systems.VisualizerOptions`) and check their fields
    when they are made; a dict of keyword arguments is refused with an error
    that names the class to use.

    Every argument is checked, and every system constructed, before anything is
    added to ``builder`` or ``scene_graph``: a call that raises leaves both as
    they were.

    Args:
        builder: the DiagramBuilder that holds ``scene_graph`` (and usually ``plant``).
        plant: the finalised MultibodyPlant, registered with ``scene_graph``.
        scene_graph: the SceneGraph.
        objects: the ObjectSpecs of the objects to believe about.
        detectable_objects: what the simulated detector reports (names must be
            among ``objects``' names; type likelihoods one per type); None
            with ``detections``.
        grid: the occupancy grid's VoxelGrid (or an OccupancyGrid with its prior and evidence).
        robot_model_instances: the robot's model instances (its cells are swept,
            its own points in the depth image are dropped).
        X_PC: the camera body's pose in ``camera_parent_frame``: a
            RigidTransform or a 4x4 homogeneous transform (RgbdSensor
            convention: +z forward, +y down; see
            ``drake_belief.systems.camera_pose_looking_at``); None with ``depth_image``.
        camera_parent_frame: a plant frame the camera is attached to (it moves
            with it), or None for the world.
        camera_info: the camera's intrinsics (default 160x120, 45 degree
            vertical field of view); required with ``depth_image`` (yours).
        depth_range: the depth camera's (min, max) range in metres; max is also
            the occupancy filter's max range.
        renderer_name: the SceneGraph renderer the camera uses.
        body_poses: an output port of every body's pose (ground truth, for the
            simulated detector), of a system in ``builder``; default:
            ``plant``'s ``body_poses`` output (then the plant must be a system
            of ``builder``).
        period: update period of the detector and the filters, in seconds.
        num_samples: pose samples per object type in fusion.
        seed: seed of the detector's noise and errors, of the depth noise and of fusion's samples.
        detector_noise: the detector's standard deviations (x, y, z in m, yaw in rad).
        min_pixels: label pixels an object needs to count as seen.
        detection_probability: the detector's probability of reporting a seen
            object (1: it never misses; see :class:`SimulatedObjectDetector`).
        wrong_object_probability: its probability of reporting a seen object
            under another object's name.
        clutter_rate: its mean clutter reports per update (objects at random
            poses), drawn in the grid's bounds.
        occupancy_filter_options: the occupancy filter's
            :class:`~drake_belief.systems.OccupancyFilterOptions` (e.g.
            ``prior``, ``robot_margin``), or None for the defaults; a
            ``max_range`` of None becomes ``depth_range``'s max.
        robot_query: a :class:`~drake_belief.systems.RobotCellQuery` on the
            robot's model (the one the sweep planner uses, on ``grid``): the
            occupancy filter then sweeps the cells wholly inside the robot
            along its motion between updates, linear in joint space between
            recorded configurations (``OccupancyGridFilter``'s docstring);
            None: the cells inside it at the update instants.
        robot_positions: with ``robot_query``, an output port of ``plant``'s
            position vector, of a system in ``builder`` (a kinematic scene's
            positions source); default: the positions of ``plant``'s state
            output (then the plant must be a system of ``builder``; a
            MatrixGain ``<name>_robot_positions`` selects them).
        meshcat: a Meshcat to draw in, or None for none.
        visualizer_options: the visualiser's
            :class:`~drake_belief.systems.VisualizerOptions`, or None for the
            defaults; a ``publish_period`` of None becomes ``period``, a
            ``prefix`` of None the stack's ``name``.
        depth_noise: a :class:`~drake_belief.systems.DepthNoiseOptions` to
            put a :class:`~drake_belief.systems.DepthNoise` (seeded by ``seed``)
            between the camera's depth image and the occupancy filter, named
            ``<name>_depth_noise``; None (the default): the filter gets the
            rendered depth, exact.
        contact_mode: what the contact sensor reports to the occupancy filter:
            ``"point"`` (default) the contact points (``contacts_W``: occupied
            evidence near each), ``"link"`` only the robot bodies in contact
            (``contact_bodies``: a contact set each, see
            :mod:`~drake_belief.systems.link_contacts`); the
            :class:`~drake_belief.systems.ContactSensor`'s ``mode``.
        contact_stuff_density: the BeliefFusion's: untracked matter in unseen
            space, lumps per cubic metre, the stuff prior of a contact set's
            cells without evidence (default
            :data:`~drake_belief.systems.fusion_system.DEFAULT_CONTACT_STUFF_DENSITY`;
            None: the grid's prior). Used only with link contacts.
        detections: your detector's output port (a list of Detection), or
            None for the simulated detector.
        depth_image: your camera's depth port (ImageDepth32F in metres, or
            ImageDepth16U in millimetres: a DepthImageTo32F ``<name>_depth_to_32f``
            converts it), or None for the stack's RgbdSensor.
        X_WC: your camera's pose port (RigidTransform of the depth image's
            optical frame in the world), with ``depth_image``.
        static_geometry: known static geometry (above); default none.
        name: the stack's name (its systems' name prefix); default
            ``"belief"``, or ``"belief_2"``, ``"belief_3"``, ... when the
            builder already holds a stack of that name.

    Returns:
        A :class:`BeliefStack` of the added systems.

    Raises:
        InvalidParameterError: a ``name`` whose system names the builder
            already has, a ``scene_graph`` or default ``body_poses`` source
            that is not in ``builder``, a bad ``depth_range``, ``camera_info``
            or ``camera_parent_frame``, options that are not an
            OccupancyFilterOptions / VisualizerOptions / DepthNoiseOptions (a dict included), a
            ``robot_positions`` port that is not of a system in ``builder`` or
            not of ``plant``'s number of positions, or none where ``plant`` is
            not in ``builder`` (with ``robot_query``).
        InvalidParameterError: both ``detections`` and ``detectable_objects``
            or neither, ``depth_image`` without ``X_WC`` (or the other way),
            ``depth_image`` without ``camera_info`` or with ``X_PC`` /
            ``camera_parent_frame`` / ``detectable_objects``, no ``X_PC``
            for the stack's camera, a port of a system not in ``builder``, a
            depth port whose image size disagrees with ``camera_info``, bad
            ``static_geometry`` (or ``static_margin``).
        InvalidTypeError: a ``detections``, ``depth_image`` or ``X_WC`` that
            is not an OutputPort, is vector-valued, or carries another type.
        InvalidGeometryError: ``X_PC`` is not a rigid transform.
        InvalidParameterError: a detectable object whose name is not among ``objects``'
            names, or whose type likelihoods are not one per type of that
            object; any error of the systems' constructors (bad period,
            samples, options, a ``contact_mode`` not in ``CONTACT_MODES``, ...).
        InvalidTypeError: a ``builder``, ``plant`` or ``scene_graph`` of the wrong type.
        TypeError: other arguments of the wrong kind (an options dict instead of its dataclass, ...).
    """
    # 1. Check the arguments that no system constructor sees.
    if not isinstance(builder, DiagramBuilder):
        raise InvalidTypeError(f"builder must be a DiagramBuilder, got {type(builder).__name__}")
    if not isinstance(plant, MultibodyPlant):
        raise InvalidTypeError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
    if not plant.is_finalized():
        raise InvalidParameterError("plant must be finalised (plant.Finalize()) before AddBeliefStack")
    if not isinstance(scene_graph, SceneGraph):
        raise InvalidTypeError(f"scene_graph must be a SceneGraph, got {type(scene_graph).__name__}")
    if not _in_builder(builder, scene_graph):
        raise InvalidParameterError("scene_graph is not a system of builder (add it to the builder first)")
    stack_name = _stack_name(builder, name)
    names = _system_names(stack_name)
    period = check_period("AddBeliefStack", period)
    depth_in_millimetres = check_own_sensors(
        builder,
        detections=detections,
        detectable_objects=detectable_objects,
        depth_image=depth_image,
        X_WC=X_WC,
        camera_info=camera_info,
        X_PC=X_PC,
        camera_parent_frame=camera_parent_frame,
    )
    own_camera = depth_image is None
    if X_PC is not None:
        X_PC = as_rigid_transform(X_PC, "AddBeliefStack X_PC")
    if camera_info is None:
        camera_info = CameraInfo(160, 120, np.pi / 4)
    elif not isinstance(camera_info, CameraInfo):
        raise InvalidParameterError(
            f"camera_info must be a pydrake.systems.sensors.CameraInfo, got {type(camera_info).__name__}"
        )
    near, far = _check_depth_range(depth_range)
    if not isinstance(renderer_name, str) or not renderer_name:
        raise InvalidParameterError(f"renderer_name must be a non-empty string, got {renderer_name!r}")
    if camera_parent_frame is not None and not isinstance(camera_parent_frame, Frame):
        raise InvalidParameterError(
            f"camera_parent_frame must be a plant Frame or None, got {type(camera_parent_frame).__name__}"
        )
    if detectable_objects is None:
        pass  # your detector: no ground truth read
    elif body_poses is None:
        if not _in_builder(builder, plant):
            raise InvalidParameterError(
                "the plant is not a system of builder, so its body_poses output cannot be used: give body_poses "
                "(e.g. the TableTopScene's body_poses_output_port)"
            )
        # pydrake's stubs leave this method's return untyped.
        body_poses = cast(OutputPort, plant.get_body_poses_output_port())
    elif not isinstance(body_poses, OutputPort) or not _in_builder(builder, body_poses.get_system()):
        raise InvalidParameterError(f"body_poses must be an output port of a system in builder, got {body_poses!r}")
    filter_options = check_options(occupancy_filter_options, OccupancyFilterOptions, "occupancy_filter_options")
    if filter_options.max_range is None:
        filter_options = replace(filter_options, max_range=far)
    visualizer_options = check_options(visualizer_options, VisualizerOptions, "visualizer_options")
    if depth_noise is not None and not isinstance(depth_noise, DepthNoiseOptions):
        raise InvalidParameterError(
            f"depth_noise must be a DepthNoiseOptions or None, got {type(depth_noise).__name__} {depth_noise!r}"
        )
    visualizer_options = replace(
        visualizer_options,
        publish_period=period if visualizer_options.publish_period is None else visualizer_options.publish_period,
        prefix=stack_name if visualizer_options.prefix is None else visualizer_options.prefix,
    )
    objects = tuple(objects)
    robot_model_instances = list(robot_model_instances)
    positions_selector = None
    if robot_query is not None:
        if robot_positions is None:
            if not _in_builder(builder, plant):
                raise InvalidParameterError(
                    "robot_query needs the robot's positions: give robot_positions (e.g. the kinematic scene's "
                    "positions source), since the plant is not a system of builder"
                )
            nq, nv = plant.num_positions(), plant.num_velocities()
            # pydrake's stubs type matrices as ndarray[float64, ...] (float64 as the shape), which no array matches.
            positions_selector = MatrixGain(np.hstack([np.eye(nq), np.zeros((nq, nv))]))  # pyright: ignore[reportArgumentType]
        elif not isinstance(robot_positions, OutputPort) or not _in_builder(builder, robot_positions.get_system()):
            raise InvalidParameterError(
                f"robot_positions must be an output port of a system in builder, got {robot_positions!r}"
            )
        elif robot_positions.size() != plant.num_positions():
            raise InvalidParameterError(
                f"robot_positions has size {robot_positions.size()}; the plant has {plant.num_positions()} positions"
            )

    # 2. Construct every system (their constructors check the rest); nothing is added yet.
    camera = None
    if own_camera:
        assert isinstance(X_PC, RigidTransform)  # checked above
        if camera_parent_frame is None:
            parent_id, X_PB = scene_graph.world_frame_id(), X_PC
        else:
            parent_id = plant.GetBodyFrameIdOrThrow(camera_parent_frame.body().index())
            X_PB = camera_parent_frame.GetFixedPoseInBodyFrame().multiply(X_PC)
        camera = RgbdSensor(
            parent_id, X_PB, MakeDepthCamera(camera_info, renderer_name=renderer_name, depth_range=(near, far))
        )
    object_filter = ObjectFilter(objects, period)
    if detectable_objects is not None:
        detectable_objects = tuple(detectable_objects)
        _check_detectable_objects(objects, detectable_objects)
    occupancy_filter = OccupancyGridFilter(
        grid,
        camera_info,
        robot_model_instances,
        period,
        plant=plant,
        options=filter_options,
        robot_query=robot_query,
        static_geometry=static_geometry,
    )
    detector = None
    if detectable_objects is not None:
        detector = SimulatedObjectDetector(
            plant,
            detectable_objects,
            period,
            seed=seed,
            noise=detector_noise,
            min_pixels=min_pixels,
            detection_probability=detection_probability,
            wrong_object_probability=wrong_object_probability,
            clutter_rate=clutter_rate,
            clutter_region=(occupancy_filter.grid.origin, occupancy_filter.grid.upper),
        )
    contact_sensor = ContactSensor(plant, robot_model_instances, mode=contact_mode)
    fusion = BeliefFusion(
        objects, grid, num_samples=num_samples, seed=seed, contact_stuff_density=contact_stuff_density
    )
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatBeliefVisualizer(meshcat, objects, options=visualizer_options)
    noise = None if depth_noise is None else DepthNoise(depth_noise, seed=seed)
    converter = None
    if depth_in_millimetres:
        converter = DepthImageTo32F(camera_info.width(), camera_info.height())
    systems = {
        "camera": camera,
        "detector": detector,
        "object_filter": object_filter,
        "contact_sensor": contact_sensor,
        "occupancy_filter": occupancy_filter,
        "fusion": fusion,
        "visualizer": visualizer,
        "depth_noise": noise,
        "depth_converter": converter,
    }

    # 3. Add and connect (nothing below raises for arguments that passed the checks above).
    if camera is not None and not scene_graph.HasRenderer(renderer_name):
        scene_graph.AddRenderer(renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))
    for attribute, system in systems.items():
        if system is not None:
            builder.AddSystem(system)
            system.set_name(names[attribute])
    # Every input port below is of a system added just above, so none is wired yet.
    query = scene_graph.get_query_output_port()
    if camera is not None:
        builder.Connect(query, camera.query_object_input_port())
        depth_image = camera.depth_image_32F_output_port()
        # The depth image is in the sensor frame, which RgbdSensor puts at its body (X_BS = identity above).
        X_WC = camera.body_pose_in_world_output_port()
    assert depth_image is not None and X_WC is not None  # yours, checked above, or the stack's camera's
    if converter is not None:
        builder.Connect(depth_image, converter.get_depth_image_input_port())
        depth_image = converter.get_depth_image_output_port()

    if detector is not None:
        assert camera is not None  # the simulated detector needs the stack's camera (checked above)
        builder.Connect(camera.label_image_output_port(), detector.get_label_image_input_port())
        assert body_poses is not None  # checked above, with the simulated detector
        builder.Connect(body_poses, detector.get_body_poses_input_port())
        detections = detector.get_detections_output_port()
    assert detections is not None  # yours, checked above, or the simulated detector's
    builder.Connect(detections, object_filter.get_detections_input_port())

    builder.Connect(query, contact_sensor.get_query_object_input_port())

    if noise is None:
        builder.Connect(depth_image, occupancy_filter.get_depth_image_input_port())
    else:
        builder.Connect(depth_image, noise.get_depth_image_input_port())
        builder.Connect(noise.get_depth_image_output_port(), occupancy_filter.get_depth_image_input_port())
    builder.Connect(X_WC, occupancy_filter.get_X_WC_input_port())
    builder.Connect(query, occupancy_filter.get_query_object_input_port())
    if contact_sensor.mode == "link":
        builder.Connect(
            contact_sensor.get_contact_bodies_output_port(), occupancy_filter.get_contact_bodies_input_port()
        )
    else:
        builder.Connect(contact_sensor.get_contacts_output_port(), occupancy_filter.get_contacts_W_input_port())
    if robot_query is not None:
        if positions_selector is not None:
            builder.AddSystem(positions_selector)
            positions_selector.set_name(f"{stack_name}_robot_positions")
            builder.Connect(plant.get_state_output_port(), positions_selector.get_input_port())
            robot_positions = positions_selector.get_output_port()
        assert robot_positions is not None  # checked above
        builder.Connect(robot_positions, occupancy_filter.get_robot_positions_input_port())

    builder.Connect(object_filter.get_object_belief_output_port(), fusion.get_object_belief_input_port())
    builder.Connect(occupancy_filter.get_occupancy_output_port(), fusion.get_occupancy_input_port())

    if visualizer is not None:
        builder.Connect(fusion.get_occupancy_posterior_output_port(), visualizer.get_occupancy_posterior_input_port())
        builder.Connect(fusion.get_object_posterior_output_port(), visualizer.get_object_posterior_input_port())

    return BeliefStack(**systems)
