"""Pose-sample sets (drake_belief.sampling): adapted proposals stay exact, kept sets re-weighted, ESS reported."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from drake_belief import InvalidParameterError, OccupancyGrid, VoxelGrid, fuse
from drake_belief.footprints import box_footprint
from drake_belief.hypotheses import sample_objects
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.poses import pose_to_matrix
from drake_belief.sampling import (
    SamplingOptions,
    draw_sample_set,
    effective_sample_size,
    reweighted,
    sample_set_seed,
)

GRID = VoxelGrid((16, 12, 8), 0.02, (0.0, 0.0, 0.0))
CAR = (0.06, 0.04, 0.04)
MEAN = np.array([0.15, 0.12, 0.026, 0.0])  # the top at 4.6 cm: the 4-6 cm layer's centres are 2 sigma up
STD = np.array([0.003, 0.003, 0.002, 0.02])


def spec():
    one = ObjectType("one", (BoxPart(CAR),))
    two = ObjectType("two", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.08, 0.0, 0.0, 0.0]))))
    return ObjectSpec("train", (one, two), (0.5, 0.5))


def gaussians(mean=MEAN, std=STD):
    return np.array([0.5, 0.5]), np.tile(mean, (2, 1)), np.tile(np.diag(np.asarray(std) ** 2), (2, 1, 1))


def tail_evidence():
    """Hits in a cell layer that only samples 2 sigma high cover, free cells around the car: a tail posterior."""
    occupancy = OccupancyGrid(GRID, prior=0.5)
    p = np.full(GRID.shape, 0.5)
    top = box_footprint(GRID, (CAR[0], CAR[1], 0.004), pose_to_matrix([*MEAN[:2], 0.05, 0.0]))
    p.reshape(-1)[top] = 0.97
    occupancy.set_probabilities(p, np.ones(GRID.shape, dtype=bool))
    return occupancy


def summary(belief, probabilities):
    """P(type 1), the mean pose z and the posterior of every cell being covered."""
    types = belief.types
    z = belief.poses[:, 2, 3]
    covered = np.zeros(GRID.num_cells)
    for h in range(belief.num_hypotheses):
        covered[belief.footprint(h)] += probabilities[h]
    return float(probabilities[types == 1].sum()), float(probabilities @ z), covered


@functools.cache
def plain_reference():
    """``summary`` of 40 000 plain samples per type of the filter's Gaussian fused with the tail evidence
    (obviously correct, slow): computed once for the tests that compare with it."""
    probabilities, means, covariances = gaussians()
    reference = sample_objects([spec()], [probabilities], [means], [covariances], GRID, 40_000, 1)[0].belief
    return summary(reference, fuse([reference], tail_evidence()).objects[0].probabilities)


def test_adapted_samples_agree_with_a_large_plain_monte_carlo_and_are_more_representative():
    occupancy = tail_evidence()
    probabilities, means, covariances = gaussians()
    ref_two, ref_z, ref_cells = plain_reference()
    plain_ess, adapted_ess, estimates = [], [], []
    for seed in range(8):
        plain = draw_sample_set(spec(), probabilities, means, covariances, GRID, 64, seed, occupancy=None)
        adapted = draw_sample_set(spec(), probabilities, means, covariances, GRID, 64, seed, occupancy=occupancy)
        assert adapted.adapted.all() and not plain.adapted.any()
        for drawn, sink in ((plain, plain_ess), (adapted, adapted_ess)):
            posterior = fuse([drawn.sampled.belief], occupancy).objects[0]
            sink.append(posterior.type_effective_sample_sizes[0])
        estimates.append(
            summary(adapted.sampled.belief, fuse([adapted.sampled.belief], occupancy).objects[0].probabilities)
        )
    assert np.mean(adapted_ess) > 2 * np.mean(plain_ess)
    two = np.mean([e[0] for e in estimates])
    z = np.mean([e[1] for e in estimates])
    cells = np.mean([e[2] for e in estimates], axis=0)
    assert two == pytest.approx(ref_two, abs=0.02)  # types share the engine's evidence: about 1/2
    assert z == pytest.approx(ref_z, abs=0.0005)  # 0.5 mm, a quarter of the filter's sigma
    assert np.max(np.abs(cells - ref_cells)) < 0.05


def test_without_evidence_the_set_is_the_filter_stratified():
    probabilities, means, covariances = gaussians()
    drawn = draw_sample_set(spec(), probabilities, means, covariances, GRID, 32, 3, occupancy=OccupancyGrid(GRID))
    assert not drawn.adapted.any()
    np.testing.assert_allclose(drawn.sampled.belief.probabilities, 1 / 64)
    np.testing.assert_array_equal(drawn.draws[:32], drawn.draws[32:])  # the types share their draws
    # Stratified per axis: each of 32 equal-probability strata of every whitened axis holds one draw.
    from scipy.special import ndtr

    strata = np.floor(ndtr((drawn.draws[:32] - MEAN) / STD) * 32)
    for axis in range(4):
        assert sorted(strata[:, axis].tolist()) == list(range(32))


def test_equal_gaussians_give_equal_sets_and_the_seed_matters():
    occupancy = tail_evidence()
    args = gaussians()
    first = draw_sample_set(spec(), *args, GRID, 32, sample_set_seed(0, 0, *args), occupancy=occupancy)
    again = draw_sample_set(
        spec(), *args, GRID, 32, sample_set_seed(0, 0, *[a.copy() for a in args]), occupancy=occupancy
    )
    np.testing.assert_array_equal(first.draws, again.draws)
    np.testing.assert_array_equal(first.sampled.belief.probabilities, again.sampled.belief.probabilities)
    other = draw_sample_set(spec(), *args, GRID, 32, sample_set_seed(1, 0, *args), occupancy=occupancy)
    assert not np.array_equal(first.draws, other.draws)
    moved = gaussians(MEAN + [1e-4, 0, 0, 0])
    shifted = draw_sample_set(spec(), *moved, GRID, 32, sample_set_seed(0, 0, *moved), occupancy=occupancy)
    assert not np.array_equal(first.draws, shifted.draws)


def log_gaussian(u, mean, std):
    d = (u - mean) / std
    return -0.5 * (d * d).sum(axis=1)


def test_a_kept_set_is_reweighted_to_the_new_gaussian_exactly():
    occupancy = tail_evidence()
    args = gaussians()
    drawn = draw_sample_set(spec(), *args, GRID, 32, 5, occupancy=occupancy)
    new_mean = MEAN + 0.3 * STD * np.array([1, -1, 1, 0])
    new = gaussians(new_mean, STD * 1.1)
    options = SamplingOptions()
    assert not options.moved(drawn, *new)
    kept = reweighted(drawn, np.array([0.3, 0.7]), new[1], new[2])
    np.testing.assert_array_equal(kept.poses, drawn.sampled.poses)
    np.testing.assert_array_equal(kept.belief.footprint_indices, drawn.sampled.belief.footprint_indices)
    # Reference: P'(t) N(u; mu', P') / q(u), normalised per type, written out.
    for t, mass in ((0, 0.3), (1, 0.7)):
        rows = drawn.sampled.belief.types == t
        log_w = log_gaussian(drawn.draws[rows], new_mean, STD * 1.1) - drawn.log_proposal[rows]
        w = np.exp(log_w - log_w.max())
        np.testing.assert_allclose(kept.belief.probabilities[rows], mass * w / w.sum(), rtol=1e-9)
    assert options.moved(drawn, *gaussians(MEAN + 1.2 * STD * np.array([1, 0, 0, 0])))  # mean beyond 1 sigma
    assert options.moved(drawn, *gaussians(MEAN, STD * 1.3))  # variance ratio 1.69 > 1.5
    assert options.moved(drawn, np.array([1.0, 0.0]), args[1], args[2])  # a type lost its mass
    with pytest.raises(InvalidParameterError, match="no samples of types"):
        reweighted(draw_sample_set(spec(), np.array([1.0, 0.0]), args[1], args[2], GRID, 8, 0), *args)


def test_effective_sample_sizes_of_the_posterior():
    occupancy = tail_evidence()
    args = gaussians()
    drawn = draw_sample_set(spec(), *args, GRID, 32, 2, occupancy=occupancy)
    posterior = fuse([drawn.sampled.belief], occupancy)
    p = posterior.objects[0].probabilities
    types = drawn.sampled.belief.types
    assert posterior.objects[0].effective_sample_size == pytest.approx(1 / np.sum(p**2))
    per_type = posterior.objects[0].type_effective_sample_sizes
    for t in range(2):
        w = p[types == t]
        assert per_type[t] == pytest.approx(w.sum() ** 2 / np.sum(w**2))
    assert posterior.object_effective_sample_sizes() == [pytest.approx(1 / np.sum(p**2))]
    assert effective_sample_size(np.zeros(3)) == 0.0 and effective_sample_size(np.ones(5)) == pytest.approx(5)


@pytest.mark.parametrize(
    "field, value",
    [
        ("min_ess_fraction", 0.0),
        ("defensive_fraction", 1.5),
        ("max_stages", -1),
        ("redraw_mean_mahalanobis", -0.1),
        ("redraw_covariance_ratio", 0.9),
        ("max_sample_factor", 0),
        ("max_sample_factor", 2.0),
    ],
)
def test_bad_sampling_options_are_refused_by_name(field, value):
    with pytest.raises(InvalidParameterError, match=field):
        SamplingOptions(**{field: value})


def test_the_adapted_proposal_draws_from_the_density_it_reports():
    """The fitted proposal (a product of histograms on the weighted draws' principal axes, here rotated by a
    strong correlation) integrates to one and its draws follow its density (against a slow binned count)."""
    from drake_belief._proposal import axis_fit  # the proposal is internal; its two halves must agree

    rng = np.random.default_rng(3)
    mixing = np.array([[1.0, 0.0, 0.0, 0.0], [0.9, 0.4, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0], [0.3, 0.0, 0.0, 1.2]])
    z = rng.standard_normal((4000, 4)) @ mixing.T + np.array([2.0, -1.0, 0.5, 0.0])
    fit = axis_fit(z, np.where(z[:, 0] > 2.0, 0.0, -2.0))  # a step in the weights
    assert np.allclose(fit.basis.T @ fit.basis, np.eye(4), atol=1e-12)
    assert not np.allclose(np.abs(fit.basis), np.eye(4), atol=0.1)  # the axes follow the correlation
    # E_q[g / q] = 1 for a normalised density g (a standard normal centred on the fit): q integrates g.
    draws = fit.draw(rng, 200_000)
    log_g = -0.5 * ((draws - fit.centre) ** 2).sum(axis=1) - 2.0 * np.log(2.0 * np.pi)
    ratio = np.exp(log_g - fit.log_density(draws))
    assert abs(ratio.mean() - 1.0) < 5.0 * ratio.std() / np.sqrt(ratio.size)
    # The draws' share in a box equals the density's integral over it (midpoint sum on a fine grid).
    lows, highs = fit.centre - 0.5, fit.centre + 0.5
    inside = np.all((draws >= lows) & (draws < highs), axis=1).mean()
    axes = [np.linspace(lo, hi, 13)[:-1] + 0.5 / 12 for lo, hi in zip(lows, highs)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)
    integral = float(np.exp(fit.log_density(points)).sum() * (1.0 / 12) ** 4)
    assert abs(inside - integral) < 0.1 * integral + 3e-3


def test_a_set_that_n_draws_cannot_represent_grows_and_stays_consistent():
    """With an ESS floor that one draw of N cannot reach (redraw_ess_fraction 0.9), the adapted set grows to
    2 N and 4 N samples per type (max_sample_factor 4) and reaches it; capped at 1 it keeps N; the grown
    set's estimate agrees with 40 000 plain samples; the redraw test counts the floor in the N asked for."""
    occupancy = tail_evidence()
    probabilities, means, covariances = gaussians()
    ref_two, ref_z, _ = plain_reference()
    grown_estimates = []
    for seed in range(4):
        sizes = {}
        for factor in (1, 4):
            options = SamplingOptions(redraw_ess_fraction=0.9, max_sample_factor=factor)
            drawn = draw_sample_set(
                spec(), probabilities, means, covariances, GRID, 64, seed, occupancy=occupancy, options=options
            )
            belief = drawn.sampled.belief
            counts = np.bincount(belief.types, minlength=2)
            assert counts[0] == counts[1] and drawn.draws.shape[0] == belief.num_hypotheses
            assert len(belief.labels) == belief.num_hypotheses and belief.labels[-1] == (1, counts[1] - 1)
            posterior = fuse([belief], occupancy).objects[0]
            sizes[factor] = (counts[0], posterior.type_effective_sample_sizes)
            if factor == 4:
                grown_estimates.append(summary(belief, posterior.probabilities))
                reached = posterior.type_effective_sample_sizes.min() >= 0.9 * 64
                assert reached or counts[0] == 256  # it stops growing once the floor is reached
                assert options.unrepresentative(drawn.sampled, occupancy, num_samples=64) == (not reached)
        assert sizes[1][0] == 64 and sizes[1][1].min() < 0.9 * 64  # one draw of N falls short of the floor
        assert sizes[4][0] in (128, 192, 256) and sizes[4][1].min() > sizes[1][1].min()
    assert np.mean([e[0] for e in grown_estimates]) == pytest.approx(ref_two, abs=0.02)
    assert np.mean([e[1] for e in grown_estimates]) == pytest.approx(ref_z, abs=0.0005)


