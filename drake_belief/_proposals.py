"""The proposals of :mod:`drake_belief.sampling`: stratified normals, per-axis histogram proposals, tempering.

Everything here works in the coordinates the filter's Gaussian whitens
(z = L^-1 (u - mu), P = L L^T, the yaw difference wrapped to its nearest
image): :class:`AxisProposal` is a product over the four whitened axes of
piecewise-constant densities, :func:`axis_fit` fits one to weighted draws,
:func:`adapt` finds one by adaptive tempering and :func:`draw_mixture` draws
the defensive mixture with the filter's Gaussian. :func:`group_scores` gives
the grid's log-likelihood of draws for a group of types sharing a Gaussian.
:func:`grown_pool` draws the pool a set is resampled from: a first batch of
the tempered proposal, then batches of :class:`KernelProposal` mixtures
(:func:`kernel_fit`) until the pool is large enough, every draw weighed by the
balance heuristic over the batches (docs/design.md, "Representative samples").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from drake_belief._fusion_kernels import cell_log_ratios_kernel, footprint_sums_kernel
from drake_belief._log_odds import swept_log_odds
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import voxelise_boxes
from drake_belief.poses import pose_to_matrix, wrap_angle
from drake_belief.voxel_grid import VoxelGrid, cell_mask

__all__ = [
    "AXIS_BINS",
    "KernelProposal",
    "kernel_fit",
    "concatenated_footprints",
    "footprint_rows",
    "grown_pool",
    "log_mean_exp",
    "AXIS_FLOOR",
    "AxisProposal",
    "adapt",
    "axis_fit",
    "draw_mixture",
    "effective_sample_size",
    "ess_of_logs",
    "footprints_of",
    "from_normals",
    "group_scores",
    "log_gaussian",
    "log_ratios",
    "stratified_normals",
    "whiten",
]

ArrayLike = np.typing.ArrayLike


def effective_sample_size(weights: ArrayLike) -> float:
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


def log_ratios(occupancy: OccupancyGrid, robot_cells) -> np.ndarray:
    """Each cell's log(p_j / psi) as :func:`~drake_belief.fuse` weighs it (the robot's cells counted as swept)."""
    evidence = occupancy.copy()
    if robot_cells is not None:
        mask = cell_mask(occupancy.grid, robot_cells, "robot_cells")
        if mask.any():
            evidence.mark_swept(mask)
    return cell_log_ratios_kernel(
        evidence.log_odds.reshape(-1),
        evidence.swept.reshape(-1),
        swept_log_odds(evidence),
        float(np.float64(evidence.prior_log_odds)),
    )


def footprints_of(grid: VoxelGrid, parts, draws: np.ndarray, cache=None):
    poses = draws.copy()
    poses[:, 3] = wrap_angle(poses[:, 3])
    matrices = pose_to_matrix(poses)
    indices, offsets = voxelise_boxes(grid, parts, matrices, cache)
    return poses, matrices, indices, offsets


AXIS_BINS = 80  # the bins of each whitened axis's histogram (0.2 of its weighted standard deviation wide)
AXIS_FLOOR = 0.1  # the share of each axis's mass spread evenly over its bins


@dataclass(frozen=True)
class AxisProposal:
    """A product over the whitened axes z = L^-1 (u - mu) of piecewise-constant densities (one per axis)."""

    edges: np.ndarray  # (4, bins + 1): each axis's bin edges, increasing
    masses: np.ndarray  # (4, bins): each axis's bin probabilities

    def log_density(self, z: np.ndarray) -> np.ndarray:
        """log q_z(z) (-inf outside the bins)."""
        result = np.zeros(z.shape[0])
        for axis in range(4):
            edges = self.edges[axis]
            widths = np.diff(edges)
            bins = np.searchsorted(edges, z[:, axis], side="right") - 1
            inside = (bins >= 0) & (bins < widths.shape[0])
            values = np.full(z.shape[0], -np.inf)
            with np.errstate(divide="ignore"):
                values[inside] = np.log(self.masses[axis, bins[inside]] / widths[bins[inside]])
            result += values
        return result

    def draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """(count, 4) draws, stratified per axis (inverse CDF of a Latin hypercube)."""
        z = np.empty((count, 4))
        for axis in range(4):
            edges = self.edges[axis]
            uniforms = (rng.permutation(count) + rng.random(count)) / count
            cumulative = np.concatenate([[0.0], np.cumsum(self.masses[axis])])
            cumulative /= cumulative[-1]
            bins = np.clip(np.searchsorted(cumulative, uniforms, side="right") - 1, 0, self.masses.shape[1] - 1)
            within = (uniforms - cumulative[bins]) / np.maximum(cumulative[bins + 1] - cumulative[bins], 1e-300)
            z[:, axis] = edges[bins] + np.clip(within, 0.0, 1.0) * (edges[bins + 1] - edges[bins])
        return z


def whiten(draws: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    difference = draws - mean
    difference[:, 3] = wrap_angle(difference[:, 3])
    return np.linalg.solve(np.linalg.cholesky(covariance), difference.T).T


UNIT_EDGES = np.linspace(-8.0, 8.0, AXIS_BINS + 1)  # bins over +-8 of an axis's weighted standard deviations
UNIT_FLOOR = np.diff(ndtr(UNIT_EDGES)) / np.diff(ndtr(UNIT_EDGES)).sum()  # a standard normal's bin masses


def axis_fit(z: np.ndarray, log_weights: np.ndarray) -> AxisProposal:
    """Each whitened axis's weighted histogram on ``AXIS_BINS`` bins over its weighted mean +- 8 weighted
    standard deviations (at least 0.001), with ``AXIS_FLOOR`` of the mass as a normal's of that mean and spread."""
    weights = np.exp(log_weights - np.max(log_weights))
    weights /= weights.sum()
    edges = np.empty((4, AXIS_BINS + 1))
    masses = np.empty((4, AXIS_BINS))
    for axis in range(4):
        centre = float(weights @ z[:, axis])
        spread = max(float(np.sqrt(weights @ (z[:, axis] - centre) ** 2)), 1e-3)
        edges[axis] = centre + spread * UNIT_EDGES
        counts = np.histogram(z[:, axis], bins=edges[axis], weights=weights)[0]
        masses[axis] = (1.0 - AXIS_FLOOR) * counts / max(float(counts.sum()), 1e-300) + AXIS_FLOOR * UNIT_FLOOR
    return AxisProposal(edges, masses)


