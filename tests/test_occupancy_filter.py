"""OccupancyGridFilter on its own: fixed depth images, point clouds, query objects and contacts."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.perception import PointCloud
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from drake_belief import OccupancyGrid, VoxelGrid
from drake_belief.errors import DrakeBeliefError, InvalidParameterError, InvalidSensorDataError, MissingPortError
from drake_belief.systems import OccupancyFilterOptions, OccupancyGridFilter, cells_inside
from drake_belief.systems.messages import OccupancyMessage
from drake_belief.systems.robot_geometry import points_within_distance, robot_geometry_ids
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS

PANDA_GRID = VoxelGrid((50, 50, 50), 0.02, (-0.5, -0.5, 0.0))


def empty_plant():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    plant.Finalize()
    return plant


def point_cloud(points_W):
    points = np.asarray(points_W, dtype=np.float32).reshape(-1, 3)
    cloud = PointCloud(points.shape[0])
    cloud.mutable_xyzs()[:] = points.T
    return cloud


def step(dut, context):
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    return dut.get_output_port(0).Eval(context)


def test_ports():
    camera = CameraInfo(8, 6, np.pi / 3)
    dut = OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), camera, [], 0.1, plant=empty_plant())
    names = [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())]
    assert names == ["depth_image", "X_WC", "point_cloud_W", "query_object", "contacts_W", "contact_bodies"]
    assert dut.get_output_port(0).get_name() == "occupancy"
    no_camera = OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [], 0.1, plant=empty_plant())
    assert not no_camera.HasInputPort("depth_image")


def test_nothing_connected_is_fine():
    grid = VoxelGrid((4, 4, 4), 0.1)
    dut = OccupancyGridFilter(
        grid, CameraInfo(8, 6, 1.0), [], 0.1, plant=empty_plant(), options=OccupancyFilterOptions(prior=0.3)
    )
    simulator = Simulator(dut)
    simulator.AdvanceTo(0.25)
    message = dut.get_output_port(0).Eval(simulator.get_context())
    assert isinstance(message, OccupancyMessage)
    assert not message.occupancy.observed.any() and not message.robot_cells.any()
    assert message.occupancy.prior == 0.3


def test_point_cloud_only():
    grid = VoxelGrid((10, 1, 1), 0.1)
    dut = OccupancyGridFilter(
        grid,
        None,
        [],
        0.1,
        plant=empty_plant(),
        options=OccupancyFilterOptions(point_cloud_origin_W=(0.05, 0.05, 0.05)),
    )
    context = dut.CreateDefaultContext()
    dut.get_input_port(0 + 1).FixValue(context, point_cloud([[0.75, 0.05, 0.05]]))  # point_cloud_W
    probabilities = step(dut, context).occupancy.probabilities()[:, 0, 0]
    assert probabilities[7] > 0.5  # hit
    assert np.all(probabilities[:7] < 0.5)  # free along the ray
    np.testing.assert_allclose(probabilities[8:], 0.5)  # unknown beyond


def test_depth_image_with_camera_pose():
    camera = CameraInfo(16, 12, np.pi / 3)
    grid = VoxelGrid((20, 20, 20), 0.1, (-1.0, -1.0, 0.0))
    dut = OccupancyGridFilter(grid, camera, [], 0.1, plant=empty_plant())
    context = dut.CreateDefaultContext()
    image = ImageDepth32F(16, 12)
    image.mutable_data[:] = 1.5  # a wall 1.5 m in front of the camera
    X_WC = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, 1.95])  # looking straight down
    dut.GetInputPort("depth_image").FixValue(context, image)
    dut.GetInputPort("X_WC").FixValue(context, X_WC)
    occupancy = step(dut, context).occupancy
    probabilities = occupancy.probabilities()
    assert probabilities[10, 10, 4] > 0.5  # z = 0.45: the wall
    assert probabilities[10, 10, 10] < 0.5  # between the camera and the wall
    assert probabilities[10, 10, 1] == pytest.approx(0.5)  # behind the wall


def test_robot_points_are_not_evidence_and_its_cells_are_swept(panda):
    plant, instance = panda.plant, panda.instance
    query_object = panda.query_at(PANDA_HOME_POSITIONS)
    ids = robot_geometry_ids(plant, [instance])
    robot = cells_inside(query_object, PANDA_GRID, ids)
    assert robot.sum() > 100
    # Points at robot cell centres (the camera sees the robot) and one far point.
    robot_points = PANDA_GRID.cell_center(np.argwhere(robot)[::7])
    far_point = np.array([[0.45, 0.45, 0.05]])
    dut = OccupancyGridFilter(
        PANDA_GRID,
        None,
        [instance],
        0.1,
        plant=plant,
        options=OccupancyFilterOptions(point_cloud_origin_W=(0.4, 0.4, 0.9)),
    )
    context = dut.CreateDefaultContext()
    dut.GetInputPort("point_cloud_W").FixValue(context, point_cloud(np.vstack([robot_points, far_point])))
    dut.GetInputPort("query_object").FixValue(context, query_object)
    message = step(dut, context)
    np.testing.assert_array_equal(message.robot_cells, robot)
    np.testing.assert_array_equal(message.occupancy.swept, robot)
    probabilities = message.occupancy.probabilities()
    far_cell = tuple(PANDA_GRID.point_to_index(far_point)[0])
    assert probabilities[far_cell] > 0.5
    # No robot point was integrated as a hit.
    assert np.all(probabilities[robot] <= 0.5)
    # The swept cells are kept when the robot moves on.
    dut.GetInputPort("point_cloud_W").FixValue(context, point_cloud(np.zeros((0, 3))))
    dut.GetInputPort("query_object").FixValue(context, panda.query_at(PANDA_HOME_POSITIONS + 0.3))
    message = step(dut, context)
    assert np.all(message.occupancy.swept[robot])
    assert np.all(message.occupancy.swept[message.robot_cells])


def test_depth_pixels_on_the_robot_are_dropped(panda):
    plant, instance = panda.plant, panda.instance
    query_object = panda.query_at(PANDA_HOME_POSITIONS)
    camera = CameraInfo(32, 24, np.pi / 2)
    X_WC = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, 1.2])
    # Depth to the robot's cells straight below the camera: every pixel's point lies within the robot.
    dut = OccupancyGridFilter(
        PANDA_GRID, camera, [instance], 0.1, plant=plant, options=OccupancyFilterOptions(robot_margin=0.02)
    )
    context = dut.CreateDefaultContext()
    image = ImageDepth32F(32, 24)
    image.mutable_data[:] = 1.2 - 0.333  # the plane z = 0.333, through the robot's shoulder
    dut.GetInputPort("depth_image").FixValue(context, image)
    dut.GetInputPort("X_WC").FixValue(context, X_WC)
    dut.GetInputPort("query_object").FixValue(context, query_object)
    with_robot = step(dut, context).occupancy.probabilities()
    without = OccupancyGridFilter(PANDA_GRID, camera, [], 0.1, plant=plant)
    context_without = without.CreateDefaultContext()
    without.GetInputPort("depth_image").FixValue(context_without, image)
    without.GetInputPort("X_WC").FixValue(context_without, X_WC)
    plain = step(without, context_without).occupancy.probabilities()
    hits_plain = plain > 0.5
    hits_with_robot = with_robot > 0.5
    assert 0 < hits_with_robot.sum() < hits_plain.sum()
    assert not np.any(hits_with_robot & ~hits_plain)
    # Every hit that was dropped is a cell of the plane near the robot's geometry.
    dropped = PANDA_GRID.cell_center(np.argwhere(hits_plain & ~hits_with_robot))
    ids = robot_geometry_ids(plant, [instance])
    assert np.all(points_within_distance(query_object, ids, dropped, 0.02 + np.sqrt(3) * 0.02))
    kept = PANDA_GRID.cell_center(np.argwhere(hits_with_robot))
    assert not np.any(points_within_distance(query_object, ids, kept, -0.02))


def test_contacts_give_occupied_evidence_and_stop_sweeping(panda):
    plant, instance = panda.plant, panda.instance
    query_object = panda.query_at(PANDA_HOME_POSITIONS)
    dut = OccupancyGridFilter(
        PANDA_GRID, None, [instance], 0.1, plant=plant, options=OccupancyFilterOptions(contact_radius=0.03)
    )
    context = dut.CreateDefaultContext()
    dut.GetInputPort("query_object").FixValue(context, query_object)
    contact = np.array([[0.3, 0.1, 0.2]])
    dut.GetInputPort("contacts_W").FixValue(context, contact)
    message = step(dut, context)
    assert message.robot_cells.any()
    assert not message.occupancy.swept.any()  # contact at this step: nothing swept
    probabilities = message.occupancy.probabilities()
    cell = tuple(PANDA_GRID.point_to_index(contact)[0])
    assert probabilities[cell] > 0.5 and message.occupancy.observed[cell]
    assert probabilities[0, 0, 0] == pytest.approx(0.5)


def test_initial_occupancy_grid_is_the_initial_state():
    grid = VoxelGrid((3, 3, 3), 0.1)
    initial = OccupancyGrid(grid, prior=0.2)
    probabilities = np.full(grid.shape, 0.2)
    probabilities[1, 1, 1] = 0.9
    initial.set_probabilities(probabilities)
    dut = OccupancyGridFilter(initial, None, [], 0.1, plant=empty_plant())
    message = dut.get_output_port(0).Eval(dut.CreateDefaultContext())
    assert message.occupancy.probabilities()[1, 1, 1] == pytest.approx(0.9)
    assert message.occupancy.prior == 0.2
    with pytest.raises(ValueError, match="not both"):
        OccupancyGridFilter(initial, None, [], 0.1, plant=empty_plant(), options=OccupancyFilterOptions(prior=0.3))


def test_bad_inputs_are_named_at_the_port():
    camera = CameraInfo(8, 6, 1.0)
    grid = VoxelGrid((4, 4, 4), 0.1)
    dut = OccupancyGridFilter(grid, camera, [], 0.1, plant=empty_plant())
    context = dut.CreateDefaultContext()
    dut.GetInputPort("depth_image").FixValue(context, ImageDepth32F(9, 6))
    dut.GetInputPort("X_WC").FixValue(context, RigidTransform())
    with pytest.raises(InvalidSensorDataError, match=r"'depth_image' is 9x6 pixels.*8x6"):
        step(dut, context)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("depth_image").FixValue(context, ImageDepth32F(8, 6))
    X_bad = RigidTransform()
    X_bad.set_translation([np.nan, 0.0, 0.0])
    dut.GetInputPort("X_WC").FixValue(context, X_bad)
    with pytest.raises(InvalidSensorDataError, match="'X_WC' is not finite"):
        step(dut, context)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("contacts_W").FixValue(context, np.zeros((2, 2)))
    with pytest.raises(InvalidSensorDataError, match="'contacts_W'"):
        step(dut, context)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("point_cloud_W").FixValue(context, point_cloud([[0.1, 0.1, 0.1]]))
    with pytest.raises(InvalidSensorDataError, match="'point_cloud_W' needs a sensor origin"):
        step(dut, context)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("contacts_W").FixValue(context, np.array([["a", "b", "c"]], dtype=object))
    with pytest.raises(InvalidSensorDataError, match="OccupancyGridFilter input 'contacts_W' .* numbers"):
        step(dut, context)


def test_a_failed_update_changes_nothing(panda):
    """A good update adds evidence; an update that fails late (in the integration) leaves the state as it was."""
    camera = CameraInfo(32, 24, np.pi / 2)
    dut = OccupancyGridFilter(
        PANDA_GRID,
        camera,
        [panda.instance],
        0.1,
        plant=panda.plant,
        options=OccupancyFilterOptions(contact_radius=0.03),
    )
    context = dut.CreateDefaultContext()
    image = ImageDepth32F(32, 24)
    image.mutable_data[:] = 1.2 - 0.333
    dut.GetInputPort("depth_image").FixValue(context, image)
    dut.GetInputPort("X_WC").FixValue(context, RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, 1.2]))
    dut.GetInputPort("query_object").FixValue(context, panda.query_at(PANDA_HOME_POSITIONS))
    step(dut, context)
    before = dut.get_filter_state(context)
    arrays_before = [
        np.array(a, copy=True) for a in (before.log_odds, before.observed, before.swept, before.robot_cells)
    ]
    assert arrays_before[1].any() and arrays_before[2].any()
    # The robot moved, a contact was sensed, and one pixel is negative: the integration rejects the image.
    dut.GetInputPort("query_object").FixValue(context, panda.query_at(PANDA_HOME_POSITIONS + 0.2))
    dut.GetInputPort("contacts_W").FixValue(context, np.array([[0.3, 0.1, 0.2]]))
    bad = ImageDepth32F(32, 24)
    bad.mutable_data[:] = 1.2 - 0.333
    bad.mutable_data[3, 4] = -1.0
    dut.GetInputPort("depth_image").FixValue(context, bad)
    with pytest.raises(InvalidSensorDataError, match="OccupancyGridFilter input 'depth_image'") as info:
        step(dut, context)
    assert isinstance(info.value.__cause__, InvalidSensorDataError)
    after = dut.get_filter_state(context)
    for array_before, array_after in zip(
        arrays_before, (after.log_odds, after.observed, after.swept, after.robot_cells)
    ):
        np.testing.assert_array_equal(array_after, array_before)


def test_a_contact_un_sweeps_the_cells_it_touches(panda):
    """Step 1 sweeps the robot's cells; step 2 senses a contact inside them: those cells are swept no more."""
    dut = OccupancyGridFilter(
        PANDA_GRID, None, [panda.instance], 0.1, plant=panda.plant, options=OccupancyFilterOptions(contact_radius=0.05)
    )
    context = dut.CreateDefaultContext()
    dut.GetInputPort("query_object").FixValue(context, panda.query_at(PANDA_HOME_POSITIONS))
    swept = step(dut, context).occupancy.swept.copy()
    assert swept.sum() > 100
    contact = PANDA_GRID.cell_center(np.argwhere(swept)[len(np.argwhere(swept)) // 2][None])
    dut.GetInputPort("contacts_W").FixValue(context, contact)
    message = step(dut, context)
    touched = np.linalg.norm(PANDA_GRID.cell_centers() - contact[0], axis=-1) <= 0.05 + 1e-9
    assert np.any(swept & touched) and np.any(swept & ~touched)
    np.testing.assert_array_equal(message.occupancy.swept, swept & ~touched)
    probabilities = message.occupancy.probabilities()
    assert np.all(probabilities[touched] > 0.5)


def test_the_robot_seeing_itself_adds_no_occupied_cells_near_it(panda):
    """Points on the arm's surface: dropped within robot_margin, so no occupied cell lies near the robot."""
    ids = robot_geometry_ids(panda.plant, [panda.instance])
    query_object = panda.query_at(PANDA_HOME_POSITIONS)
    rng = np.random.default_rng(4)
    surface = []
    for result in query_object.ComputeSignedDistanceToPoint(np.array([0.3, 0.0, 0.6])):
        if result.id_G in set(ids):
            surface.append(query_object.GetPoseInWorld(result.id_G).multiply(result.p_GN))
    surface = np.array(surface)
    points = np.repeat(surface, 20, axis=0) + rng.normal(0.0, 0.003, size=(20 * len(surface), 3))
    far = np.array([[0.41, 0.41, 0.05], [-0.41, 0.41, 0.05]])  # off the cell boundaries
    origin = (0.3, 0.0, 0.95)
    cloud = point_cloud(np.vstack([points, far]))
    margin = 0.02

    def occupied_after(query, robot_margin):
        instances = [panda.instance] if query is not None else []  # a filter with no robot needs no query object
        dut = OccupancyGridFilter(
            PANDA_GRID,
            None,
            instances,
            0.1,
            plant=panda.plant,
            options=OccupancyFilterOptions(robot_margin=robot_margin, point_cloud_origin_W=origin),
        )
        context = dut.CreateDefaultContext()
        dut.GetInputPort("point_cloud_W").FixValue(context, cloud)
        if query is not None:
            dut.GetInputPort("query_object").FixValue(context, query)
        return step(dut, context).occupancy.probabilities() > 0.5

    def near_robot(occupied):
        return points_within_distance(query_object, ids, PANDA_GRID.cell_center(np.argwhere(occupied)), margin)

    dropping = occupied_after(query_object, margin)
    assert np.all(dropping[tuple(PANDA_GRID.point_to_index(far).T)])
    assert not np.any(near_robot(dropping))
    for not_dropping in (occupied_after(None, margin), occupied_after(query_object, 1e-6)):
        assert np.count_nonzero(near_robot(not_dropping)) > 10


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_range": -1.0}, "OccupancyFilterOptions.max_range"),
        ({"max_range": float("inf")}, "OccupancyFilterOptions.max_range"),
        ({"robot_margin": -0.1}, "OccupancyFilterOptions.robot_margin"),
        ({"contact_radius": 0.0}, "OccupancyFilterOptions.contact_radius"),
        ({"no_return_is_free": "yes"}, "OccupancyFilterOptions.no_return_is_free"),
        ({"point_cloud_origin_W": (0.0, 1.0)}, "OccupancyFilterOptions.point_cloud_origin_W"),
        ({"point_cloud_origin_W": (0.0, 1.0, float("nan"))}, "OccupancyFilterOptions.point_cloud_origin_W"),
        ({"prior": 1.0}, "OccupancyFilterOptions.prior"),
        ({"swept_occupancy": 0.0}, "OccupancyFilterOptions.swept_occupancy"),
        ({"sensor_model": {"prob_hit": 0.7}}, "OccupancyFilterOptions.sensor_model"),
    ],
)
def test_bad_options_are_rejected_when_made(kwargs, match):
    with pytest.raises(DrakeBeliefError, match=match) as raised:
        OccupancyFilterOptions(**kwargs)
    assert isinstance(raised.value, ValueError)


