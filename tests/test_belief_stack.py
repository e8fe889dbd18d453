"""The full diagram: Panda, table, a box, an RgbdSensor and the belief stack, simulated headless."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.sensors import CameraInfo, RgbdSensor
from pydrake.trajectories import PiecewisePolynomial

from drake_belief.errors import InvalidParameterError
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems import (
    AddBeliefStack,
    BeliefFusion,
    BeliefStack,
    ContactSensor,
    DepthNoise,
    DepthNoiseOptions,
    ObjectFilter,
    OccupancyGridFilter,
    RobotCellQuery,
    SimulatedObjectDetector,
)
from drake_belief.systems.messages import OccupancyPosteriorMessage
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, MakeTableTopScene, SceneBox, camera_pose_looking_at
from drake_belief.systems.sensors import DetectableObject
from drake_belief.voxel_grid import VoxelGrid

# Box faces off the 4 cm cell boundaries, so the camera's hits on the box land in the box's cells.
BOX_SIZE = (0.07, 0.07, 0.07)
X_WBox = RigidTransform([0.5, 0.0, 0.035])
TALL = BoxPart((0.07, 0.07, 0.19), np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0.06], [0, 0, 0, 1.0]]))
BOX_SPEC = ObjectSpec(
    name="box",
    types=(ObjectType("small", (BoxPart(BOX_SIZE),)), ObjectType("tall", (TALL,))),
    type_prior=(0.5, 0.5),
    initial_pose=(0.5, 0.0, 0.035, 0.0),
    initial_covariance=np.diag([0.01, 0.01, 0.01, 0.1]),
)
GRID = VoxelGrid((16, 20, 16), 0.04, (0.2, -0.4, 0.0))


def panda_trajectory() -> PiecewisePolynomial:
    moved = PANDA_HOME_POSITIONS.copy()
    moved[0] += 0.4
    return PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.column_stack([PANDA_HOME_POSITIONS, moved]))


def build_diagram(meshcat=None, *, period: float = 0.1, robot_query=None, **stack_arguments):
    """Panda (kinematic, moving its elbow), table, one box, a 160x120 camera and the belief stack."""
    builder = DiagramBuilder()
    trajectory = panda_trajectory()
    scene = MakeTableTopScene(
        builder,
        objects=[SceneBox("box", BOX_SIZE, X_WBox)],
        panda_trajectory=trajectory,
    )
    box_body = scene.plant.GetBodyByName("box")
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        objects=[BOX_SPEC],
        detectable_objects=[DetectableObject("box", box_body.index(), type_likelihoods=(1.0, 1.0))],
        grid=GRID,
        robot_model_instances=scene.robot_model_instances,
        X_PC=camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04)),
        camera_info=CameraInfo(160, 120, np.pi / 4),
        body_poses=scene.body_poses_output_port,
        period=period,
        num_samples=32,
        meshcat=meshcat,
        robot_query=robot_query,
        robot_positions=None if robot_query is None else scene.position_source.get_output_port(),  # pyright: ignore[reportOptionalMemberAccess, reportAttributeAccessIssue]
        **stack_arguments,
    )
    return builder.Build(), scene, stack


def test_with_a_robot_query_the_stack_sweeps_the_cells_of_the_motion(panda_robot_diagram):
    """The Panda's planning model's query: the swept cells are the trajectory's motion cells, not the instants'."""
    robot, instance = panda_robot_diagram
    query = RobotCellQuery(robot, [instance], GRID)
    diagram, _, stack = build_diagram(robot_query=query)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.05)  # the update at 1 s included
    state = stack.occupancy_filter.get_filter_state(
        stack.occupancy_filter.GetMyContextFromRoot(simulator.get_context())
    )
    predicted = query.motion_cells(panda_trajectory()).inside
    assert predicted.sum() > 20
    np.testing.assert_array_equal(state.swept, predicted)


def box_detectable(scene) -> DetectableObject:
    return DetectableObject("box", scene.plant.GetBodyByName("box").index(), type_likelihoods=(1.0, 1.0))


def test_a_simulated_plant_gives_its_positions_to_the_filter(panda_robot_diagram):
    """Without robot_positions the stack selects the positions of the plant's state (a MatrixGain)."""
    robot, instance = panda_robot_diagram
    query = RobotCellQuery(robot, [instance], GRID)
    builder = DiagramBuilder()
    scene = MakeTableTopScene(builder, objects=[SceneBox("box", BOX_SIZE, X_WBox)], time_step=0.001)
    scene.plant.SetDefaultPositions(scene.panda, PANDA_HOME_POSITIONS)
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        objects=[BOX_SPEC],
        detectable_objects=[
            DetectableObject("box", scene.plant.GetBodyByName("box").index(), type_likelihoods=(1.0, 1.0))
        ],
        grid=GRID,
        robot_model_instances=scene.robot_model_instances,
        X_PC=camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04)),
        camera_info=CameraInfo(32, 24, np.pi / 4),
        robot_query=query,
    )
    diagram = builder.Build()
    assert diagram.HasSubsystemNamed("belief_robot_positions")
    context = diagram.CreateDefaultContext()
    dut = stack.occupancy_filter
    dut_context = dut.GetMyMutableContextFromRoot(context)
    dut.CalcForcedUnrestrictedUpdate(dut_context, dut_context.get_mutable_state())
    np.testing.assert_array_equal(dut.get_motion_record(dut_context).configuration, PANDA_HOME_POSITIONS)


