"""Link contacts become contact sets in the occupancy filter, are kept, and reach fusion as fuse's contact_sets.

The scene: a one-body "arm" (a welded box) that overlaps a welded obstacle box. The expected contact set is
computed cell by cell from the box's closed-form signed distance (the slow, obviously correct reference).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import OccupancyGrid, VoxelGrid, fuse
from drake_belief.errors import InvalidParameterError, InvalidProbabilityError, InvalidSensorDataError
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.systems import ContactBodiesMessage, ContactSensor, OccupancyFilterOptions, OccupancyGridFilter
from drake_belief.systems.fusion_system import DEFAULT_CONTACT_STUFF_DENSITY, BeliefFusion, contact_stuff_prior
from drake_belief.systems.link_contacts import add_contact_set, prune_contact_sets
from drake_belief.systems.messages import OccupancyMessage

GRID = VoxelGrid((15, 12, 10), 0.02, (0.0, 0.0, 0.0))
LINK_SIZE = (0.08, 0.05, 0.05)
X_WLINK = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.12, 0.12, 0.1])
OBSTACLE_CENTRE = (0.2, 0.12, 0.1)


class Scene:
    """The plant, the robot's instance and its body, and the query object (the link penetrating the obstacle)."""

    def __init__(self):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self.robot = plant.AddModelInstance("arm")
        inertia = SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(*LINK_SIZE))
        self.link = plant.AddRigidBody("link", self.robot, inertia)
        plant.RegisterCollisionGeometry(self.link, RigidTransform(), Box(*LINK_SIZE), "link", CoulombFriction())
        obstacle_instance = plant.AddModelInstance("obstacle")
        obstacle = plant.AddRigidBody("obstacle", obstacle_instance, inertia)
        plant.RegisterCollisionGeometry(obstacle, RigidTransform(), Box(0.1, 0.1, 0.1), "box", CoulombFriction())
        plant.WeldFrames(plant.world_frame(), obstacle.body_frame(), RigidTransform(OBSTACLE_CENTRE))
        plant.Finalize()
        self.plant = plant
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        # A free body (bodies welded together are not checked for collision), posed in the context.
        plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(context), self.link, X_WLINK)
        self.query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene()


def reference_cells(padding: float) -> np.ndarray:
    """Flat cells whose centre lies within (sqrt(3)/2) res + padding of the link box (closed-form distance)."""
    centres = GRID.cell_centers().reshape(-1, 3)
    X_LW = X_WLINK.inverse().GetAsMatrix4()
    local = centres @ X_LW[:3, :3].T + X_LW[:3, 3]
    q = np.abs(local) - 0.5 * np.asarray(LINK_SIZE)
    distance = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return np.flatnonzero(distance <= np.sqrt(3.0) / 2.0 * GRID.resolution + padding)


def make_filter(scene: Scene, **options) -> OccupancyGridFilter:
    return OccupancyGridFilter(
        GRID, None, [scene.robot], 0.1, plant=scene.plant, options=OccupancyFilterOptions(**options)
    )


def step(dut, context):
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    return dut.get_occupancy_output_port().Eval(context)


def sensed(scene: Scene) -> ContactBodiesMessage:
    sensor = ContactSensor(scene.plant, [scene.robot], mode="link")
    context = sensor.CreateDefaultContext()
    sensor.get_query_object_input_port().FixValue(context, scene.query_object)
    return sensor.get_contact_bodies_output_port().Eval(context)


def connected(dut, scene: Scene, message):
    context = dut.CreateDefaultContext()
    dut.get_query_object_input_port().FixValue(context, scene.query_object)
    dut.get_contact_bodies_input_port().FixValue(context, message)
    return context


def test_a_link_contact_becomes_the_cells_of_its_padded_geometry(scene):
    message = sensed(scene)
    assert message.body_indices == (int(scene.link.index()),) and message.body_names == ("link",)
    for padding in (0.0, 0.01):
        dut = make_filter(scene, link_contact_padding=padding)
        out = step(dut, connected(dut, scene, message))
        assert len(out.contact_sets) == 1
        np.testing.assert_array_equal(out.contact_sets[0], reference_cells(padding))
        assert not out.contact_sets[0].flags.writeable
    # The default padding is half a cell.
    dut = make_filter(scene)
    np.testing.assert_array_equal(step(dut, connected(dut, scene, message)).contact_sets[0], reference_cells(0.01))