@pytest.mark.parametrize("period", [True, 0.0])
def test_bad_period_is_rejected_at_construction(period):
    with pytest.raises(ValueError, match="period"):
        OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [], period, plant=empty_plant())


def test_options_must_be_an_options_object():
    with pytest.raises(InvalidParameterError, match="OccupancyFilterOptions"):
        OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [], 0.1, plant=empty_plant(), options={"prior": 0.3})
    with pytest.raises(TypeError, match="prior"):
        OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [], 0.1, plant=empty_plant(), prior=0.3)
    dut = OccupancyGridFilter(
        VoxelGrid((4, 4, 4), 0.1), None, [], 0.1, plant=empty_plant(), options=OccupancyFilterOptions(prior=0.3)
    )
    assert dut.options == OccupancyFilterOptions(prior=0.3)
    message = dut.get_occupancy_output_port().Eval(dut.CreateDefaultContext())
    assert message.occupancy.prior == 0.3


def test_a_filter_without_a_camera_has_no_depth_port_and_says_so():
    dut = OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [], 0.1, plant=empty_plant())
    with pytest.raises(MissingPortError, match="no depth_image port") as raised:
        dut.get_depth_image_input_port()
    assert isinstance(raised.value, RuntimeError)


def test_set_occupancy_on_another_grid_is_refused():
    dut = OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [], 0.1, plant=empty_plant())
    context = dut.CreateDefaultContext()
    with pytest.raises(InvalidParameterError, match="occupancy has grid"):
        dut.set_occupancy(context, OccupancyGrid(VoxelGrid((4, 4, 5), 0.1)))
    assert not dut.get_filter_state(context).observed.any()


