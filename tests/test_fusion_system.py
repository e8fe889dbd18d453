"""BeliefFusion on its own: fixed object beliefs and occupancy grids."""

from __future__ import annotations

import logging

import numpy as np
import pytest

import drake_belief.systems.fusion_system as fusion_system
from drake_belief import InvalidHypothesesError, InvalidParameterError, OccupancyGrid, VoxelGrid, fuse
from drake_belief.footprints import box_footprint
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.poses import pose_to_matrix
from drake_belief.sampling import PoseSampleSet, SamplingOptions, draw_sample_set, sample_set_seed
from drake_belief.systems import BeliefFusion
from drake_belief.systems.messages import (
    ObjectBeliefMessage,
    ObjectPosteriorMessage,
    OccupancyMessage,
    OccupancyPosteriorMessage,
)

CAR = (0.10, 0.06, 0.06)
GRID = VoxelGrid((30, 20, 10), 0.02, (0.0, 0.0, 0.0))  # 0.6 x 0.4 x 0.2 m


def train_spec(name="train"):
    one = ObjectType("one car", (BoxPart(CAR),))
    two = ObjectType("two cars", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.12, 0.0, 0.0, 0.0]))))
    return ObjectSpec(name, (one, two), (0.5, 0.5))


def belief(specs, means, std=(0.005, 0.005, 0.001, 0.02), type_probabilities=None):
    covariance = np.diag(np.asarray(std) ** 2)
    return ObjectBeliefMessage(
        specs=tuple(specs),
        type_probabilities=[
            np.array([0.5, 0.5]) if type_probabilities is None else np.asarray(type_probabilities) for _ in specs
        ],
        means=[np.tile(np.asarray(mean, dtype=float), (2, 1)) for mean in means],
        covariances=[np.tile(covariance, (2, 1, 1)) for _ in specs],
        num_detections=np.ones(len(specs), dtype=np.int64),
    )


def occupancy_message(occupancy=None, robot_cells=None):
    occupancy = OccupancyGrid(GRID, prior=0.3) if occupancy is None else occupancy
    robot = np.zeros(GRID.shape, dtype=bool) if robot_cells is None else robot_cells
    return OccupancyMessage(occupancy, robot)


def make(specs=None, **kwargs):
    specs = [train_spec()] if specs is None else specs
    dut = BeliefFusion(specs, GRID, num_samples=kwargs.pop("num_samples", 32), **kwargs)
    return dut, dut.CreateDefaultContext()


def evaluate(dut, context, object_belief, occupancy):
    dut.get_input_port(0).FixValue(context, object_belief)
    dut.get_input_port(1).FixValue(context, occupancy)
    return dut.get_output_port(0).Eval(context), dut.get_output_port(1).Eval(context)


def test_ports():
    dut, _ = make()
    assert [dut.get_input_port(i).get_name() for i in range(2)] == ["object_belief", "occupancy"]
    assert [dut.get_output_port(i).get_name() for i in range(2)] == ["object_posterior", "occupancy_posterior"]
    assert dut.num_abstract_states() == 1 and dut.num_discrete_state_groups() == 0  # the kept sample sets


def test_without_grid_evidence_the_posterior_is_the_filter():
    dut, context = make()
    objects, cells = evaluate(dut, context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]), occupancy_message())
    assert isinstance(objects, ObjectPosteriorMessage) and isinstance(cells, OccupancyPosteriorMessage)
    assert objects.consistent and objects.message == ""
    np.testing.assert_allclose(objects.type_probabilities[0], [0.5, 0.5])
    assert objects.sample_poses[0].shape == (64, 4) and objects.sample_types[0].shape == (64,)
    np.testing.assert_allclose(objects.sample_weights[0], 1 / 64)
    np.testing.assert_allclose(objects.mean_poses[0], [0.3, 0.2, 0.05, 0.0], atol=1e-2)
    assert cells.object_cells.shape == (1,) + GRID.shape
    assert cells.object_type_cells[0].shape == (2,) + GRID.shape
    np.testing.assert_allclose(cells.object_type_cells[0].sum(axis=0), cells.object_cells[0], atol=1e-6)
    # Eqn 10: the engine's cells are certainly occupied; far cells stay at the prior.
    engine = box_footprint(GRID, (0.06, 0.04, 0.04), pose_to_matrix([0.3, 0.2, 0.05, 0.0]))
    assert np.all(cells.occupied.reshape(-1)[engine] > 0.99)
    assert cells.occupied[29, 19, 9] == pytest.approx(OccupancyGrid(GRID, 0.3).effective_prior)