def test_swept_cells_are_left_out_camera_free_cells_are_not(scene):
    message = sensed(scene)
    expected = reference_cells(0.0)
    swept = np.zeros(GRID.num_cells, dtype=bool)
    swept[expected[::3]] = True  # some of the set's cells were swept in an earlier contact-free interval
    seen_free = expected[1::3]  # and some seen free by the camera (OctoMap's clamp: 0.12)
    occupancy = OccupancyGrid(GRID)
    probabilities = np.full(GRID.num_cells, 0.5)
    probabilities[seen_free] = 0.12
    observed = np.zeros(GRID.num_cells, dtype=bool)
    observed[seen_free] = True
    occupancy.set_probabilities(probabilities.reshape(GRID.shape), observed.reshape(GRID.shape))
    occupancy.set_swept(swept.reshape(GRID.shape))
    dut = make_filter(scene, link_contact_padding=0.0)
    context = connected(dut, scene, message)
    dut.set_occupancy(context, occupancy)
    out = step(dut, context)
    np.testing.assert_array_equal(out.contact_sets[0], expected[~swept[expected]])
    assert np.isin(seen_free, out.contact_sets[0]).all()
    # A threshold above the camera's free value leaves those out too.
    dut = make_filter(scene, link_contact_padding=0.0, contact_free_threshold=0.2)
    context = connected(dut, scene, message)
    dut.set_occupancy(context, occupancy)
    kept = step(dut, context).contact_sets[0]
    np.testing.assert_array_equal(kept, np.setdiff1d(expected, np.r_[expected[::3], seen_free]))
    # Every cell known free: the set keeps them all (the free evidence is what fusion then finds wrong).
    occupancy.set_swept(np.isin(np.arange(GRID.num_cells), expected).reshape(GRID.shape))
    dut = make_filter(scene, link_contact_padding=0.0)
    context = connected(dut, scene, message)
    dut.set_occupancy(context, occupancy)
    np.testing.assert_array_equal(step(dut, context).contact_sets[0], expected)


def test_the_set_is_kept_across_updates_and_repeats_do_not_pile_up(scene):
    message = sensed(scene)
    dut = make_filter(scene, link_contact_padding=0.0)
    context = connected(dut, scene, message)
    first = step(dut, context).contact_sets
    second = step(dut, context).contact_sets  # the arm held at its contact
    assert len(first) == len(second) == 1
    np.testing.assert_array_equal(first[0], second[0])
    dut.get_contact_bodies_input_port().FixValue(context, ContactBodiesMessage())  # contact over
    later = step(dut, context)
    assert len(later.contact_sets) == 1 and later is not second
    np.testing.assert_array_equal(later.contact_sets[0], first[0])
    assert dut.get_filter_state(context).contact_sets is later.contact_sets
    # A link contact voids the swept evidence of its step (as a contact point does): nothing swept here.
    assert not later.occupancy.swept.any()


def test_add_contact_set_keeps_the_smallest_implying_sets():
    a, b = np.array([1, 2, 3]), np.array([2, 3])
    assert add_contact_set((), np.zeros(0, dtype=np.int64)) == ()
    assert add_contact_set((a,), a.copy()) == (a,)  # identical: nothing new
    assert add_contact_set((b,), a) == (b,)  # a superset of a kept set says nothing more
    kept = add_contact_set((a,), b)  # a subset replaces the sets it implies
    assert len(kept) == 1 and kept[0] is b
    c = np.array([7, 8])
    assert [s.tolist() for s in add_contact_set((a,), c)] == [[1, 2, 3], [7, 8]]


def test_kept_sets_lose_the_cells_found_free_since():
    occupancy = OccupancyGrid(GRID)
    a, b = np.array([1, 2, 3], dtype=np.int64), np.array([3, 4], dtype=np.int64)
    for kept in (a, b):
        kept.setflags(write=False)
    unchanged = prune_contact_sets((a, b), occupancy, 0.01)
    assert len(unchanged) == 2 and unchanged[0] is a and unchanged[1] is b  # nothing known free: the same arrays
    swept = np.zeros(GRID.num_cells, dtype=bool)
    swept[[1, 4]] = True  # swept after the contact: could not have held what was touched
    occupancy.mark_swept(swept.reshape(GRID.shape))
    # a -> [2, 3], b -> [3]; [3] implies [2, 3], so one set is kept.
    assert [s.tolist() for s in prune_contact_sets((a, b), occupancy, 0.01)] == [[3]]
    swept[[2, 3]] = True
    occupancy.mark_swept(swept.reshape(GRID.shape))
    # Every cell of each set known free now: each keeps its cells (the evidence disagrees; fusion weighs it).
    assert [s.tolist() for s in prune_contact_sets((a, b), occupancy, 0.01)] == [[1, 2, 3], [3, 4]]
    # A set pruned to a subset of another replaces it (no kept set contains another).
    c = np.array([3, 5], dtype=np.int64)
    c.setflags(write=False)
    occupancy = OccupancyGrid(GRID)
    swept[:] = False
    swept[5] = True
    occupancy.mark_swept(swept.reshape(GRID.shape))
    assert [s.tolist() for s in prune_contact_sets((a, c), occupancy, 0.01)] == [[3]]