def test_bad_robot_positions_are_refused_before_anything_is_added(panda_robot_diagram):
    robot, instance = panda_robot_diagram
    query = RobotCellQuery(robot, [instance], GRID)
    builder = DiagramBuilder()
    scene = MakeTableTopScene(builder, objects=[SceneBox("box", BOX_SIZE, X_WBox)])
    arguments = dict(
        objects=[BOX_SPEC],
        detectable_objects=[
            DetectableObject("box", scene.plant.GetBodyByName("box").index(), type_likelihoods=(1.0, 1.0))
        ],
        grid=GRID,
        robot_model_instances=scene.robot_model_instances,
        X_PC=camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04)),
        body_poses=scene.body_poses_output_port,
        robot_query=query,
    )
    count = len(builder.GetSystems())
    with pytest.raises(ValueError, match="robot_positions"):
        AddBeliefStack(builder, scene.plant, scene.scene_graph, **arguments)  # a kinematic plant: none to select
    with pytest.raises(ValueError, match="robot_positions has size 2"):
        AddBeliefStack(
            builder,
            scene.plant,
            scene.scene_graph,
            **arguments,
            robot_positions=builder.AddSystem(ConstantVectorSource(np.zeros(2))).get_output_port(),
        )
    assert len(builder.GetSystems()) == count + 1  # the test's own source only


@pytest.fixture(scope="module")
def simulated():
    diagram, scene, stack = build_diagram()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    return diagram, scene, stack, simulator.get_context()


def test_stack_has_every_system_and_no_visualizer_when_headless(simulated):
    _, _, stack, _ = simulated
    assert isinstance(stack, BeliefStack)
    assert stack.visualizer is None
    expected = {
        "camera": RgbdSensor,
        "detector": SimulatedObjectDetector,
        "object_filter": ObjectFilter,
        "contact_sensor": ContactSensor,
        "occupancy_filter": OccupancyGridFilter,
        "fusion": BeliefFusion,
    }
    for name, system_type in expected.items():
        assert isinstance(getattr(stack, name), system_type), name
    assert stack.depth_noise is None  # exact depth unless asked for


def test_depth_noise_sits_between_the_camera_and_the_occupancy_filter():
    diagram, _, stack = build_diagram(
        depth_noise=DepthNoiseOptions(dropout=0.3), detection_probability=0.5, clutter_rate=1.0
    )
    assert isinstance(stack.depth_noise, DepthNoise) and stack.depth_noise.get_name() == "belief_depth_noise"
    assert stack.detector.detection_probability == 0.5 and stack.detector.clutter_rate == 1.0
    context = diagram.CreateDefaultContext()
    filter_depth = stack.occupancy_filter.get_depth_image_input_port().Eval(
        stack.occupancy_filter.GetMyContextFromRoot(context)
    )
    rendered = stack.camera.depth_image_32F_output_port().Eval(stack.camera.GetMyContextFromRoot(context))
    noisy = np.array(filter_depth.data).reshape(-1)
    exact = np.array(rendered.data).reshape(-1)
    assert np.isnan(noisy).mean() == pytest.approx(0.3, abs=0.05) and not np.isnan(exact).any()
    seen = np.isfinite(noisy) & np.isfinite(exact)
    assert 0 < np.abs(noisy[seen] - exact[seen]).max() < 0.05  # millimetres of noise at about 1 m
    with pytest.raises(InvalidParameterError, match="depth_noise must be a DepthNoiseOptions or None, got dict"):
        build_diagram(depth_noise={"dropout": 0.1})


