"""The adapted proposals of :mod:`drake_belief.sampling` (private): per-axis histograms on the weighted
draws' principal axes, adaptive tempering, and the pooled batches of a set with their balance-heuristic density.

:mod:`drake_belief.sampling`'s module docstring says what each step does and why; ``options`` below is its
``SamplingOptions``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from drake_belief.hypotheses import voxelise_boxes
from drake_belief.poses import pose_to_matrix, wrap_angle
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "ADAPTATION_DRAWS",
    "ADAPTATION_OVERSAMPLING",
    "AXIS_BINS",
    "AXIS_FLOOR",
    "AxisProposal",
    "HEAVY_SHARE",
    "KERNEL_SD",
    "MAX_KERNELS",
    "MIN_SPREAD",
    "NEW_KERNELS",
    "POOLED_STAGES",
    "UNIT_EDGES",
    "UNIT_FLOOR",
    "adapt",
    "axis_fit",
    "draw_mixture",
    "effective_sample_size",
    "ess_of_logs",
    "final_set",
    "pose_footprints",
    "from_normals",
    "group_scores",
    "joined_footprints",
    "kernel_log_density",
    "least_type_ess",
    "log_gaussian",
    "mixture_log_density",
    "pooled_log_density",
    "stratified_normals",
    "whiten",
]


def effective_sample_size(weights: np.typing.ArrayLike) -> float:
    """Kish's effective sample size (sum w)^2 / sum w^2 of non-negative weights (0 when they are all 0)."""
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    square = float(np.dot(w, w))
    return 0.0 if square <= 0.0 else float(w.sum()) ** 2 / square


def ess_of_logs(log_weights: np.ndarray) -> float:
    peak = float(np.max(log_weights))
    if peak == -np.inf:
        return 0.0
    return effective_sample_size(np.exp(log_weights - peak))


def stratified_normals(rng: np.random.Generator, count: int) -> np.ndarray:
    """(count, 4) standard normals stratified per axis: a Latin hypercube mapped through the normal quantile."""
    strata = np.stack([rng.permutation(count) for _ in range(4)], axis=1)
    return ndtri((strata + rng.random((count, 4))) / count)