def test_free_space_behind_the_engine_rules_out_the_second_car():
    occupancy = OccupancyGrid(GRID, prior=0.3)
    probabilities = np.full(GRID.shape, 0.3)
    second_car = box_footprint(GRID, (0.14, 0.10, 0.10), pose_to_matrix([0.18, 0.2, 0.05, 0.0]))
    probabilities.reshape(-1)[second_car] = 0.01
    occupancy.set_probabilities(probabilities)
    dut, context = make()
    objects, cells = evaluate(
        dut, context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]), occupancy_message(occupancy)
    )
    assert objects.consistent
    assert objects.type_probabilities[0][1] < 0.01
    assert objects.type_probabilities[0][0] > 0.99
    np.testing.assert_allclose(cells.grid_probabilities, occupancy.fusion_probabilities())
    np.testing.assert_array_equal(cells.observed, occupancy.observed)


def test_robot_cells_cannot_hold_the_object():
    robot = np.zeros(GRID.shape, dtype=bool)
    robot.reshape(-1)[box_footprint(GRID, (0.14, 0.10, 0.10), pose_to_matrix([0.18, 0.2, 0.05, 0.0]))] = True
    dut, context = make()
    objects, cells = evaluate(
        dut, context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]), occupancy_message(robot_cells=robot)
    )
    assert objects.type_probabilities[0][1] < 0.05
    np.testing.assert_array_equal(cells.robot_cells, robot)
    dut, context = make(robot_cells_exclude_objects=False)
    objects, _ = evaluate(
        dut, context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]), occupancy_message(robot_cells=robot)
    )
    np.testing.assert_allclose(objects.type_probabilities[0], [0.5, 0.5])


def test_two_objects_may_not_share_cells():
    specs = [train_spec("a"), train_spec("b")]
    # b's engine sits where a's second car would be: "a has two cars" is ruled out.
    dut, context = make(specs)
    objects, cells = evaluate(
        dut,
        context,
        belief(specs, [[0.3, 0.2, 0.05, 0.0], [0.18, 0.2, 0.05, 0.0]], type_probabilities=[0.5, 0.5]),
        occupancy_message(),
    )
    assert objects.names == ("a", "b")
    assert objects.type_probabilities[0][1] < 0.05
    assert np.all(cells.object_cells.sum(axis=0) <= 1.0 + 1e-6)


def test_same_inputs_give_same_outputs_and_the_seed_matters():
    inputs = (belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]), occupancy_message())
    dut, context = make(seed=7)
    first, _ = evaluate(dut, context, *inputs)
    other_dut, other_context = make(seed=7)
    second, _ = evaluate(other_dut, other_context, *inputs)
    np.testing.assert_array_equal(first.sample_poses[0], second.sample_poses[0])
    third, _ = evaluate(*make(seed=8), *inputs)
    assert not np.array_equal(first.sample_poses[0], third.sample_poses[0])


def keep_sets(dut, context):
    """Run the forced unrestricted update: the context's state keeps the sets the outputs used."""
    scratch = context.Clone()
    dut.CalcForcedUnrestrictedUpdate(context, scratch.get_mutable_state())  # computed from context's own cache
    context.get_mutable_abstract_state(0).set_value(scratch.get_abstract_state(0).get_value())