def test_contact_mode_link_wires_the_contact_bodies_to_the_filter():
    diagram, _, stack = build_diagram(contact_mode="link")
    assert stack.contact_sensor.mode == "link"
    context = diagram.CreateDefaultContext()
    mine = stack.occupancy_filter.GetMyContextFromRoot(context)
    assert stack.occupancy_filter.get_contact_bodies_input_port().HasValue(mine)
    assert not stack.occupancy_filter.get_contacts_W_input_port().HasValue(mine)
    diagram, _, stack = build_diagram()  # point, the default: the contact points
    mine = stack.occupancy_filter.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert stack.contact_sensor.mode == "point"
    assert stack.occupancy_filter.get_contacts_W_input_port().HasValue(mine)
    assert not stack.occupancy_filter.get_contact_bodies_input_port().HasValue(mine)
    with pytest.raises(InvalidParameterError, match="ContactSensor mode must be one of"):
        build_diagram(contact_mode="torque")


def test_the_contact_stuff_density_reaches_the_fusion():
    resolution = GRID.resolution
    _, _, stack = build_diagram(contact_mode="link", contact_stuff_density=2.0)
    assert stack.fusion.contact_stuff_prior == pytest.approx(-np.expm1(-2.0 * resolution**3), rel=1e-12)
    _, _, stack = build_diagram(contact_mode="link", contact_stuff_density=None)
    assert stack.fusion.contact_stuff_prior is None
    with pytest.raises(InvalidParameterError, match="contact_stuff_density"):
        build_diagram(contact_stuff_density=-1.0)


def test_one_second_updates_both_filters_and_fuses(simulated):
    _, _, stack, context = simulated
    belief = stack.object_filter.get_object_belief_output_port().Eval(stack.object_filter.GetMyContextFromRoot(context))
    assert belief.num_detections[0] >= 5  # the camera sees the box at (almost) every 0.1 s step
    np.testing.assert_allclose(belief.means[0][0][:3], [0.5, 0.0, 0.035], atol=0.01)

    occupancy = stack.occupancy_filter.get_occupancy_output_port().Eval(
        stack.occupancy_filter.GetMyContextFromRoot(context)
    )
    observed = np.asarray(occupancy.occupancy.observed)
    assert observed.sum() > 100
    assert occupancy.robot_cells.any()  # the Panda's links are in the grid
    assert np.asarray(occupancy.occupancy.swept).any()

    fusion_context = stack.fusion.GetMyContextFromRoot(context)
    posterior = stack.fusion.get_occupancy_posterior_output_port().Eval(fusion_context)
    assert isinstance(posterior, OccupancyPosteriorMessage) and posterior.consistent
    box_cell = GRID.point_to_index([0.5, 0.0, 0.035])[0]
    assert posterior.occupied[tuple(box_cell)] > 0.9
    objects = stack.fusion.get_object_posterior_output_port().Eval(fusion_context)
    assert objects.names == ("box",)
    probabilities = objects.type_probabilities[0]
    assert probabilities.shape == (2,) and abs(probabilities.sum() - 1.0) < 1e-9
    # The camera looks down on the box and sees free space where a tall box's top would be.
    assert probabilities[0] > 0.9


@pytest.mark.parametrize(
    "detectable, match",
    [
        (
            DetectableObject("crate", 0, type_likelihoods=(1.0, 1.0)),
            r"named 'crate', which is not among the objects \['box'\]",
        ),
        (
            DetectableObject("box", 0, type_likelihoods=(1.0,)),
            r"'box'.* 1 type likelihoods.* 2 types \['small', 'tall'\]",
        ),
    ],
)
def test_detectable_objects_must_match_the_objects(detectable, match):
    builder = DiagramBuilder()
    scene = MakeTableTopScene(builder, objects=[SceneBox("box", BOX_SIZE, X_WBox)])
    with pytest.raises(ValueError, match=match):
        AddBeliefStack(
            builder,
            scene.plant,
            scene.scene_graph,
            objects=[BOX_SPEC],
            detectable_objects=[detectable],
            grid=GRID,
            robot_model_instances=scene.robot_model_instances,
            X_PC=RigidTransform(),
            body_poses=scene.body_poses_output_port,
        )
    assert builder.GetSystems()[-1].get_name() != "belief_camera"  # nothing was added
