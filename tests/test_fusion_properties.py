"""Invariants of fusion, checked on random worlds with the hypothesis library."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse, segment_footprint


@st.composite
def worlds(draw, max_objects=3):
    cells = draw(st.integers(4, 14))
    grid = VoxelGrid((cells, 1, 1), 0.5, origin=(draw(st.floats(-2, 2)), 0.0, 0.0))
    psi = draw(st.floats(0.05, 0.95))
    occupancy = OccupancyGrid(grid, prior=psi)
    p = np.array(draw(st.lists(st.floats(0.001, 0.999), min_size=cells, max_size=cells)))
    observed = np.array(draw(st.lists(st.booleans(), min_size=cells, max_size=cells)))
    occupancy.set_probabilities(np.where(observed, p, psi).reshape(grid.shape))
    beliefs = []
    for k in range(draw(st.integers(1, max_objects))):
        length = draw(st.integers(1, 3))
        starts = draw(st.lists(st.integers(0, cells - length), min_size=1, max_size=6, unique=True))
        weights = draw(st.lists(st.floats(0.01, 1.0), min_size=len(starts), max_size=len(starts)))
        beliefs.append(ObjectBelief([segment_footprint(grid, s, length) for s in starts], weights, name=f"o{k}"))
    return grid, occupancy, observed, beliefs


def fuse_or_none(beliefs, occupancy):
    from drake_belief import InconsistentEvidenceError

    try:
        return fuse(beliefs, occupancy)
    except InconsistentEvidenceError:
        return None


@settings(max_examples=60, deadline=None)
@given(worlds())
def test_posteriors_are_distributions(world):
    grid, occupancy, _, beliefs = world
    posterior = fuse_or_none(beliefs, occupancy)
    if posterior is None:
        return
    for i, obj in enumerate(posterior.objects):
        assert abs(obj.probabilities.sum() - 1.0) < 1e-12
        assert np.all(obj.probabilities >= 0)
        assert np.all((posterior.overlap(i) >= 0) & (posterior.overlap(i) <= 1))
    if len(beliefs) >= 2:
        joint = posterior.joint(0, 1)
        assert abs(joint.sum() - 1.0) < 1e-12
        np.testing.assert_allclose(joint.sum(axis=1), posterior.objects[0].probabilities, atol=1e-12)
    occupied = posterior.occupancy
    assert np.all((occupied >= 0) & (occupied <= 1 + 1e-12))
    # A cell's posterior occupancy is never below its grid probability: objects only add.
    assert np.all(occupied >= occupancy.probabilities() - 1e-12)


@settings(max_examples=60, deadline=None)
@given(worlds(max_objects=1))
def test_unobserved_cells_change_nothing(world):
    grid, occupancy, _, beliefs = world
    blank = OccupancyGrid(grid, prior=occupancy.prior)
    posterior = fuse(beliefs, blank)
    np.testing.assert_allclose(posterior.objects[0].probabilities, beliefs[0].probabilities, rtol=1e-12)
    # Removing the unobserved cells from every footprint changes nothing: they are factors of 1.
    before = fuse_or_none(beliefs, occupancy)
    if before is None:
        return
    unobserved = np.flatnonzero(~occupancy.observed.reshape(-1))
    trimmed = ObjectBelief(
        [np.setdiff1d(f, unobserved) for f in beliefs[0].footprints], beliefs[0].probabilities, name="trimmed"
    )
    after = fuse([trimmed], occupancy)
    np.testing.assert_allclose(after.objects[0].probabilities, before.objects[0].probabilities, rtol=1e-12)
    np.testing.assert_allclose(after.objects[0].log_scores, before.objects[0].log_scores, rtol=1e-12, atol=1e-300)


@settings(max_examples=60, deadline=None)
@given(worlds(max_objects=1), st.data())
def test_swept_cells_rule_out_covering_hypotheses(world, data):
    grid, occupancy, _, beliefs = world
    before = fuse_or_none(beliefs, occupancy)
    cell = data.draw(st.integers(0, grid.num_cells - 1))
    p_before = occupancy.fusion_probabilities().reshape(-1)[cell]
    swept = np.zeros(grid.shape, dtype=bool)
    swept.reshape(-1)[cell] = True
    occupancy.mark_swept(swept)
    after = fuse_or_none(beliefs, occupancy)
    if before is None or after is None:
        return
    covering = np.array([cell in set(f.tolist()) for f in beliefs[0].footprints])
    if covering.all() or not covering.any():
        return
    odds_before = before.objects[0].probabilities[covering].sum() / before.objects[0].probabilities[~covering].sum()
    odds_after = after.objects[0].probabilities[covering].sum() / after.objects[0].probabilities[~covering].sum()
    # Sweeping multiplies the odds of covering the cell by swept_occupancy / p_j: ~0.001 / psi.
    np.testing.assert_allclose(odds_after, odds_before * occupancy.swept_occupancy / p_before, rtol=1e-6)
    s = after.overlap(0).reshape(-1)[cell]
    np.testing.assert_allclose(after.occupancy.reshape(-1)[cell], s + occupancy.swept_occupancy * (1 - s), rtol=1e-12)


def test_ten_thousand_small_factors_do_not_underflow():
    grid = VoxelGrid((10_001, 1, 1), 0.01)
    occupancy = OccupancyGrid(grid, prior=0.5)
    p = np.full(10_001, 0.45)  # each factor p/psi = 0.9; 0.9**10000 underflows in linear space
    p[-1] = 0.5
    occupancy.set_probabilities(p.reshape(grid.shape))
    assert 0.9**10_000 == 0.0
    all_small = np.arange(10_000)
    one_neutral = np.arange(1, 10_001)
    posterior = fuse([ObjectBelief([all_small, one_neutral], [1, 1])], occupancy)
    ratio = occupancy.fusion_probabilities().reshape(-1)[0] / occupancy.effective_prior
    np.testing.assert_allclose(posterior.objects[0].probabilities, [ratio / (1 + ratio), 1 / (1 + ratio)], rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=5000), max_size=400), st.booleans())
def test_belief_cells_equal_numpy_unique(cells, spread):
    """ObjectBelief.cells() (a bitmap over a compact range, np.unique otherwise) is np.unique of the entries."""
    from drake_belief.belief import _sorted_unique_cells

    indices = np.asarray(cells, dtype=np.int64) * (1000 if spread else 1)
    result = _sorted_unique_cells(indices)
    np.testing.assert_array_equal(result, np.unique(indices))
    assert result.dtype == np.unique(indices).dtype