def test_fusion_is_cached_until_an_input_changes_and_an_occupancy_change_reuses_the_samples(monkeypatch):
    sampled, fused = [], []
    real_sample, real_fuse = fusion_system.draw_sample_set, fusion_system.fuse

    def counting_sample(*args, **kwargs):
        sampled.append(1)
        return real_sample(*args, **kwargs)

    def counting_fuse(*args, **kwargs):
        fused.append(1)
        return real_fuse(*args, **kwargs)

    monkeypatch.setattr(fusion_system, "draw_sample_set", counting_sample)
    monkeypatch.setattr(fusion_system, "fuse", counting_fuse)
    dut, context = make()
    object_belief = belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]])
    evaluate(dut, context, object_belief, occupancy_message())
    dut.get_output_port(0).Eval(context)
    dut.get_output_port(1).Eval(context)
    dut.get_output_port(0).Eval(context)
    assert (len(sampled), len(fused)) == (1, 1)
    dut.get_input_port(0).FixValue(context, belief([train_spec()], [[0.32, 0.2, 0.05, 0.0]]))  # 4 sigma: redrawn
    dut.get_output_port(1).Eval(context)
    dut.get_output_port(0).Eval(context)
    assert (len(sampled), len(fused)) == (2, 2)
    keep_sets(dut, context)  # the state keeps the set: evaluating again draws nothing
    samples_before = dut.get_output_port(0).Eval(context).sample_poses[0]
    assert (len(sampled), len(fused)) == (2, 3)
    # An occupancy change alone re-fuses the kept samples: no new draw or voxelisation.
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.mark_swept(np.ones(GRID.shape, dtype=bool) & (np.arange(GRID.shape[0]) < 5)[:, None, None])
    dut.get_input_port(1).FixValue(context, occupancy_message(occupancy))
    objects = dut.get_output_port(0).Eval(context)
    assert (len(sampled), len(fused)) == (2, 4)
    assert objects.sample_poses[0] is samples_before  # the very same kept samples
    context.SetTime(5.0)  # time is not a prerequisite
    dut.get_output_port(0).Eval(context)
    assert (len(sampled), len(fused)) == (2, 4)


def test_inconsistent_evidence_reports_the_filter_belief_and_warns_once(caplog):
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.set_probabilities(np.zeros(GRID.shape))  # certainly free everywhere
    dut, context = make()
    with caplog.at_level(logging.WARNING, logger="drake_belief.systems.fusion_system"):
        objects, cells = evaluate(
            dut, context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]), occupancy_message(occupancy)
        )
        assert not objects.consistent and not cells.consistent
        assert "train" in objects.message and objects.message == cells.message
        np.testing.assert_allclose(objects.type_probabilities[0], [0.5, 0.5])  # the filter's
        np.testing.assert_allclose(objects.sample_weights[0], 1 / 64)
        evaluate(dut, context, belief([train_spec()], [[0.31, 0.2, 0.05, 0.0]]), occupancy_message(occupancy))
    warnings = [r for r in caplog.records if "inconsistent" in r.getMessage()]
    assert len(warnings) == 1


def test_zero_probability_type_has_no_samples():
    dut, context = make()
    objects, cells = evaluate(
        dut,
        context,
        belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]], type_probabilities=[1.0, 0.0]),
        occupancy_message(),
    )
    assert set(objects.sample_types[0].tolist()) == {0}
    np.testing.assert_allclose(objects.type_probabilities[0], [1.0, 0.0])
    assert not cells.object_type_cells[0][1].any()


def test_bad_inputs():
    dut, context = make()
    with pytest.raises(RuntimeError, match="'occupancy' is not connected"):
        dut.get_output_port(0).Eval(context)
    other = OccupancyGrid(VoxelGrid((3, 3, 3), 0.1), 0.3)
    dut.get_input_port(1).FixValue(context, occupancy_message(other))
    with pytest.raises(InvalidParameterError, match="'occupancy' has grid"):
        dut.get_output_port(0).Eval(context)
    dut.get_input_port(1).FixValue(context, occupancy_message())
    dut.get_input_port(0).FixValue(context, belief([train_spec("other")], [[0.3, 0.2, 0.05, 0.0]]))
    with pytest.raises(InvalidParameterError, match="'object_belief' describes objects"):
        dut.get_output_port(0).Eval(context)
    # Same object names, other types: a belief of different objects.
    other_types = ObjectSpec(
        "train", (ObjectType("one car", (BoxPart(CAR),)), ObjectType("three cars", (BoxPart(CAR),))), (0.5, 0.5)
    )
    dut.get_input_port(0).FixValue(context, belief([other_types], [[0.3, 0.2, 0.05, 0.0]]))
    with pytest.raises(InvalidParameterError, match=r"object 'train' has types \['one car', 'three cars'\], expected"):
        dut.get_output_port(0).Eval(context)
    one_type = ObjectSpec("train", (ObjectType("one car", (BoxPart(CAR),)),), (1.0,))
    dut.get_input_port(0).FixValue(context, belief([one_type], [[0.3, 0.2, 0.05, 0.0]]))
    with pytest.raises(InvalidParameterError, match=r"types \['one car'\], expected \['one car', 'two cars'\]"):
        dut.get_output_port(0).Eval(context)
    short = belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]])
    short.means[0] = short.means[0][:1]
    dut.get_input_port(0).FixValue(context, short)
    with pytest.raises(InvalidHypothesesError, match="has 2 types, but its type probabilities, means and covariances"):
        dut.get_output_port(0).Eval(context)
    for bad in ({"num_samples": 0}, {"num_samples": True}, {"seed": -1}, {"seed": 1.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            BeliefFusion([train_spec()], GRID, **bad)


def test_type_mean_poses_are_each_types_weighted_mean():
    dut, context = make()
    objects, _ = evaluate(
        dut,
        context,
        belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]], type_probabilities=[1.0, 0.0]),
        occupancy_message(),
    )
    means = objects.type_mean_poses[0]
    assert means.shape == (2, 4)
    poses, weights = objects.sample_poses[0], objects.sample_weights[0]
    np.testing.assert_allclose(means[0, :3], weights @ poses[:, :3] / weights.sum())
    np.testing.assert_allclose(means[1], [0.3, 0.2, 0.05, 0.0])  # no samples: the filter's mean
    np.testing.assert_allclose(objects.mean_poses[0], means[0])


