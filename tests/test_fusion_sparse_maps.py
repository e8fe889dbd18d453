"""The posterior's per-cell maps at the covered cells only, and BeliefFusion's maps computed when read, against
the dense computations they replace (the same values, bit for bit where the arithmetic is the same)."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest
from test_fusion_system import GRID, belief, train_spec

from drake_belief import InvalidParameterError, ObjectBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief._cells import type_sums_near
from drake_belief._fusion_kernels import cell_log_ratios_kernel, type_cell_sums_kernel
from drake_belief._log_odds import cell_log_ratios, swept_log_odds
from drake_belief.fusion import hypothesis_log_scores
from drake_belief.sensor_model import DISTINCT_LOG_ODDS_LIMIT, fusion_probabilities_of, probability_from_log_odds
from drake_belief.systems import BeliefFusion
from drake_belief.systems.messages import (
    ObjectBeliefMessage,
    OccupancyMessage,
    OccupancyPosteriorMessage,
)


def typed_belief(rng, grid, count, name, spread=None):
    """``count`` random box footprints of 3 types (some empty, some at probability 0)."""
    footprints, types = [], []
    for h in range(count):
        types.append(h % 3)
        if rng.random() < 0.1:
            footprints.append([])
            continue
        limit = np.array(grid.shape) - 3 if spread is None else spread
        corner = rng.integers(0, limit)
        extent = rng.integers(1, 4, size=3)
        axes = [np.arange(c, min(c + e, n)) for c, e, n in zip(corner, extent, grid.shape)]
        footprints.append(grid.flat_index(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)))
    probabilities = rng.random(count) + 0.01
    probabilities[rng.random(count) < 0.2] = 0.0
    probabilities[0] = 1.0
    return ObjectBelief(footprints, probabilities, types=np.array(types), name=name)


def scene(seed, objects=2, shape=(16, 12, 9)):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid(shape, 0.05)
    occupancy = OccupancyGrid(grid, prior=0.35, swept_occupancy=0.01)
    probabilities = rng.uniform(0.05, 0.95, grid.shape)
    probabilities[rng.random(grid.shape) < 0.4] = occupancy.effective_prior
    occupancy.set_probabilities(probabilities)
    occupancy.set_swept(rng.random(grid.shape) < 0.05)
    beliefs = [typed_belief(rng, grid, int(rng.integers(5, 40)), f"o{i}") for i in range(objects)]
    robot = rng.random(grid.shape) < 0.03
    return occupancy, beliefs, robot


def dense_type_sums(posterior, i):
    """The dense per-type sums as Posterior computed them before (one pass over every entry into every cell)."""
    p = posterior.objects[i]
    types = p.belief.types
    return type_cell_sums_kernel(
        p.belief.footprint_indices,
        p.belief.footprint_offsets,
        p.probabilities,
        types,
        int(types.max()) + 1,
        posterior.grid.num_cells,
    )


@pytest.mark.parametrize("seed", range(5))
def test_type_sums_at_the_covered_cells_are_the_dense_sums(seed):
    occupancy, beliefs, robot = scene(seed)
    posterior = fuse(beliefs, occupancy, robot_cells=robot, on_inconsistent="filter")
    for i in range(len(beliefs)):
        dense = dense_type_sums(posterior, i)
        cells, sums = posterior.type_cell_sums_near(i)
        assert np.array_equal(cells, beliefs[i].cells()) and not sums.flags.writeable
        assert np.array_equal(sums, dense[:, cells])
        elsewhere = np.ones(posterior.grid.num_cells, dtype=bool)
        elsewhere[cells] = False
        assert not np.any(dense[:, elsewhere])
        assert np.array_equal(posterior.type_cell_sums(i), dense)
        # The maps built from them, against the formulas they replace.
        overlap = np.minimum(dense.sum(axis=0), 1.0).reshape(posterior.grid.shape)
        assert np.array_equal(posterior.overlap(i), overlap)
        near_cells, near = posterior.overlap_near(i)
        assert np.array_equal(near_cells, cells) and np.array_equal(near, overlap.reshape(-1)[cells])
        typed = np.zeros((5, posterior.grid.num_cells))
        np.minimum(dense, 1.0, out=typed[: dense.shape[0]])
        assert np.array_equal(posterior.type_overlap(i, 5), typed.reshape((5,) + posterior.grid.shape))
        assert np.array_equal(posterior.type_overlap(i), typed[:3].reshape((3,) + posterior.grid.shape))
        assert np.array_equal(posterior.type_overlap_flat(i, 4, np.float32), typed[:4].astype(np.float32))
    with pytest.raises(InvalidParameterError, match="below the 3 types"):
        posterior.type_overlap(0, 2)


def test_type_sums_of_cells_far_apart_and_of_no_cells():
    """Covered cells spread wider than the compact map (the sorted-search branch), and an object with no cells."""
    grid = VoxelGrid((300_000, 1, 1), 0.01)
    far = ObjectBelief(
        [np.arange(5, 9), np.arange(299_990, 299_995), np.arange(7, 12)], [0.2, 0.5, 0.3], types=np.array([0, 1, 0])
    )
    probabilities = np.array([0.25, 0.5, 0.25])
    cells, sums, num_types = type_sums_near(far, probabilities)
    assert cells[-1] - cells[0] > 4 * far.footprint_indices.shape[0] + 65536
    dense = type_cell_sums_kernel(
        far.footprint_indices, far.footprint_offsets, probabilities, far.types, 2, grid.num_cells
    )
    assert num_types == 2 and np.array_equal(sums, dense[:, cells])
    empty = ObjectBelief([[], []], [0.5, 0.5])
    cells, sums, num_types = type_sums_near(empty, np.array([0.5, 0.5]))
    assert cells.shape == (0,) and sums.shape == (1, 0) and num_types == 1


@pytest.mark.parametrize("seed", range(4))
def test_occupancy_and_evidence_with_robot_cells_are_the_dense_formulas(seed):
    occupancy, beliefs, robot = scene(seed)
    posterior = fuse(beliefs, occupancy, robot_cells=robot, on_inconsistent="filter")
    evidence = occupancy.copy()
    evidence.mark_swept(robot)
    assert np.array_equal(posterior.evidence_probabilities(), evidence.fusion_probabilities())
    assert np.array_equal(posterior.grid_probabilities(), occupancy.fusion_probabilities())
    total = sum(dense_type_sums(posterior, i).sum(axis=0) for i in range(len(beliefs)))
    s = np.minimum(total, 1.0).reshape(occupancy.grid.shape)
    p = evidence.fusion_probabilities()
    np.testing.assert_allclose(posterior.occupancy, s + p * (1.0 - s), rtol=1e-12, atol=0)
    # Read before the evidence probabilities, or after them: the same array values.
    again = fuse(beliefs, occupancy, robot_cells=robot, on_inconsistent="filter")
    again.evidence_probabilities()
    assert np.array_equal(again.occupancy, posterior.occupancy)


@pytest.mark.parametrize("seed", range(4))
def test_cell_log_ratios_kernel_is_the_per_cell_formula(seed):
    """The compiled pass (prior and repeated values taken without exp) against the numpy reference."""
    occupancy, _, _ = scene(seed, shape=(30, 20, 10))
    values = occupancy.log_odds.reshape(-1).copy()
    values[100:400] = values[99]  # runs of one value
    values[500:520] = np.float32(np.inf)
    values[520:540] = np.float32(-np.inf)
    occupancy.set_log_odds(values.reshape(occupancy.grid.shape))
    reference = cell_log_ratios(occupancy).reshape(-1)
    ratios = cell_log_ratios_kernel(
        occupancy.log_odds.reshape(-1),
        occupancy.swept.reshape(-1),
        swept_log_odds(occupancy),
        float(np.float64(occupancy.prior_log_odds)),
    )
    np.testing.assert_allclose(ratios, reference, rtol=1e-12, atol=1e-15)
    at_prior = (occupancy.log_odds.reshape(-1) == occupancy.prior_log_odds) & ~occupancy.swept.reshape(-1)
    assert at_prior.any() and np.all(ratios[at_prior] == 0.0)
    # Each hypothesis' score (work arrays over the footprints' span of cells) is the sum of those ratios.
    rng = np.random.default_rng(seed)
    footprints = [rng.choice(occupancy.grid.num_cells, size=int(rng.integers(0, 30)), replace=False) for _ in range(20)]
    one = ObjectBelief(footprints, np.full(20, 0.05))
    scores = hypothesis_log_scores(one, occupancy)  # the span-sized kernel
    expected = [reference[np.asarray(f, dtype=np.int64)].sum() for f in one.footprints]
    np.testing.assert_allclose(scores, expected, rtol=1e-12, atol=1e-12)


def fused_messages(robot=None):
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.set_probabilities(np.full(GRID.shape, 0.2), np.ones(GRID.shape, dtype=bool))
    if robot is None:
        robot = np.zeros(GRID.shape, dtype=bool)
        robot[:8] = True
    dut = BeliefFusion([train_spec(), train_spec("other")], GRID, num_samples=32)
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(
        context, belief([train_spec(), train_spec("other")], [[0.3, 0.2, 0.05, 0.0], [0.6, 0.2, 0.05, 0.0]])
    )
    dut.get_input_port(1).FixValue(context, OccupancyMessage(occupancy, robot))
    return dut.EvalFusion(context)


def test_beliefusion_maps_are_computed_when_read_and_equal_the_eager_ones():
    result = fused_messages()
    cells, posterior = result.occupancy_posterior, result.posterior
    assert posterior is not None
    names = ("occupied", "object_cells", "object_type_cells", "grid_probabilities")
    assert all(type(cells.__dict__["_" + name]).__name__ == "_Deferred" for name in names)  # nothing computed yet
    copied = copy.deepcopy(cells)  # a Drake context's clone of the value: still deferred, sharing the posterior
    assert all(type(copied.__dict__["_" + name]).__name__ == "_Deferred" for name in names)
    # The eager computation of the maps, as posterior_messages did it before.
    object_cells = np.zeros((2,) + GRID.shape, dtype=np.float32)
    for i in range(2):
        object_cells[i] = posterior.overlap(i)
    type_cells = [posterior.type_overlap(i, 2).astype(np.float32) for i in range(2)]
    for message in (cells, copied):
        np.testing.assert_array_equal(message.occupied, posterior.occupancy)
        np.testing.assert_array_equal(message.grid_probabilities, posterior.grid_probabilities())
        assert message.object_cells.dtype == np.float32
        np.testing.assert_array_equal(message.object_cells, object_cells)
        assert len(message.object_type_cells) == 2
        for got, expected in zip(message.object_type_cells, type_cells):
            assert got.dtype == np.float32
            np.testing.assert_array_equal(got, expected)
    assert cells.occupied is cells.occupied  # computed once, then kept
    fresh = fused_messages().occupancy_posterior
    unpickled = pickle.loads(pickle.dumps(fresh))  # pickling computes the deferred maps
    np.testing.assert_array_equal(unpickled.object_cells, object_cells)
    np.testing.assert_array_equal(unpickled.occupied, posterior.occupancy)
    assert unpickled.grid == GRID and unpickled.consistent
    assert object_cells[0].any() and object_cells[1].any()


def test_a_message_given_arrays_keeps_them_and_stays_a_dataclass():
    zeros = np.zeros(GRID.shape)
    message = OccupancyPosteriorMessage(
        grid=GRID,
        occupied=zeros,
        object_cells=np.zeros((1,) + GRID.shape, dtype=np.float32),
        object_type_cells=[np.zeros((2,) + GRID.shape, dtype=np.float32)],
        robot_cells=np.zeros(GRID.shape, dtype=bool),
        observed=np.zeros(GRID.shape, dtype=bool),
        grid_probabilities=zeros,
    )
    assert message.occupied is zeros and message.grid_probabilities is zeros
    assert [f.name for f in dataclasses.fields(message)][:3] == ["grid", "occupied", "object_cells"]
    ones = np.ones(GRID.shape)
    replaced = dataclasses.replace(message, occupied=ones)
    assert replaced.occupied is ones and replaced.grid_probabilities is zeros
    message.occupied = ones
    assert message.occupied is ones
    assert not message.swept.any()
    assert "OccupancyPosteriorMessage(grid=" in repr(message)
    copied = copy.deepcopy(message)
    assert copied.occupied is not message.occupied and np.array_equal(copied.occupied, message.occupied)
    assert pickle.loads(pickle.dumps(message)).grid == GRID


def test_an_inconsistent_fusion_gives_the_same_maps_lazily():
    occupancy = OccupancyGrid(GRID, prior=0.3)
    occupancy.set_probabilities(np.zeros(GRID.shape), np.ones(GRID.shape, dtype=bool))
    dut = BeliefFusion([train_spec()], GRID, num_samples=16)
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, belief([train_spec()], [[0.3, 0.2, 0.05, 0.0]]))
    dut.get_input_port(1).FixValue(context, OccupancyMessage(occupancy, np.zeros(GRID.shape, dtype=bool)))
    result = dut.EvalFusion(context)
    assert not result.occupancy_posterior.consistent
    posterior = result.posterior
    assert posterior is not None
    np.testing.assert_array_equal(result.occupancy_posterior.object_cells[0], posterior.overlap(0).astype(np.float32))
    np.testing.assert_array_equal(result.occupancy_posterior.occupied, posterior.occupancy)


def test_object_belief_message_is_unchanged():
    assert dataclasses.is_dataclass(ObjectBeliefMessage)


def test_an_occupancy_change_reuses_the_reweighed_set_and_gives_what_a_fresh_system_gives():
    """The last re-weighed kept set per object is given again for the same set and Gaussians; outputs as fresh."""
    specs = [train_spec()]
    object_belief = belief(specs, [[0.3, 0.2, 0.05, 0.0]])
    grids = []
    for free_until in (3, 6):
        occupancy = OccupancyGrid(GRID, prior=0.3)
        free = np.zeros(GRID.shape, dtype=bool)
        free[:free_until] = True
        occupancy.set_probabilities(np.where(free, 0.2, 0.3), free)
        grids.append(OccupancyMessage(occupancy, np.zeros(GRID.shape, dtype=bool)))

    def system():
        dut = BeliefFusion(specs, GRID, num_samples=32)
        context = dut.CreateDefaultContext()
        dut.get_input_port(0).FixValue(context, object_belief)
        dut.get_input_port(1).FixValue(context, grids[0])
        dut.get_output_port(0).Eval(context)
        scratch = context.Clone()  # the state keeps the set the outputs used
        dut.CalcForcedUnrestrictedUpdate(context, scratch.get_mutable_state())
        context.get_mutable_abstract_state(0).set_value(scratch.get_abstract_state(0).get_value())
        return dut, context

    dut, context = system()
    first = None
    for k in (1, 0, 1):
        dut.get_input_port(1).FixValue(context, grids[k])
        result = dut.EvalFusion(context)
        posterior = result.posterior
        assert posterior is not None
        if first is None:
            first = posterior.objects[0].belief
        assert posterior.objects[0].belief is first  # the same re-weighed set, not re-weighed again
        fresh, fresh_context = system()
        fresh.get_input_port(1).FixValue(fresh_context, grids[k])
        expected = fresh.EvalFusion(fresh_context)
        np.testing.assert_array_equal(
            result.object_posterior.sample_weights[0], expected.object_posterior.sample_weights[0]
        )
        np.testing.assert_array_equal(result.occupancy_posterior.occupied, expected.occupancy_posterior.occupied)
    moved = belief(specs, [[0.4, 0.2, 0.05, 0.0]])  # far beyond the tolerance: drawn afresh
    dut.get_input_port(0).FixValue(context, moved)
    posterior = dut.EvalFusion(context).posterior
    assert posterior is not None and posterior.objects[0].belief is not first


def numpy_fusion_probabilities(log_odds, swept, swept_occupancy):
    """Every cell's probability by numpy, swept cells at ``swept_occupancy`` (the formula the table replaces)."""
    values = probability_from_log_odds(log_odds)
    values[swept] = swept_occupancy
    return values