def group_scores(grid, parts_list, log_mix, draws, ratios, caches=None):
    """log of the group's mixture likelihood sum_t P(t | group) L_t(u) at each draw, and the types' footprints."""
    footprints = []
    total = None
    for k, parts in enumerate(parts_list):
        prints = footprints_of(grid, parts, draws, None if caches is None else caches[k])
        footprints.append(prints)
        term = log_mix[k] + footprint_sums_kernel(prints[2], prints[3], ratios)
        total = term if total is None else np.logaddexp(total, term)
    assert total is not None  # a group has a type
    return total, footprints


def adapt(
    grid, parts_list, log_mix, ratios, mean, covariance, rng, count, ess_fraction, max_stages, defensive_fraction
):
    """Adaptive tempering (:mod:`drake_belief.sampling`'s docstring) with ``count`` draws a stage: the last fitted
    axis proposal, or None."""
    target = ess_fraction * count
    draws = from_normals(stratified_normals(rng, count), mean, covariance)
    log_prior = log_gaussian(draws, mean, covariance)
    log_proposal = log_prior
    scores, _ = group_scores(grid, parts_list, log_mix, draws, ratios)
    if not np.isfinite(scores).any():  # every draw covers a cell known to be free: nothing to adapt to
        return None
    beta = 0.0
    fit = None
    defensive = max(1, int(round(defensive_fraction * count)))
    for _ in range(max_stages):
        base = log_prior - log_proposal
        if beta >= 1.0 and ess_of_logs(base + scores) >= target:
            break
        if ess_of_logs(base + scores) >= target:
            beta = 1.0
        else:
            low, high = beta, 1.0
            for _ in range(30):
                middle = 0.5 * (low + high)
                if ess_of_logs(base + middle * scores) >= target:
                    low = middle
                else:
                    high = middle
            beta = max(low, beta + 1e-3 * (1.0 - beta))
        tempered = np.where(np.isfinite(scores), beta * scores, -np.inf)
        fit = axis_fit(whiten(draws, mean, covariance), base + tempered)
        draws, log_proposal = draw_mixture(rng, count, defensive, fit, mean, covariance)
        log_prior = log_gaussian(draws, mean, covariance)
        scores, _ = group_scores(grid, parts_list, log_mix, draws, ratios)
    return fit


def draw_mixture(rng, count, defensive, fit: AxisProposal | KernelProposal, mean, covariance):
    """``count`` stratified draws of (1 - f) fit + f N(mean, covariance), ``defensive`` of them from the
    second component (a deterministic allocation), and log q of each under the whole mixture."""
    factor = np.linalg.cholesky(covariance)
    z = np.concatenate([fit.draw(rng, count - defensive), stratified_normals(rng, defensive)])
    draws = mean + z @ factor.T
    fraction = defensive / count
    log_jacobian = float(np.log(np.diag(factor)).sum())
    log_fit = fit.log_density(whiten(draws, mean, covariance)) - log_jacobian
    log_proposal = np.logaddexp(
        (math.log(1.0 - fraction) if fraction < 1.0 else -np.inf) + log_fit,
        math.log(fraction) + log_gaussian(draws, mean, covariance),
    )
    return draws, log_proposal