def test_unconnected_object_belief_uses_the_prior():
    dut, context = make()
    dut.get_input_port(1).FixValue(context, occupancy_message())
    objects = dut.get_output_port(0).Eval(context)
    np.testing.assert_allclose(objects.type_probabilities[0], [0.5, 0.5])


@pytest.mark.parametrize("inconsistent", [False, True])
def test_outputs_are_exactly_the_core_posteriors_views(inconsistent):
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.set_probabilities(
        np.zeros(GRID.shape) if inconsistent else np.full(GRID.shape, 0.2), np.ones(GRID.shape, dtype=bool)
    )
    robot = np.zeros(GRID.shape, dtype=bool)
    robot[:8] = True
    dut, context = make()
    object_belief = belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]])
    objects, cells = evaluate(dut, context, object_belief, occupancy_message(occupancy, robot))
    # The same computation done with the core alone, outside the system.
    spec = dut.objects[0]
    args = (object_belief.type_probabilities[0], object_belief.means[0], object_belief.covariances[0])
    drawn = draw_sample_set(spec, *args, GRID, 32, sample_set_seed(0, 0, *args), occupancy=occupancy, robot_cells=robot)
    sampled = [drawn.sampled]
    posterior = fuse([s.belief for s in sampled], occupancy, robot_cells=robot, on_inconsistent="filter")
    assert posterior.consistent is not inconsistent and objects.consistent is not inconsistent
    assert objects.message == cells.message == posterior.message
    equal = np.testing.assert_array_equal
    equal(cells.occupied, posterior.occupancy)
    equal(cells.grid_probabilities, posterior.grid_probabilities())
    equal(cells.observed, posterior.observed)
    equal(cells.swept, posterior.swept)
    equal(cells.robot_cells, robot)
    equal(cells.object_cells[0], posterior.overlap(0).astype(np.float32))
    equal(cells.object_type_cells[0], posterior.type_overlap(0, 2).astype(np.float32))
    equal(objects.sample_weights[0], posterior.objects[0].probabilities)
    equal(objects.sample_poses[0], sampled[0].poses)
    equal(objects.sample_types[0], sampled[0].belief.types)
    equal(
        objects.type_probabilities[0],
        np.bincount(sampled[0].belief.types, weights=posterior.objects[0].probabilities, minlength=2),
    )
    assert np.array_equal(dut.EvalFusion(context).posterior.occupancy, posterior.occupancy)


def test_a_rigid_transform_box_part_gives_the_same_outputs_as_its_matrix():
    from pydrake.math import RigidTransform

    X = pose_to_matrix([-0.12, 0.0, 0.0, 0.0])
    with_matrix = ObjectSpec("train", (ObjectType("two", (BoxPart(CAR), BoxPart(CAR, X))),), (1.0,))
    with_transform = ObjectSpec("train", (ObjectType("two", (BoxPart(CAR), BoxPart(CAR, RigidTransform(X)))),), (1.0,))
    outputs = []
    for spec in (with_matrix, with_transform):
        dut, context = make([spec])
        message = ObjectBeliefMessage(
            (spec,),
            [np.ones(1)],
            [np.array([[0.3, 0.2, 0.05, 0.0]])],
            [np.diag([1e-4, 1e-4, 1e-6, 1e-3])[None]],
            np.ones(1, dtype=np.int64),
        )
        outputs.append(evaluate(dut, context, message, occupancy_message())[1].object_cells)
    np.testing.assert_array_equal(outputs[0], outputs[1])