@pytest.mark.parametrize(
    "case", ["runs of few values", "few values alternating", "many values", "every cell swept", "specials"]
)
def test_fusion_probabilities_from_a_table_of_distinct_values_are_numpys(case):
    rng = np.random.default_rng(3)
    shape = (40, 30, 20)
    few = np.array([-2.0, -0.405, 0.0, 0.847, 3.5, -1.2], dtype=np.float32)
    swept = rng.random(shape) < 0.05
    if case == "runs of few values":
        log_odds = np.repeat(rng.choice(few, shape[0] * shape[1]), shape[2]).reshape(shape)
    elif case == "few values alternating":  # more changes than the table pays for: every cell computed
        log_odds = rng.choice(few, shape)
    elif case == "many values":  # more distinct values than the table holds
        log_odds = np.repeat(rng.normal(0.0, 2.0, DISTINCT_LOG_ODDS_LIMIT + 5).astype(np.float32), 20)[:24000]
        log_odds = np.resize(log_odds, shape)
    elif case == "every cell swept":
        log_odds, swept = np.zeros(shape, dtype=np.float32), np.ones(shape, dtype=bool)
    else:
        log_odds = np.repeat(np.array([np.inf, -np.inf, np.nan, -0.0, 0.0, 88.0, -104.0], np.float32), 4)
        log_odds = np.resize(log_odds, shape)
    values = fusion_probabilities_of(log_odds, swept, 0.01)
    expected = numpy_fusion_probabilities(log_odds, swept, 0.01)
    assert values.shape == shape and values.dtype == np.float64 and values.flags.writeable
    np.testing.assert_array_equal(values, expected)  # bit for bit (NaN where numpy gives NaN)
    occupancy = OccupancyGrid(VoxelGrid(shape, 0.05), prior=0.3, swept_occupancy=0.01)
    if case != "specials":
        occupancy.set_log_odds(log_odds)
        occupancy.set_swept(swept)
        np.testing.assert_array_equal(occupancy.fusion_probabilities(), expected)