def test_bad_contact_bodies_are_named_and_leave_the_state_unchanged(scene):
    dut = make_filter(scene)
    context = connected(dut, scene, sensed(scene))
    before = step(dut, context)
    state = dut.get_filter_state(context)
    bad = [
        (("not", "a message"), "must be a ContactBodiesMessage"),
        (ContactBodiesMessage((9999,), ("ghost",)), r"bodies \[9999\] are not the robot's"),
        (ContactBodiesMessage((0,), ("world",)), r"bodies \[0\] are not the robot's"),
        (ContactBodiesMessage((int(scene.link.index()),), ()), "one name per body"),
        (ContactBodiesMessage((1.5,), ("x",)), "must be a tuple of ints"),
    ]
    for value, match in bad:
        dut.get_contact_bodies_input_port().FixValue(context, Value[object](value))
        with pytest.raises(InvalidSensorDataError, match="contact_bodies"):
            step(dut, context)
        with pytest.raises(InvalidSensorDataError, match=match):
            step(dut, context)
        after = dut.get_filter_state(context)
        np.testing.assert_array_equal(after.log_odds, state.log_odds)
        assert len(after.contact_sets) == len(state.contact_sets) == 1
        np.testing.assert_array_equal(after.contact_sets[0], state.contact_sets[0])
    # A contact with no query object to find the body's geometry in.
    dut = make_filter(scene)
    context = dut.CreateDefaultContext()
    dut.get_contact_bodies_input_port().FixValue(context, sensed(scene))
    with pytest.raises(InvalidSensorDataError, match="'query_object' is not connected"):
        step(dut, context)
    assert before.contact_sets


@pytest.mark.parametrize(
    ("kwargs", "match", "error"),
    [
        ({"link_contact_padding": -0.01}, "link_contact_padding", InvalidParameterError),
        ({"link_contact_padding": float("nan")}, "link_contact_padding", InvalidParameterError),
        ({"contact_free_threshold": 1.0}, "contact_free_threshold", InvalidProbabilityError),
        ({"contact_free_threshold": -0.1}, "contact_free_threshold", InvalidProbabilityError),
    ],
)
def test_bad_link_contact_options_are_named(kwargs, match, error):
    with pytest.raises(error, match=match):
        OccupancyFilterOptions(**kwargs)


# -- fusion -------------------------------------------------------------------------------------------------------
SPEC = ObjectSpec(
    name="block",
    types=(ObjectType("short", (BoxPart((0.04, 0.04, 0.04)),)), ObjectType("long", (BoxPart((0.1, 0.04, 0.04)),))),
    type_prior=(0.5, 0.5),
    initial_pose=(0.15, 0.12, 0.1, 0.0),
    initial_covariance=np.diag([0.02**2, 0.02**2, 0.005**2, 0.05**2]),
)


def fused(message: OccupancyMessage, seed: int = 3):
    """BeliefFusion on ``message``, its kept sample set stored (a forced update), and its posterior."""
    dut = BeliefFusion([SPEC], GRID, num_samples=16, seed=seed)
    context = dut.CreateDefaultContext()
    dut.get_occupancy_input_port().FixValue(context, message)
    dut.ExecuteForcedEvents(context)
    return dut, context, dut.EvalPosterior(context)


def direct(dut: BeliefFusion, context, message: OccupancyMessage, contact_sets, seed: int = 3, **options):
    """What BeliefFusion computes, called directly on the hypotheses it keeps."""
    (kept,) = dut.get_sample_sets(context)
    assert kept is not None
    return fuse(
        [kept.sampled.belief],
        message.occupancy,
        robot_cells=message.robot_cells,
        contact_sets=contact_sets,
        on_inconsistent="filter",
        rng=np.random.default_rng((seed, 1)),
        **options,
    )