def test_a_kept_set_serves_a_small_move_reweighted_and_a_big_move_redraws():
    dut, context = make(sampling=SamplingOptions(redraw_mean_mahalanobis=0.5, redraw_covariance_ratio=1.5))
    std = np.array([0.005, 0.005, 0.001, 0.02])
    first, _ = evaluate(dut, context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]], std=std), occupancy_message())
    keep_sets(dut, context)
    kept = dut.get_sample_sets(context)[0]
    assert isinstance(kept, PoseSampleSet)
    # Equal states give equal sets: a second system with the same seed draws the same poses.
    other, other_context = make()
    again, _ = evaluate(
        other, other_context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]], std=std), occupancy_message()
    )
    np.testing.assert_array_equal(again.sample_poses[0], first.sample_poses[0])
    # A small move (0.2 sigma in x): the same poses, weights N_new / q per type.
    small = belief([train_spec()], [[0.301, 0.2, 0.05, 0.0]], std=std)
    dut.get_input_port(0).FixValue(context, small)
    moved = dut.get_output_port(0).Eval(context)
    np.testing.assert_array_equal(moved.sample_poses[0], first.sample_poses[0])
    d = (kept.draws - np.array([0.301, 0.2, 0.05, 0.0])) / std
    log_w = -0.5 * (d * d).sum(axis=1) - kept.log_proposal
    for t in range(2):
        rows = kept.sampled.belief.types == t
        w = np.exp(log_w[rows] - log_w[rows].max())
        np.testing.assert_allclose(moved.sample_weights[0][rows], 0.5 * w / w.sum(), rtol=1e-9)
    assert not np.allclose(moved.sample_weights[0], first.sample_weights[0])
    assert moved.effective_sample_sizes[0] == pytest.approx(1 / np.sum(moved.sample_weights[0] ** 2))
    # A big move (2 sigma): a new set.
    dut.get_input_port(0).FixValue(context, belief([train_spec()], [[0.31, 0.2, 0.05, 0.0]], std=std))
    redrawn = dut.get_output_port(0).Eval(context)
    assert not np.array_equal(redrawn.sample_poses[0], first.sample_poses[0])


def test_new_evidence_redraws_a_kept_set_only_when_it_leaves_the_set_unrepresentative():
    # The engine's top at 6.8 cm: hits in the 6-8 cm layer (centres at 7 cm) only samples 2 sigma up explain.
    object_belief = belief([train_spec()], [[0.3, 0.2, 0.038, 0.0]])
    dut, context = make()
    first, _ = evaluate(dut, context, object_belief, occupancy_message())
    keep_sets(dut, context)
    mild = OccupancyGrid(GRID, prior=0.3)
    far = np.zeros(GRID.shape, dtype=bool)
    far[25:, :, :] = True  # far from the train: every sample weighs the same
    mild.set_probabilities(np.where(far, 0.05, 0.3), far)
    dut.get_input_port(1).FixValue(context, occupancy_message(mild))
    same = dut.get_output_port(0).Eval(context)
    np.testing.assert_array_equal(same.sample_poses[0], first.sample_poses[0])
    tail = OccupancyGrid(GRID, prior=0.3)
    p = np.full(GRID.shape, 0.3)
    p.reshape(-1)[box_footprint(GRID, (0.10, 0.06, 0.004), pose_to_matrix([0.3, 0.2, 0.07, 0.0]))] = 0.97
    tail.set_probabilities(p, np.ones(GRID.shape, dtype=bool))
    plain = fuse([dut.get_sample_sets(context)[0].sampled.belief], tail).objects[0]
    assert plain.type_effective_sample_sizes[0] < 0.25 * 32  # the kept set would collapse
    dut.get_input_port(1).FixValue(context, occupancy_message(tail))
    redrawn = dut.get_output_port(0).Eval(context)
    assert not np.array_equal(redrawn.sample_poses[0], first.sample_poses[0])
    assert min(redrawn.type_effective_sample_sizes[0]) > plain.type_effective_sample_sizes[0]
    # Turned off, the kept set stays whatever the grid says.
    dut, context = make(sampling=SamplingOptions(redraw_ess_fraction=0.0))
    evaluate(dut, context, object_belief, occupancy_message())
    keep_sets(dut, context)
    dut.get_input_port(1).FixValue(context, occupancy_message(tail))
    np.testing.assert_array_equal(dut.get_output_port(0).Eval(context).sample_poses[0], first.sample_poses[0])