def footprint_rows(indices: np.ndarray, offsets: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The footprints ``rows`` of a flat (indices, offsets) list, as a new flat list."""
    sizes = offsets[rows + 1] - offsets[rows]
    new_offsets = np.zeros(rows.shape[0] + 1, dtype=np.int64)
    np.cumsum(sizes, out=new_offsets[1:])
    positions = np.repeat(offsets[rows] - new_offsets[:-1], sizes) + np.arange(new_offsets[-1], dtype=np.int64)
    return indices[positions], new_offsets


def concatenated_footprints(parts):
    """One flat footprint list from several (poses, matrices, indices, offsets) batches."""
    poses = np.concatenate([p[0] for p in parts])
    matrices = np.concatenate([p[1] for p in parts])
    indices = np.concatenate([p[2] for p in parts])
    sizes = np.concatenate([np.diff(p[3]) for p in parts])
    offsets = np.zeros(sizes.shape[0] + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    return poses, matrices, indices, offsets


def grown_pool(grid, parts_list, log_mix, masses, ratios, mean, covariance, rng, count, options, stage_multiple):
    """The adapted pool of one group of types (:mod:`drake_belief.sampling`; ``options`` its SamplingOptions).

    Returns the draws, log N(u), log q(u) (the balance heuristic over the
    pool's batches), per type the log pool weights log N(u) - log q(u) + s_t(u),
    the log evidence estimate log Z_t, the scores s_t and the footprints, and
    whether the proposal was adapted.
    """
    fit = adapt(
        grid,
        parts_list,
        log_mix,
        ratios,
        mean,
        covariance,
        rng,
        stage_multiple * count,
        options.min_ess_fraction,
        options.max_stages,
        options.defensive_fraction,
    )
    numbers: list[int] = []  # each batch's number of draws
    component_logs: list[np.ndarray] = []  # log q_b of each batch's proposal at every pool draw so far
    proposals: list[AxisProposal | KernelProposal | None] = []  # None: the filter's Gaussian
    batches: list[np.ndarray] = []
    prints: list[list[tuple]] = [[] for _ in parts_list]
    type_scores: list[list[np.ndarray]] = [[] for _ in parts_list]
    size = options.pool_batch_multiple * count
    cap = options.max_pool_multiple * count
    while True:
        if fit is None:
            draws = from_normals(stratified_normals(rng, size), mean, covariance)
        else:
            defensive = max(1, int(round(options.defensive_fraction * size)))
            draws, _ = draw_mixture(rng, size, defensive, fit, mean, covariance)
        batches.append(draws)
        cache: dict = {}  # boxes shared by the types are voxelised once per batch
        for k, parts in enumerate(parts_list):
            prints[k].append(footprints_of(grid, parts, draws, cache))
            type_scores[k].append(footprint_sums_kernel(prints[k][-1][2], prints[k][-1][3], ratios))
        pool = np.concatenate(batches)
        total = pool.shape[0]
        log_prior = log_gaussian(pool, mean, covariance)
        # The balance heuristic: the pool is one draw of the mixture of its batches' proposals (each proposal's
        # density at the earlier draws kept, so each batch adds only its draws and its proposal's column).
        for b in range(len(component_logs)):
            component_logs[b] = np.concatenate(
                [component_logs[b], _batch_log_density(proposals[b], numbers[b], draws, mean, covariance, options)]
            )
        proposals.append(fit)
        numbers.append(size)
        component_logs.append(_batch_log_density(fit, size, pool, mean, covariance, options))
        log_proposal = np.logaddexp.reduce(
            np.stack([math.log(n / total) + logs for n, logs in zip(numbers, component_logs)]), axis=0
        )
        scores = [np.concatenate(parts) for parts in type_scores]
        log_weights = [log_prior - log_proposal + s for s in scores]
        evidences = np.array([log_mean_exp(lw) for lw in log_weights])  # log Z_t, the pool's estimate
        with np.errstate(divide="ignore"):
            shares = np.log(masses) + evidences
        shares = np.exp(shares - np.max(shares)) if np.isfinite(shares).any() else np.zeros_like(shares)
        shares /= max(float(shares.sum()), 1e-300)
        needed = options.pool_ess_multiple * count
        short = [
            k
            for k in range(len(parts_list))
            if shares[k] >= options.redraw_min_mass and ess_of_logs(log_weights[k]) < needed
        ]
        if not short or total + size > cap:
            break
        # The next batch follows the short types' posteriors, each with equal weight, by a kernel mixture.
        combined = np.logaddexp.reduce(
            np.stack(
                [
                    log_weights[k]
                    - float(np.max(log_weights[k]))
                    - math.log(np.exp(log_weights[k] - float(np.max(log_weights[k]))).sum())
                    for k in short
                ]
            ),
            axis=0,
        )
        fit = kernel_fit(whiten(pool, mean, covariance), combined, count, rng)
    footprints = [concatenated_footprints(p) for p in prints]
    return pool, log_prior, log_proposal, log_weights, evidences, scores, footprints, fit is not None


KERNEL_SHRINK = 0.5  # a kernel's covariance is this squared times the weighted covariance, times Silverman's factor


@dataclass(frozen=True)
class KernelProposal:
    """A mixture of equal-shaped Gaussian kernels in whitened coordinates (weights, centres, a Cholesky factor)."""

    weights: np.ndarray  # (J,), summing to 1
    centres: np.ndarray  # (J, 4)
    factor: np.ndarray  # (4, 4) lower-triangular: the kernels' covariance is factor @ factor.T

    def log_density(self, z: np.ndarray) -> np.ndarray:
        """log q_z(z) at each row of ``z``."""
        log_det = float(np.log(np.diag(self.factor)).sum())
        result = np.full(z.shape[0], -np.inf)
        for j in range(self.centres.shape[0]):
            whitened = np.linalg.solve(self.factor, (z - self.centres[j]).T)
            term = math.log(self.weights[j]) - 0.5 * np.einsum("ij,ij->j", whitened, whitened) - log_det
            result = np.logaddexp(result, term)
        return result - 2.0 * math.log(2.0 * math.pi)

    def draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """(count, 4) draws: the kernels chosen systematically by weight, stratified normals within."""
        cumulative = np.cumsum(self.weights)
        cumulative[-1] = 1.0
        chosen = np.minimum(
            np.searchsorted(cumulative, (rng.random() + np.arange(count)) / count, side="right"),
            self.weights.shape[0] - 1,
        )
        return self.centres[rng.permutation(chosen)] + stratified_normals(rng, count) @ self.factor.T


def kernel_fit(z: np.ndarray, log_weights: np.ndarray, count: int, rng: np.random.Generator) -> KernelProposal:
    """Kernels at ``count`` systematic draws of the weighted ``z`` (duplicates merged, weight by multiplicity),
    each with the weighted covariance times (KERNEL_SHRINK times Silverman's factor for the kernels' ESS)^2."""
    weights = np.exp(log_weights - np.max(log_weights))
    weights /= weights.sum()
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    drawn = np.minimum(
        np.searchsorted(cumulative, (rng.random() + np.arange(count)) / count, side="right"), weights.shape[0] - 1
    )
    rows, multiplicity = np.unique(drawn, return_counts=True)
    # The kernels' shape from the weights tempered until their ESS is half the kernel count (a few heavy draws
    # alone would make the kernels too narrow to explore).
    low, high = 0.0, 1.0
    finite = np.isfinite(log_weights)
    for _ in range(30):
        middle = 0.5 * (low + high)
        if ess_of_logs(np.where(finite, middle * log_weights, -np.inf)) >= 0.5 * count:
            low = middle
        else:
            high = middle
    tempered = np.exp(np.where(finite, low * (log_weights - np.max(log_weights)), -np.inf))
    tempered /= tempered.sum()
    centre = tempered @ z
    spread = (z - centre).T @ ((z - centre) * tempered[:, None])
    ess = 1.0 / float(np.sum(tempered**2))
    bandwidth = KERNEL_SHRINK * (4.0 / (6.0 * max(ess, 1.0))) ** (1.0 / 8.0)
    covariance = bandwidth**2 * (spread + 1e-6 * np.eye(4))
    return KernelProposal(multiplicity / count, z[rows], np.linalg.cholesky(covariance))


def _batch_log_density(proposal, number, points, mean, covariance, options) -> np.ndarray:
    """log q of one batch's proposal at ``points``: the filter's Gaussian (None), or the defensive mixture
    :func:`draw_mixture` drew ``number`` draws of."""
    log_prior = log_gaussian(points, mean, covariance)
    if proposal is None:
        return log_prior
    defensive = max(1, int(round(options.defensive_fraction * number))) / number
    log_jacobian = float(np.log(np.diag(np.linalg.cholesky(covariance))).sum())
    log_fit = proposal.log_density(whiten(points, mean, covariance)) - log_jacobian
    return np.logaddexp(
        (math.log(1.0 - defensive) if defensive < 1.0 else -np.inf) + log_fit, math.log(defensive) + log_prior
    )


def log_mean_exp(values: np.ndarray) -> float:
    peak = float(np.max(values))
    if peak == -np.inf:
        return -np.inf
    return peak + math.log(float(np.mean(np.exp(values - peak))))