def test_fusion_with_link_contact_sets_is_fuse_with_contact_sets(scene):
    dut = make_filter(scene, link_contact_padding=0.0)
    message = step(dut, connected(dut, scene, sensed(scene)))
    # The set's cells seen (nearly) free: stuff hardly explains the contact, so the set weighs the hypotheses.
    occupancy = message.occupancy.copy()
    probabilities = occupancy.probabilities().reshape(-1)
    probabilities[message.contact_sets[0]] = 0.002
    occupancy.set_probabilities(probabilities.reshape(GRID.shape), np.ones(GRID.shape, dtype=bool))
    message = OccupancyMessage(occupancy, message.robot_cells, message.contact_sets)
    dut, context, system = fused(message)
    reference = direct(dut, context, message, list(message.contact_sets))
    without = direct(dut, context, message, None)
    np.testing.assert_allclose(system.objects[0].probabilities, reference.objects[0].probabilities, atol=1e-12)
    np.testing.assert_allclose(system.occupancy, reference.occupancy, atol=1e-12)
    assert not np.allclose(reference.occupancy, without.occupancy)  # the set is evidence


def test_fusion_gives_a_sets_cells_without_evidence_the_stuff_prior_of_its_density(scene):
    dut = make_filter(scene)
    message = step(dut, connected(dut, scene, sensed(scene)))
    assert not message.occupancy.observed.reshape(-1)[message.contact_sets[0]].any()  # no camera: no evidence
    prior = contact_stuff_prior(DEFAULT_CONTACT_STUFF_DENSITY, GRID)
    assert prior == pytest.approx(1.0 - np.exp(-DEFAULT_CONTACT_STUFF_DENSITY * GRID.resolution**3), rel=1e-12)
    fusion, context, system = fused(message)
    reference = direct(fusion, context, message, list(message.contact_sets), contact_stuff_prior=prior)
    np.testing.assert_allclose(system.objects[0].probabilities, reference.objects[0].probabilities, atol=1e-12)
    np.testing.assert_allclose(system.occupancy, reference.occupancy, atol=1e-12)
    literal = BeliefFusion([SPEC], GRID, num_samples=16, seed=3, contact_stuff_density=None)
    literal_context = literal.CreateDefaultContext()
    literal.get_occupancy_input_port().FixValue(literal_context, message)
    literal.ExecuteForcedEvents(literal_context)
    expected = direct(fusion, context, message, list(message.contact_sets))
    np.testing.assert_allclose(
        literal.EvalPosterior(literal_context).objects[0].probabilities, expected.objects[0].probabilities, atol=1e-12
    )


@pytest.mark.parametrize("density", [0.0, -1.0, float("inf"), float("nan"), True, "1"])
def test_a_bad_contact_stuff_density_is_named(density):
    with pytest.raises(InvalidParameterError, match="contact_stuff_density"):
        BeliefFusion([SPEC], GRID, contact_stuff_density=density)


def test_inconsistent_contact_sets_give_the_filter_only_belief_and_are_counted():
    occupancy = OccupancyGrid(GRID)
    probabilities = np.full(GRID.shape, 0.5)
    probabilities[0, 0, 0] = 0.0  # a cell no hypothesis reaches, known empty: it cannot hold the contact
    occupancy.set_probabilities(probabilities)
    message = OccupancyMessage(occupancy, np.zeros(GRID.shape, dtype=bool), (np.array([0]),))
    dut, _, posterior = fused(message)
    assert not posterior.consistent and "contact" in posterior.message and dut.inconsistent_count == 1


# -- the train scene's driver ---------------------------------------------------------------------------------------
def test_the_train_driver_stops_on_contact_bodies():
    from pydrake.systems.analysis import Simulator

    from drake_belief.systems.scenes import train as train_scene

    scene = train_scene.AddTrainScene(DiagramBuilder(), cars=1, pose=train_scene.NOMINAL_TRAIN_POSE)
    driver = scene.driver
    assert driver is not None
    arm = PiecewisePolynomial.FirstOrderHold([1.0, 2.0], np.zeros((9, 2)))
    context = driver.CreateDefaultContext()
    driver.set_plan(context, train_scene.MotionPlan(arm=arm))
    driver.get_contact_bodies_input_port().FixValue(context, ContactBodiesMessage())
    simulator = Simulator(driver, context)
    simulator.AdvanceTo(1.3)
    assert driver.driver_state(context).contact_time is None  # no body in contact
    driver.get_contact_bodies_input_port().FixValue(context, ContactBodiesMessage((3,), ("panda_hand",)))
    simulator.AdvanceTo(1.5)
    assert driver.driver_state(context).contact_time == pytest.approx(1.3)  # the first check after it
    assert driver.driver_state(context).contact_bodies == ("panda_hand",)
    assert driver.driver_state(context).contact_points_W is None


def test_the_train_scenario_names_a_bad_contact_mode():
    from drake_belief.systems.scenes.train_run import check_scenario_arguments

    with pytest.raises(InvalidParameterError, match="contact must be one of"):
        check_scenario_arguments(cars=2, strategy="sweep", seed=0, board_speed=0.15, contact="torque")