def test_unknown_robot_model_instance_is_named_at_the_constructor(panda):
    plant = panda.plant
    with pytest.raises(ValueError, match="robot model instance 17 does not exist"):
        OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.1), None, [ModelInstanceIndex(17)], 0.1, plant=plant)


def test_the_output_shares_the_state_and_later_updates_leave_it_alone(panda):
    dut = OccupancyGridFilter(
        PANDA_GRID,
        None,
        [panda.instance],
        0.1,
        plant=panda.plant,
        options=OccupancyFilterOptions(point_cloud_origin_W=(0.4, 0.4, 0.9)),
    )
    context = dut.CreateDefaultContext()
    dut.GetInputPort("point_cloud_W").FixValue(context, point_cloud([[0.41, 0.41, 0.05]]))
    dut.GetInputPort("query_object").FixValue(context, panda.query_at(PANDA_HOME_POSITIONS))
    message = step(dut, context)
    state = dut.get_filter_state(context)
    assert np.shares_memory(message.occupancy.log_odds, state.log_odds)  # no copy for the output
    assert not message.robot_cells.flags.writeable
    kept = [
        np.array(a, copy=True)
        for a in (message.occupancy.log_odds, message.occupancy.observed, message.occupancy.swept, message.robot_cells)
    ]
    # Another update with new evidence, a moved robot and a contact: the old message is as it was.
    dut.GetInputPort("point_cloud_W").FixValue(context, point_cloud([[-0.41, 0.41, 0.05]]))
    dut.GetInputPort("query_object").FixValue(context, panda.query_at(PANDA_HOME_POSITIONS + 0.3))
    dut.GetInputPort("contacts_W").FixValue(context, np.array([[0.3, 0.1, 0.2]]))
    new_message = step(dut, context)
    assert not np.array_equal(new_message.occupancy.log_odds, kept[0])
    for array_kept, array_now in zip(
        kept, (message.occupancy.log_odds, message.occupancy.observed, message.occupancy.swept, message.robot_cells)
    ):
        np.testing.assert_array_equal(array_now, array_kept)