def test_pooled_batches_are_weighed_by_the_density_they_were_drawn_from():
    """The balance heuristic's density (the equal mixture of the batches' proposals: the fit with the filter's
    Gaussian, then half that and half kernels at heavy draws) integrates to one over draws made batch by batch."""
    from drake_belief._proposal import KERNEL_SD, axis_fit, draw_mixture, pooled_log_density

    rng = np.random.default_rng(5)
    mean, covariance = np.array([0.1, 0.2, 0.03, 0.4]), np.diag([0.01, 0.02, 0.005, 0.3]) ** 2
    z = rng.standard_normal((3000, 4)) * 0.6 + np.array([1.0, 0.0, -0.5, 0.2])
    fit = axis_fit(z, np.zeros(3000))
    centres = np.array([[2.5, 0.0, 0.0, -3.0], [0.0, 1.0, 1.0, 0.0]])
    count, defensive = 40_000, 4_000
    first, _ = draw_mixture(rng, count, defensive, fit, mean, covariance)
    half, _ = draw_mixture(rng, count // 2, defensive // 2, fit, mean, covariance)
    factor = np.linalg.cholesky(covariance)
    kernel_z = centres[np.arange(count // 2) % 2] + KERNEL_SD * rng.standard_normal((count // 2, 4))
    draws = np.concatenate([first, half, mean + kernel_z @ factor.T])
    log_q = pooled_log_density(draws, fit, [None, centres], defensive / count, mean, covariance)
    # g: a normalised Gaussian in pose units that reaches both the fit and the kernels.
    spread = covariance * 4.0
    log_g = -0.5 * np.einsum("ij,ij->i", (draws - mean) @ np.linalg.inv(spread), draws - mean) - 0.5 * np.log(
        np.linalg.det(2.0 * np.pi * spread)
    )
    ratio = np.exp(log_g - log_q)
    assert abs(ratio.mean() - 1.0) < 5.0 * ratio.std() / np.sqrt(ratio.size)
