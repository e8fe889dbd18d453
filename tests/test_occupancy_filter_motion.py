"""OccupancyGridFilter's robot evidence from the motion (a robot query), on a small generated two-link arm.

The reference is the query itself: the cells wholly inside the robot along a
motion linear in joint space between the filter's records are
``RobotCellQuery.motion_cells(...).inside`` of those records, and for a
piecewise-linear trajectory with a knot at every record, of the trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import VoxelGrid
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError, InvalidTypeError, MissingPortError
from drake_belief.systems import OccupancyFilterOptions, OccupancyGridFilter, RobotCellQuery, align_knots
from drake_belief.systems.scenes.table_top import ConnectKinematicPositions

# A two-link arm of primitive shapes: a box base, a cylinder upper arm turning about z, a forearm (a box and a
# sphere) turning about y at the upper arm's end.
ARM_SDF = """<?xml version="1.0"?>
<sdf version="1.7">
  <model name="arm">
    <link name="base">
      <collision name="base"><geometry><box><size>0.06 0.06 0.04</size></box></geometry></collision>
    </link>
    <link name="upper">
      <pose>0 0 0.06 0 0 0</pose>
      <collision name="upper">
        <pose>0.1 0 0 0 1.5707963267948966 0</pose>
        <geometry><cylinder><radius>0.03</radius><length>0.2</length></cylinder></geometry>
      </collision>
    </link>
    <link name="fore">
      <pose>0.2 0 0.06 0 0 0</pose>
      <collision name="bar">
        <pose>0.06 0 0 0 0 0</pose>
        <geometry><box><size>0.12 0.05 0.05</size></box></geometry>
      </collision>
      <collision name="ball">
        <pose>0.14 0 0 0 0 0</pose>
        <geometry><sphere><radius>0.05</radius></sphere></geometry>
      </collision>
    </link>
    <joint name="weld" type="fixed"><parent>world</parent><child>base</child></joint>
    <joint name="shoulder" type="revolute">
      <parent>base</parent><child>upper</child>
      <axis><xyz>0 0 1</xyz><limit><lower>-3</lower><upper>3</upper></limit></axis>
    </joint>
    <joint name="elbow" type="revolute">
      <parent>upper</parent><child>fore</child>
      <axis><xyz>0 1 0</xyz><limit><lower>-2</lower><upper>2</upper></limit></axis>
    </joint>
  </model>
</sdf>
"""
GRID = VoxelGrid((40, 40, 10), 0.02, (-0.4, -0.4, 0.0))
PERIOD = 0.1


def add_arm(plant: MultibodyPlant):
    (instance,) = Parser(plant).AddModelsFromString(ARM_SDF, "sdf")
    return instance


@pytest.fixture(scope="module")
def arm_query() -> RobotCellQuery:
    """The arm's RobotCellQuery on its own RobotDiagram (what a planner takes)."""
    builder = RobotDiagramBuilder(0.0)
    instance = add_arm(builder.plant())
    builder.plant().Finalize()
    return RobotCellQuery(builder.Build(), [instance], GRID)


