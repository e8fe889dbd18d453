"""Dense pose beliefs: the FFT path against the direct sum over every hypothesis."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from drake_belief import (
    DensePoseBelief,
    InconsistentEvidenceError,
    InvalidGeometryError,
    InvalidHypothesesError,
    InvalidParameterError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    box_footprint,
    box_templates,
    fuse,
    fuse_dense,
    gaussian_pose_prior,
    pose_from_xyz_yaw,
    uniform_pose_prior,
)
from drake_belief.dense import valid_anchors


def explicit_hypotheses(templates, prior):
    """Every (k, a) with the shape inside the grid, by plain loops: footprints, priors, keys."""
    shape = prior.shape[1:]
    footprints, weights, keys = [], [], []
    for k in range(templates.shape[0]):
        offsets = [tuple(t) for t in np.argwhere(templates[k])]
        for a in itertools.product(*(range(n) for n in shape)):
            cells = [tuple(a[d] + t[d] for d in range(3)) for t in offsets]
            if any(c[d] >= shape[d] for c in cells for d in range(3)):
                assert prior[(k, *a)] == 0.0
                continue
            footprints.append(sorted(int(np.ravel_multi_index(c, shape)) for c in cells))
            weights.append(prior[(k, *a)])
            keys.append((k, *a))
    return footprints, np.array(weights), keys


def random_templates(rng, count, max_extent):
    templates = rng.random((count, *max_extent)) < 0.4
    for k in range(count):
        if not templates[k].any():
            templates[(k, *(int(rng.integers(0, e)) for e in max_extent))] = True
    return templates


def random_occupancy(rng, shape, prior, impossible_fraction):
    grid = VoxelGrid(shape, 0.05, origin=(-0.1, 0.2, 0.0))
    occupancy = OccupancyGrid(grid, prior=prior, swept_occupancy=0.02)
    probabilities = rng.uniform(0.02, 0.98, shape)
    kind = rng.random(shape)
    probabilities[kind < 0.25] = occupancy.effective_prior  # unobserved: at the prior
    probabilities[(kind > 0.6) & (kind < 0.65)] = 1.0  # certainly occupied
    probabilities[kind > 1.0 - impossible_fraction] = 0.0  # certainly free
    occupancy.set_probabilities(probabilities)
    occupancy.set_swept(rng.random(shape) < 0.1)
    return occupancy


@pytest.mark.parametrize("seed", range(6))
def test_fft_path_matches_the_direct_sum_over_every_hypothesis(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(5, 10, size=3))
    count = int(rng.integers(1, 4))
    templates = random_templates(rng, count, tuple(int(n) for n in rng.integers(1, 4, size=3)))
    prior = valid_anchors(templates, shape) * rng.random((count, *shape))
    prior[rng.random(prior.shape) < 0.2] = 0.0  # some anchors ruled out by the filter itself
    occupancy = random_occupancy(
        rng, shape, prior=float(rng.uniform(0.1, 0.6)), impossible_fraction=[0.0, 0.01, 0.05][seed % 3]
    )
    belief = DensePoseBelief(templates, prior, name="thing")

    dense = fuse_dense(belief, occupancy)
    footprints, weights, keys = explicit_hypotheses(templates, belief.prior)
    direct = fuse([ObjectBelief(footprints, weights, name="thing")], occupancy)

    at = tuple(np.array(keys).T)
    reference = direct.objects[0].probabilities
    assert dense.probabilities.shape == (count, *shape)
    # Relative 1e-9; below 1e-300 the direct sum's subnormal numbers are flushed to 0 by fuse_dense.
    np.testing.assert_allclose(dense.probabilities[at], reference, rtol=1e-9, atol=1e-300)
    outside = np.ones(prior.shape, dtype=bool)
    outside[at] = False
    assert np.all(dense.probabilities[outside] == 0.0)
    # Log scores: same -inf pattern (an impossible cell rules a pose out exactly), same finite values.
    direct_scores = direct.objects[0].log_scores
    finite = np.isfinite(direct_scores)
    assert np.array_equal(np.isfinite(dense.log_scores[at]), finite)
    np.testing.assert_allclose(dense.log_scores[at][finite], direct_scores[finite], rtol=1e-9, atol=1e-9)
    assert np.all(dense.log_scores[outside] == -np.inf)
    # Cell posterior: the convolution of the pose posterior with the templates.
    np.testing.assert_allclose(dense.overlap(), direct.overlap(0), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(dense.orientation_probabilities().sum(), 1.0, rtol=1e-12)
    with np.errstate(divide="ignore"):
        log_weights = np.log(direct.objects[0].belief.probabilities) + direct_scores
    peak = np.max(log_weights)
    np.testing.assert_allclose(dense.log_evidence, peak + np.log(np.exp(log_weights - peak).sum()), rtol=1e-12)


def test_weights_in_the_subnormal_range_are_flushed_to_zero():
    rng = np.random.default_rng(12)
    shape = (9, 8, 6)
    templates = random_templates(rng, 3, (2, 2, 2))
    prior = valid_anchors(templates, shape) * 1.0
    prior[1] *= 1e-306  # bin 1 lands near or below the smallest normal number after fusion
    prior[2, :2] = 0.0
    occupancy = random_occupancy(rng, shape, prior=0.3, impossible_fraction=0.02)
    belief = DensePoseBelief(templates, prior)
    dense = fuse_dense(belief, occupancy)
    footprints, weights, keys = explicit_hypotheses(templates, belief.prior)
    reference = fuse([ObjectBelief(footprints, weights)], occupancy).objects[0].probabilities
    at = tuple(np.array(keys).T)
    normal = reference >= np.finfo(np.float64).tiny * 1e3
    np.testing.assert_allclose(dense.probabilities[at][normal], reference[normal], rtol=1e-9)
    assert np.all(dense.probabilities[at][~normal] <= reference[~normal] * 2 + 1e-300)
    flushed = dense.probabilities[at][~normal]
    assert np.all((flushed == 0.0) | (flushed >= np.finfo(np.float64).tiny))  # never subnormal
    assert np.any(reference[~normal] > 0) and np.any(flushed == 0.0)


def test_cells_at_zero_rule_out_exactly_the_poses_that_cover_them():
    rng = np.random.default_rng(11)
    shape = (12, 10, 6)
    templates, _ = box_templates([0.15, 0.1, 0.1], 0.05, 4)
    belief = DensePoseBelief(templates, uniform_pose_prior(templates, shape))
    occupancy = OccupancyGrid(VoxelGrid(shape, 0.05), prior=0.2)
    probabilities = rng.uniform(0.1, 0.9, shape)
    free = rng.random(shape) < 0.03
    probabilities[free] = 0.0
    with np.errstate(divide="ignore"):
        log_odds = np.log(probabilities) - np.log1p(-probabilities)
    # A finite log-odds so low that p_j is 0 in float64 counts as certainly free too.
    tiny = (rng.random(shape) < 0.01) & ~free
    log_odds[tiny] = -1e30
    occupancy.set_log_odds(log_odds)
    posterior = fuse_dense(belief, occupancy)
    ruled_out = free | tiny
    for k in range(templates.shape[0]):
        for a in np.argwhere(valid_anchors(templates, shape)[k]):
            cells = a + belief.template_cells(k)
            covers = bool(ruled_out[tuple(cells.T)].any())
            assert (posterior.probabilities[(k, *a)] == 0.0) == covers
            assert (posterior.log_scores[(k, *a)] == -np.inf) == covers


def test_to_object_belief_is_the_explicit_hypothesis_list():
    rng = np.random.default_rng(3)
    shape = (6, 5, 4)
    templates = random_templates(rng, 2, (2, 3, 2))
    prior = valid_anchors(templates, shape) * rng.random((2, *shape))
    belief = DensePoseBelief(templates, prior)
    footprints, weights, keys = explicit_hypotheses(templates, belief.prior)
    explicit = belief.to_object_belief()
    assert explicit.labels == tuple(keys)
    assert [f.tolist() for f in explicit.footprints] == footprints
    np.testing.assert_allclose(explicit.probabilities, weights / weights.sum(), rtol=1e-14)


def test_everything_ruled_out_is_inconsistent_evidence():
    shape = (5, 4, 3)
    templates = np.ones((1, 2, 2, 2), dtype=bool)
    occupancy = OccupancyGrid(VoxelGrid(shape, 0.1))
    probabilities = np.full(shape, 0.5)
    probabilities[:, :, 1] = 0.0  # every 2-cell-high pose covers layer 1
    occupancy.set_probabilities(probabilities)
    belief = DensePoseBelief(templates, uniform_pose_prior(templates, shape), name="cube")
    with pytest.raises(InconsistentEvidenceError, match="cube"):
        fuse_dense(belief, occupancy)


@pytest.mark.parametrize("yaw_bins", [1, 6, 16])
def test_box_templates_are_box_footprints_at_the_anchor(yaw_bins):
    resolution = 0.02
    grid = VoxelGrid((40, 40, 12), resolution, origin=(-0.4, -0.4, 0.0))
    size = [0.2, 0.12, 0.12]
    templates, centers = box_templates(size, resolution, yaw_bins)
    assert templates.shape[0] == yaw_bins
    assert templates[0].sum() == 10 * 6 * 6
    anchor = np.array([9, 11, 2])
    for k, yaw in enumerate(2 * np.pi * np.arange(yaw_bins) / yaw_bins):
        centre = grid.cell_center(anchor)[0] + centers[k]
        expected = box_footprint(grid, size, pose_from_xyz_yaw(*centre, yaw))
        cells = anchor + np.argwhere(templates[k])
        assert np.array_equal(np.sort(grid.flat_index(cells)), expected), k


def test_gaussian_prior_is_zero_outside_and_peaks_at_the_mean():
    grid = VoxelGrid((20, 16, 10), 0.05)
    templates, centers = box_templates([0.2, 0.1, 0.1], 0.05, 4)
    mean = np.array([0.52, 0.4, 0.25])
    prior = gaussian_pose_prior(templates, grid, mean, 0.05, centers=centers, orientation_weights=[1, 0, 1, 0])
    assert prior.shape == (4, *grid.shape)
    np.testing.assert_allclose(prior.sum(), 1.0, rtol=1e-12)
    assert np.all(prior[~valid_anchors(templates, grid)] == 0.0)
    assert np.all(prior[1] == 0.0) and np.all(prior[3] == 0.0)
    k, *anchor = np.unravel_index(int(np.argmax(prior)), prior.shape)
    centre = grid.cell_center(anchor)[0] + centers[k]
    assert np.all(np.abs(centre - mean) <= grid.resolution / 2 + 1e-12)
    DensePoseBelief(templates, prior)  # a valid prior


def test_kept_template_spectra_give_the_same_answer(monkeypatch):
    import drake_belief._dense_kernels as dense_kernels

    rng = np.random.default_rng(6)
    shape = (10, 9, 8)
    templates = random_templates(rng, 4, (3, 2, 2))
    templates[2] = templates[0]  # two bins with one template share a correlation
    occupancy = random_occupancy(rng, shape, prior=0.4, impossible_fraction=0.02)
    belief = DensePoseBelief(templates, uniform_pose_prior(templates, shape))
    kept = [fuse_dense(belief, occupancy) for _ in range(2)]  # the second uses the kept spectra
    monkeypatch.setattr(dense_kernels, "TEMPLATE_SPECTRA_CACHE_BYTES", 0)
    fresh = fuse_dense(DensePoseBelief(templates, uniform_pose_prior(templates, shape)), occupancy)
    for posterior in kept:
        np.testing.assert_array_equal(posterior.probabilities, fresh.probabilities)
        np.testing.assert_array_equal(posterior.overlap(), fresh.overlap())
    np.testing.assert_array_equal(fresh.probabilities[0] > 0, fresh.probabilities[2] > 0)


def test_workers_do_not_change_the_answer():
    rng = np.random.default_rng(5)
    shape = (16, 12, 9)
    templates = random_templates(rng, 3, (3, 3, 2))
    occupancy = random_occupancy(rng, shape, prior=0.4, impossible_fraction=0.01)
    belief = DensePoseBelief(templates, uniform_pose_prior(templates, shape))
    one = fuse_dense(belief, occupancy, workers=1)
    two = fuse_dense(belief, occupancy, workers=2)
    np.testing.assert_allclose(two.probabilities, one.probabilities, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(two.overlap(), one.overlap(), rtol=1e-12, atol=1e-15)


# -- bad input ---------------------------------------------------------------------------------------------------
def _templates():
    return np.ones((2, 2, 1, 1), dtype=bool)


def _prior(shape=(4, 3, 2)):
    return uniform_pose_prior(_templates(), shape)


@pytest.mark.parametrize(
    ("templates", "prior", "error", "match"),
    [
        (np.zeros((0, 2, 2, 2), dtype=bool), np.zeros((0, 4, 3, 2)), InvalidHypothesesError, "K = 0"),
        (np.array([[[[True]]], [[[False]]]]), np.ones((2, 4, 3, 2)), InvalidGeometryError, r"templates\[1\] is empty"),
        (
            np.ones((2, 5, 1, 1), dtype=bool),
            np.ones((2, 4, 3, 2)),
            InvalidGeometryError,
            r"templates\[0\] spans \(5, 1, 1\) cells, larger than the grid",
        ),
        (np.ones((2, 2, 1, 1)), np.ones((2, 4, 3, 2)), InvalidGeometryError, "bool"),
        (np.ones((2, 2, 1), dtype=bool), np.ones((2, 4, 3, 2)), InvalidGeometryError, r"shape \(K, tx, ty, tz\)"),
        (_templates(), np.ones((3, 4, 3, 2)), InvalidHypothesesError, "prior must have shape"),
        (_templates(), np.ones((2, 4, 3)), InvalidHypothesesError, "prior must have shape"),
        (_templates(), -_prior(), InvalidHypothesesError, r"non-negative; got -.* at prior\[0, 0, 0, 0\]"),
        (_templates(), np.where(_prior() > 0, np.nan, 0.0), InvalidHypothesesError, "finite; got nan"),
        (_templates(), np.where(_prior() > 0, np.inf, 0.0), InvalidHypothesesError, "finite; got inf"),
        (_templates(), np.zeros((2, 4, 3, 2)), InvalidHypothesesError, "all zero"),
        (_templates(), np.ones((2, 4, 3, 2)), InvalidHypothesesError, r"prior\[0, 3, 0, 0\] .* would leave the grid"),
        (_templates(), "prior", InvalidHypothesesError, "prior must be an array of numbers"),
    ],
)
def test_bad_dense_beliefs_raise_specific_errors(templates, prior, error, match):
    with pytest.raises(error, match=match):
        DensePoseBelief(templates, prior)


def test_bad_labels_grid_and_workers():
    with pytest.raises(InvalidHypothesesError, match="labels has 1 entries for 2 orientation bins"):
        DensePoseBelief(_templates(), _prior(), labels=["only one"])
    belief = DensePoseBelief(_templates(), _prior(), name="bar")
    with pytest.raises(InvalidParameterError, match=r"'bar' has prior over a grid of shape \(4, 3, 2\)"):
        fuse_dense(belief, OccupancyGrid(VoxelGrid((4, 3, 3), 0.1)))
    occupancy = OccupancyGrid(VoxelGrid((4, 3, 2), 0.1))
    for workers in (0, 1.5, True):
        with pytest.raises(InvalidParameterError, match="workers"):
            fuse_dense(belief, occupancy, workers=workers)
    with pytest.raises(TypeError, match="DensePoseBelief"):
        fuse_dense(belief.to_object_belief(), occupancy)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"size": [0.1, -0.1, 0.1]}, "box size"),
        ({"resolution": 0.0}, "resolution"),
        ({"yaws": 0}, "yaws"),
        ({"yaws": [np.nan]}, "yaws"),
        ({"size": [0.001, 0.001, 0.001], "resolution": 0.1}, "covers no cell"),
    ],
)
def test_bad_box_templates(kwargs, match):
    arguments = {"size": [0.1, 0.1, 0.1], "resolution": 0.05, "yaws": 4} | kwargs
    with pytest.raises(InvalidGeometryError, match=match):
        box_templates(**arguments)


def test_bad_gaussian_prior():
    grid = VoxelGrid((6, 6, 6), 0.1)
    templates = _templates()
    with pytest.raises(InvalidParameterError, match="stddev"):
        gaussian_pose_prior(templates, grid, [0.3, 0.3, 0.3], 0.0)
    with pytest.raises(InvalidParameterError, match="mean"):
        gaussian_pose_prior(templates, grid, [0.3, 0.3], 0.1)
    with pytest.raises(InvalidParameterError, match="orientation_weights"):
        gaussian_pose_prior(templates, grid, [0.3, 0.3, 0.3], 0.1, orientation_weights=[0, 0])
    with pytest.raises(InvalidParameterError, match="centers"):
        gaussian_pose_prior(templates, grid, [0.3, 0.3, 0.3], 0.1, centers=np.zeros((3, 3)))


def test_reprs_name_the_object_and_its_best_pose():
    templates = np.ones((2, 2, 1, 1), dtype=bool)
    belief = DensePoseBelief(templates, uniform_pose_prior(templates, (4, 3, 2)), name="bar", labels=["0", "pi"])
    occupancy = OccupancyGrid(VoxelGrid((4, 3, 2), 0.1))
    assert "bar" in repr(belief) and "orientations=2" in repr(belief)
    posterior = fuse_dense(belief, occupancy)
    assert "bar" in repr(posterior) and "anchor" in repr(posterior)
    assert posterior.labels == ("0", "pi") and posterior.name == "bar"
    np.testing.assert_allclose(posterior.orientation_probabilities(), [0.5, 0.5], rtol=1e-12)