def log_gaussian(draws: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """log N(u; mean, covariance) of each row, the yaw difference wrapped to its nearest image."""
    factor = np.linalg.cholesky(covariance)
    difference = draws - mean
    difference[:, 3] = wrap_angle(difference[:, 3])
    whitened = np.linalg.solve(factor, difference.T)
    log_det = 2.0 * float(np.log(np.diag(factor)).sum())
    return -0.5 * (np.einsum("ij,ij->j", whitened, whitened) + log_det + 4.0 * math.log(2.0 * math.pi))


def from_normals(normals: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    return mean + normals @ np.linalg.cholesky(covariance).T


def pose_footprints(grid: VoxelGrid, parts, draws: np.ndarray, cache=None):
    poses = draws.copy()
    poses[:, 3] = wrap_angle(poses[:, 3])
    matrices = pose_to_matrix(poses)
    indices, offsets = voxelise_boxes(grid, parts, matrices, cache)
    return poses, matrices, indices, offsets


AXIS_BINS = 80  # the bins of each whitened axis's histogram (0.2 of its weighted standard deviation wide)
AXIS_FLOOR = 0.1  # the share of each axis's mass spread evenly over its bins


@dataclass(frozen=True)
class AxisProposal:
    """A product of piecewise-constant densities over rotated axes y = (z - centre) @ basis of the whitened
    pose z = L^-1 (u - mu) (``basis`` orthonormal, so the density of z is the product's: no Jacobian)."""

    centre: np.ndarray  # (4,): the axes' origin in z
    basis: np.ndarray  # (4, 4): orthonormal columns, the axes' directions in z
    edges: np.ndarray  # (4, bins + 1): each axis's bin edges, increasing
    masses: np.ndarray  # (4, bins): each axis's bin probabilities

    def log_density(self, z: np.ndarray) -> np.ndarray:
        """log q_z(z) (-inf outside the bins)."""
        y = (z - self.centre) @ self.basis
        result = np.zeros(z.shape[0])
        for axis in range(4):
            edges = self.edges[axis]
            widths = np.diff(edges)
            bins = np.searchsorted(edges, y[:, axis], side="right") - 1
            inside = (bins >= 0) & (bins < widths.shape[0])
            values = np.full(z.shape[0], -np.inf)
            with np.errstate(divide="ignore"):
                values[inside] = np.log(self.masses[axis, bins[inside]] / widths[bins[inside]])
            result += values
        return result

    def draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """(count, 4) draws of z, stratified per rotated axis (inverse CDF of a Latin hypercube)."""
        y = np.empty((count, 4))
        for axis in range(4):
            edges = self.edges[axis]
            uniforms = (rng.permutation(count) + rng.random(count)) / count
            cumulative = np.concatenate([[0.0], np.cumsum(self.masses[axis])])
            cumulative /= cumulative[-1]
            bins = np.clip(np.searchsorted(cumulative, uniforms, side="right") - 1, 0, self.masses.shape[1] - 1)
            within = (uniforms - cumulative[bins]) / np.maximum(cumulative[bins + 1] - cumulative[bins], 1e-300)
            y[:, axis] = edges[bins] + np.clip(within, 0.0, 1.0) * (edges[bins + 1] - edges[bins])
        return self.centre + y @ self.basis.T


def whiten(draws: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    difference = draws - mean
    difference[:, 3] = wrap_angle(difference[:, 3])
    return np.linalg.solve(np.linalg.cholesky(covariance), difference.T).T


UNIT_EDGES = np.linspace(-8.0, 8.0, AXIS_BINS + 1)  # bins over +-8 of an axis's weighted standard deviations
UNIT_FLOOR = np.diff(ndtr(UNIT_EDGES)) / np.diff(ndtr(UNIT_EDGES)).sum()  # a standard normal's bin masses
MIN_SPREAD = 1e-3  # the least standard deviation of a fitted axis, in the filter's standard deviations


def axis_fit(z: np.ndarray, log_weights: np.ndarray) -> AxisProposal:
    """The weighted draws' principal axes (eigenvectors of their weighted covariance in z) and, on each, a
    weighted histogram of ``AXIS_BINS`` bins over the weighted mean +- 8 weighted standard deviations (at
    least ``MIN_SPREAD``), with ``AXIS_FLOOR`` of the mass as a normal's of that mean and spread."""
    weights = np.exp(log_weights - np.max(log_weights))
    weights /= weights.sum()
    centre = weights @ z
    difference = z - centre
    covariance = difference.T @ (difference * weights[:, None])
    _, basis = np.linalg.eigh(0.5 * (covariance + covariance.T))
    y = difference @ basis
    edges = np.empty((4, AXIS_BINS + 1))
    masses = np.empty((4, AXIS_BINS))
    for axis in range(4):
        spread = max(float(np.sqrt(weights @ y[:, axis] ** 2)), MIN_SPREAD)
        edges[axis] = spread * UNIT_EDGES
        counts = np.histogram(y[:, axis], bins=edges[axis], weights=weights)[0]
        masses[axis] = (1.0 - AXIS_FLOOR) * counts / max(float(counts.sum()), 1e-300) + AXIS_FLOOR * UNIT_FLOOR
    return AxisProposal(centre, basis, edges, masses)


def group_scores(grid, parts_list, log_mix, draws, ratios, caches=None):
    """log of the group's mixture likelihood sum_t P(t | group) L_t(u) at each draw, the types' footprints
    and each type's log L_t(u)."""
    footprints = []
    per_type = []
    total = None
    for k, parts in enumerate(parts_list):
        prints = pose_footprints(grid, parts, draws, None if caches is None else caches[k])
        footprints.append(prints)
        scores = ratios.sums(prints[2], prints[3])
        per_type.append(scores)
        term = log_mix[k] + scores
        total = term if total is None else np.logaddexp(total, term)
    assert total is not None  # a group has a type
    return total, footprints, per_type


POOLED_STAGES = 4  # a fit at full likelihood pools the draws of at most this many stages at full likelihood


def adapt(grid, parts_list, log_mix, ratios, mean, covariance, rng, count, options):
    """Adaptive tempering (see the module docstring): the fitted axis proposal whose draws had the largest
    ESS under the full likelihood, or None."""
    target = options.min_ess_fraction * count
    draws = from_normals(stratified_normals(rng, count), mean, covariance)
    log_prior = log_gaussian(draws, mean, covariance)
    log_proposal = log_prior
    scores, _, _ = group_scores(grid, parts_list, log_mix, draws, ratios)
    if not np.isfinite(scores).any():  # every draw covers a cell known to be free: nothing to adapt to
        return None
    beta = 0.0
    fit = best = None
    best_ess = -1.0
    pool: list[tuple[np.ndarray, np.ndarray]] = []  # (z, log weight) of stages at full likelihood
    defensive = max(1, int(round(options.defensive_fraction * count)))
    for _ in range(options.max_stages):
        base = log_prior - log_proposal
        ess = ess_of_logs(base + scores)
        if fit is not None and ess > best_ess:  # the quality of the fit these draws came from
            best, best_ess = fit, ess
        if beta >= 1.0 and ess >= target:
            break
        if ess >= target:
            beta = 1.0
        else:
            # A fit that missed its target (the draws' ESS at this beta is below it) still moves on: the stage
            # keeps half of the ESS it has, as sequential Monte Carlo's conditional-ESS rule does.
            here = ess_of_logs(base + np.where(np.isfinite(scores), beta * scores, -np.inf))
            stage_target = min(target, 0.5 * here)
            low, high = beta, 1.0
            for _ in range(30):
                middle = 0.5 * (low + high)
                if ess_of_logs(base + middle * scores) >= stage_target:
                    low = middle
                else:
                    high = middle
            beta = max(low, beta + 1e-3 * (1.0 - beta))
        z = whiten(draws, mean, covariance)
        if beta >= 1.0:
            pool = [*pool[1 - POOLED_STAGES :], (z, base + scores)]
            fit = axis_fit(np.concatenate([p[0] for p in pool]), np.concatenate([p[1] for p in pool]))
        else:
            fit = axis_fit(z, base + np.where(np.isfinite(scores), beta * scores, -np.inf))
        draws, log_proposal = draw_mixture(rng, count, defensive, fit, mean, covariance)
        log_prior = log_gaussian(draws, mean, covariance)
        scores, _, _ = group_scores(grid, parts_list, log_mix, draws, ratios)
    else:
        ess = ess_of_logs(log_prior - log_proposal + scores)
        if fit is not None and ess > best_ess:
            best = fit
    return best


def draw_mixture(rng, count, defensive, fit: AxisProposal, mean, covariance):
    """``count`` stratified draws of (1 - f) fit + f N(mean, covariance), ``defensive`` of them from the
    second component (a deterministic allocation), and log q of each under the whole mixture."""
    factor = np.linalg.cholesky(covariance)
    z = np.concatenate([fit.draw(rng, count - defensive), stratified_normals(rng, defensive)])
    draws = mean + z @ factor.T
    return draws, mixture_log_density(draws, fit, defensive / count, mean, covariance)


def mixture_log_density(draws, fit: AxisProposal, fraction: float, mean, covariance) -> np.ndarray:
    """log of (1 - fraction) fit + fraction N(mean, covariance) at ``draws`` (fit's density taken to pose units)."""
    log_jacobian = float(np.log(np.diag(np.linalg.cholesky(covariance))).sum())
    log_fit = fit.log_density(whiten(draws, mean, covariance)) - log_jacobian
    return np.logaddexp(
        (math.log(1.0 - fraction) if fraction < 1.0 else -np.inf) + log_fit,
        math.log(fraction) + log_gaussian(draws, mean, covariance),
    )


def least_type_ess(log_w: np.ndarray, log_mix: np.ndarray, per_type: list[np.ndarray], min_mass: float) -> float:
    """The least ESS, over the group's types holding at least ``min_mass`` of the group's posterior, of the
    type's posterior weights w(u) L_t(u) (the mixture's when no type holds that much)."""
    terms = [log_mix[k] + log_w + scores for k, scores in enumerate(per_type)]
    peak = max(float(np.max(t)) for t in terms)
    if peak == -np.inf:
        return 0.0
    masses = np.array([float(np.exp(t - peak).sum()) for t in terms])
    masses /= masses.sum()
    sizes = [ess_of_logs(t) for t, m in zip(terms, masses) if m >= min_mass]
    return min(sizes) if sizes else ess_of_logs(np.logaddexp.reduce(np.stack(terms), axis=0))


# The adaptation's stages draw max(ADAPTATION_DRAWS, ADAPTATION_OVERSAMPLING * N): enough for the histograms
# (80 bins per axis) whatever N, and no more than twice the set's own draws where N is large.
ADAPTATION_DRAWS = 512
ADAPTATION_OVERSAMPLING = 2


KERNEL_SD = 0.3  # the Gaussian kernels at heavy draws: their standard deviation per whitened axis
HEAVY_SHARE = 0.02  # a draw holding at least this share of the pooled posterior weight gets a kernel
NEW_KERNELS = 8  # at most this many kernels join per batch (the heaviest draws), ...
MAX_KERNELS = 16  # ... and at most this many in all (the latest kept)


def kernel_log_density(z: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """log of the equal mixture of N(centre, KERNEL_SD^2 I) over ``centres`` at each whitened row of ``z``."""
    squares = ((z[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    peak = (-0.5 * squares / KERNEL_SD**2).max(axis=1)
    total = np.exp(-0.5 * squares / KERNEL_SD**2 - peak[:, None]).sum(axis=1)
    return peak + np.log(total / centres.shape[0]) - 4.0 * math.log(KERNEL_SD) - 2.0 * math.log(2.0 * math.pi)


def final_set(grid, parts_list, log_mix, ratios, mean, covariance, rng, fit, num_samples, options):
    """The set of an adapted proposal (step 3 of the module docstring): batches of ``num_samples`` stratified
    draws, pooled, until each type that holds at least ``redraw_min_mass`` of the group's posterior has an ESS
    of at least ``redraw_ess_fraction * num_samples`` in the pool, or the pool holds ``max_sample_factor``
    batches. The first batch draws ``fit`` (with the filter's Gaussian); each later one draws it for half its
    samples and, for the other half, Gaussian kernels at the pool's heavy draws; every draw is weighed by the
    equal mixture of the batches' proposals (the balance heuristic). Returns (draws, log q, log prior, the
    types' footprints)."""
    floor = options.redraw_ess_fraction * num_samples
    defensive = max(1, int(round(options.defensive_fraction * num_samples)))
    factor = np.linalg.cholesky(covariance)
    batches = []
    kernels: list[np.ndarray | None] = []  # per batch: its kernels' centres (None: the fit alone)
    centres = None
    while True:
        if centres is None:
            drawn, _ = draw_mixture(rng, num_samples, defensive, fit, mean, covariance)
        else:
            half = num_samples // 2
            from_fit, _ = draw_mixture(rng, num_samples - half, defensive, fit, mean, covariance)
            z = centres[np.arange(half) % centres.shape[0]] + KERNEL_SD * rng.standard_normal((half, 4))
            drawn = np.concatenate([from_fit, mean + z @ factor.T])
        kernels.append(centres)
        log_prior = log_gaussian(drawn, mean, covariance)
        mixture_scores, prints, type_scores = group_scores(grid, parts_list, log_mix, drawn, ratios)
        batches.append((drawn, log_prior, prints, type_scores, mixture_scores))
        pooled = np.concatenate([b[0] for b in batches])
        log_q = pooled_log_density(pooled, fit, kernels, defensive / num_samples, mean, covariance)
        log_w = np.concatenate([b[1] for b in batches]) - log_q
        scores = [np.concatenate([b[3][k] for b in batches]) for k in range(len(parts_list))]
        least = least_type_ess(log_w, log_mix, scores, options.redraw_min_mass)
        if least >= floor or len(batches) >= options.max_sample_factor:
            break
        # The pool's heaviest draws found mass the proposal gives little density to: kernels there.
        log_posterior = log_w + np.concatenate([b[4] for b in batches])
        posterior = np.exp(log_posterior - np.max(log_posterior))
        posterior /= posterior.sum()
        heavy = np.flatnonzero(posterior >= HEAVY_SHARE)
        heavy = heavy[np.argsort(-posterior[heavy], kind="stable")][:NEW_KERNELS]
        if heavy.size:
            new = whiten(pooled[heavy], mean, covariance)
            centres = new if centres is None else np.concatenate([centres, new])[-MAX_KERNELS:]
    if len(batches) == 1:
        return drawn, log_q, log_prior, prints
    footprints = [joined_footprints([b[2][k] for b in batches]) for k in range(len(parts_list))]
    return pooled, log_q, np.concatenate([b[1] for b in batches]), footprints


def pooled_log_density(draws, fit: AxisProposal, kernels: list, fraction: float, mean, covariance) -> np.ndarray:
    """log of the equal mixture of the batches' proposals at ``draws``: the fit's mixture (with the filter's
    Gaussian, ``fraction``) for a batch without kernels, half that and half its kernels' mixture otherwise."""
    log_fit = mixture_log_density(draws, fit, fraction, mean, covariance)
    z = None
    terms = []
    for centres in kernels:
        if centres is None:
            terms.append(log_fit)
            continue
        z = whiten(draws, mean, covariance) if z is None else z
        log_kernels = kernel_log_density(z, centres) - float(np.log(np.diag(np.linalg.cholesky(covariance))).sum())
        terms.append(np.logaddexp(log_fit, log_kernels) + math.log(0.5))
    stacked = np.stack(terms)
    peak = stacked.max(axis=0)
    with np.errstate(invalid="ignore"):
        return peak + np.log(np.exp(stacked - peak).sum(axis=0) / len(terms))


def joined_footprints(parts: list[tuple]) -> tuple:
    """One (poses, matrices, indices, offsets) of several, in order (the offsets shifted to the joined indices)."""
    offsets = [parts[0][3]]
    shift = parts[0][3][-1]
    for part in parts[1:]:
        offsets.append(part[3][1:] + shift)
        shift += part[3][-1]
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] for p in parts]),
        np.concatenate(offsets),
    )