def simulate(query, trajectory, *, robot_query=True, options=None, contacts_at=(), until=None):
    """A kinematic scene of the arm following ``trajectory``, with the filter; the swept mask after ``until``.

    ``contacts_at``: the update indices at which a contact (outside the grid) is reported.
    """
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    instance = add_arm(plant)
    plant.Finalize()
    source = builder.AddSystem(TrajectorySource(trajectory))
    ConnectKinematicPositions(builder, plant, scene_graph, source.get_output_port())
    dut = builder.AddSystem(
        OccupancyGridFilter(
            GRID, None, [instance], PERIOD, plant=plant, options=options, robot_query=query if robot_query else None
        )
    )
    builder.Connect(scene_graph.get_query_output_port(), dut.get_query_object_input_port())
    if robot_query:
        builder.Connect(source.get_output_port(), dut.get_robot_positions_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = dut.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    end = trajectory.end_time() if until is None else until
    for k in range(round(end / PERIOD) + 1):
        contact = np.array([[5.0, 5.0, 5.0]]) if k in contacts_at else np.zeros((0, 3))
        dut.get_contacts_W_input_port().FixValue(context, contact)
        simulator.AdvanceTo(k * PERIOD + 0.5 * PERIOD)  # the update at k * PERIOD reads this contact
    return np.asarray(dut.get_filter_state(context).swept), dut, context


def sweep_trajectory() -> PiecewisePolynomial:
    """A fast swing and a bend, piecewise linear with a knot at every update of the filter."""
    knots = np.array([[-0.6, 0.0], [0.9, 0.0], [0.9, 0.5], [0.2, -0.4]]).T
    return align_knots(PiecewisePolynomial.FirstOrderHold([0.0, 0.2, 0.4, 0.6], knots), PERIOD)


def test_the_recorded_cells_are_the_motions_cells(arm_query):
    trajectory = sweep_trajectory()
    swept, _, _ = simulate(arm_query, trajectory)
    predicted = arm_query.motion_cells(trajectory).inside
    assert predicted.sum() > 100
    np.testing.assert_array_equal(swept, predicted)


def test_the_update_instants_alone_miss_what_the_motion_fills(arm_query):
    trajectory = sweep_trajectory()
    motion, _, _ = simulate(arm_query, trajectory)
    instants, _, _ = simulate(arm_query, trajectory, robot_query=False)
    assert not np.any(instants & ~motion)  # the instants' cells are the motion's at its samples
    assert motion.sum() > 1.5 * instants.sum(), (motion.sum(), instants.sum())


def test_a_motion_is_the_union_of_its_pieces(arm_query):
    trajectory = sweep_trajectory()
    times = trajectory.get_segment_times()
    union = np.zeros(GRID.shape, dtype=bool)
    for a, b in zip(times[:-1], times[1:]):
        union |= arm_query.motion_cells(np.column_stack([trajectory.value(a), trajectory.value(b)]).T).inside
    np.testing.assert_array_equal(union, arm_query.motion_cells(trajectory).inside)


def interval_cells(query, trajectory, k: int) -> np.ndarray:
    """The inside cells of the interval ending at update k (the instant itself for k = 0)."""
    q = [trajectory.value(j * PERIOD).reshape(-1) for j in (k - 1, k) if j >= 0]
    return np.asarray(query.motion_cells(np.array(q)).inside)


@pytest.mark.parametrize("contact", [0, 2, 3, 6])
def test_a_contact_voids_the_intervals_on_both_sides(arm_query, contact):
    trajectory = sweep_trajectory()
    swept, dut, context = simulate(arm_query, trajectory, contacts_at={contact})
    updates = round(trajectory.end_time() / PERIOD) + 1
    expected = np.zeros(GRID.shape, dtype=bool)
    for k in range(updates):
        if k not in (contact, contact + 1):
            expected |= interval_cells(arm_query, trajectory, k)
    np.testing.assert_array_equal(swept, expected)
    assert dut.get_motion_record(context).contact == (contact == updates - 1)
    # What the voided intervals alone fill is not swept.
    voided = interval_cells(arm_query, trajectory, contact) & ~expected
    if contact + 1 < updates:
        voided |= interval_cells(arm_query, trajectory, contact + 1) & ~expected
    assert voided.any() or contact == 0
    assert not np.any(swept & voided)


def test_substeps_follow_a_motion_that_is_not_linear_between_updates(arm_query):
    times = [0.0, 0.3, 0.6]
    knots = np.array([[-0.6, 0.0], [1.2, 0.4], [0.0, -0.5]]).T
    trajectory = PiecewisePolynomial.CubicShapePreserving(times, knots, zero_end_point_derivatives=True)
    substeps = 4
    swept, _, _ = simulate(arm_query, trajectory, options=OccupancyFilterOptions(motion_substeps=substeps))
    records = np.array(
        [trajectory.value(k * (PERIOD / substeps)).reshape(-1) for k in range(round(0.6 / PERIOD) * substeps + 1)]
    )
    np.testing.assert_array_equal(swept, arm_query.motion_cells(records).inside)
    coarse, _, _ = simulate(arm_query, trajectory)
    assert not np.array_equal(swept, coarse)  # the updates alone cut the curve's corners


def test_align_knots_puts_every_knot_on_a_period_and_keeps_the_path():
    trajectory = PiecewisePolynomial.FirstOrderHold([1.0, 1.37, 1.42, 2.0], np.array([[0.0, 1.0, 1.5, 0.5]]))
    aligned = align_knots(trajectory, PERIOD)
    np.testing.assert_allclose(aligned.get_segment_times(), np.arange(10.0, 21.5) * PERIOD)
    # The old knots at 1.0, 1.4, 1.5 and 2.1 s, the new ones on the straight lines between them.
    expected = np.interp(np.arange(10, 22), [10, 14, 15, 21], [0.0, 1.0, 1.5, 0.5])
    values = [aligned.value(t)[0, 0] for t in aligned.get_segment_times()]
    np.testing.assert_allclose(values, expected, atol=1e-12)
    for old, new in zip(trajectory.get_segment_times(), [1.0, 1.4, 1.5, 2.1]):
        np.testing.assert_allclose(trajectory.value(old), aligned.value(new), atol=1e-12)
    with pytest.raises(InvalidParameterError, match="period"):
        align_knots(trajectory, 0.0)
    with pytest.raises(InvalidTypeError, match="PiecewisePolynomial"):
        align_knots("trajectory", PERIOD)  # pyright: ignore[reportArgumentType]


def test_bad_robot_queries_and_positions_are_named(arm_query):
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    instance = add_arm(plant)
    plant.Finalize()
    with pytest.raises(InvalidParameterError, match="grid"):
        OccupancyGridFilter(VoxelGrid((4, 4, 4), 0.02), None, [instance], PERIOD, plant=plant, robot_query=arm_query)
    with pytest.raises(InvalidParameterError, match="robot model instances"):
        OccupancyGridFilter(GRID, None, [], PERIOD, plant=plant, robot_query=arm_query)
    with pytest.raises(InvalidTypeError, match="RobotCellQuery"):
        OccupancyGridFilter(GRID, None, [instance], PERIOD, plant=plant, robot_query="query")  # pyright: ignore[reportArgumentType]
    with pytest.raises(MissingPortError, match="robot_positions"):
        OccupancyGridFilter(GRID, None, [instance], PERIOD, plant=plant).get_robot_positions_input_port()
    for bad in (0, 1.5, True, "2"):
        with pytest.raises(InvalidParameterError, match="motion_substeps"):
            OccupancyFilterOptions(motion_substeps=bad)  # pyright: ignore[reportArgumentType]


def test_unconnected_or_bad_positions_fail_the_update_and_change_nothing(arm_query):
    _, dut, _ = simulate(arm_query, sweep_trajectory(), until=0.0)
    context = dut.CreateDefaultContext()
    dut.get_contacts_W_input_port().FixValue(context, np.zeros((0, 3)))
    swept, record = np.array(dut.get_filter_state(context).swept), dut.get_motion_record(context)
    with pytest.raises(InvalidSensorDataError, match="'robot_positions' is not connected"):
        dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    dut.get_robot_positions_input_port().FixValue(context, np.array([np.nan, 0.0]))
    with pytest.raises(InvalidSensorDataError, match="'robot_positions' is not finite"):
        dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    np.testing.assert_array_equal(dut.get_filter_state(context).swept, swept)
    assert dut.get_motion_record(context) == record
    outside = PiecewisePolynomial.FirstOrderHold([0.0, 0.2], np.array([[0.0, 4.0], [0.0, 0.0]]))
    with pytest.raises(InvalidSensorDataError, match="'robot_positions'.*limits"):
        simulate(arm_query, outside)
