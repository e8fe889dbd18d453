"""Pose-sample sets that stay representative: a grid-adapted pool, resampled, kept while it represents.

The fused posterior over an object's pose samples is an importance-sampling
estimate: a hypothesis u of type t carries a prior weight P(t) N(u; mu_t, P_t) / q(u)
and :func:`~drake_belief.fuse` multiplies it by the grid's likelihood
L_t(u) = exp(s_t(u)), s_t(u) = sum_{j in J(u)} log(p_j / psi). With q the
filter's Gaussian every weight is P(t) / N (what
:func:`drake_belief.hypotheses.sample_objects` does); but when the grid knows
the object far better than the filter (camera hits in a cell whose centre only
a sample in the Gaussian's tail covers) nearly all the posterior mass falls on
one or two samples. :func:`draw_sample_set` therefore:

1. the pilot: ``N`` draws of the filter's Gaussian, stratified per whitened
   axis (a Latin hypercube of standard normals, shared by the types of one
   Gaussian); when the pilot's effective sample size (Kish's
   (sum w)^2 / sum w^2 of its posterior weights) is at least
   ``min_ess_fraction * N`` it is the set, with weights exactly P(t) / N;
2. otherwise a proposal adapted by tempering (:func:`drake_belief._proposals.adapt`:
   per whitened axis a weighted histogram of the tempered posterior, mixed
   with ``defensive_fraction`` of the filter's Gaussian; a product of
   per-axis histograms follows the sharp step a face's cells make over a
   broad plateau, which a Gaussian fit cannot);
3. a pool of ``pool_batch_multiple * N`` draws of it, grown by batches of
   as many (each new batch drawn from a kernel mixture fitted to the short types' pool
   posteriors, :func:`drake_belief._proposals.kernel_fit`, mixed with the
   filter's Gaussian; the pool weighed by the balance heuristic over its
   batches) until every type
   holding at least ``redraw_min_mass`` of the pool's posterior has a pool
   ESS of ``pool_ess_multiple * N``, or ``max_pool_multiple * N`` draws;
4. per type, ``N`` systematic draws from the pool's posterior weights
   w_i ∝ N(u_i) L_t(u_i) / q(u_i); a draw selected m times is one hypothesis
   of multiplicity m, with prior weight P(t) (m / N) Z_t exp(-s_t(u)), Z_t the
   pool's estimate of E_N[L_t]. Fused with the grid it was drawn for, a type
   then holds P(t) Z_t (normalised over types) and, within it, m / N: the
   resampled posterior, and the ESS counts each merged draw once.

A later grid multiplies each weight by exp(s' - s): importance weights of the
new posterior against the old one (:meth:`SamplingOptions.unrepresentative`
says when their ESS is too low and the set is redrawn). A set drawn for one
Gaussian serves a nearby one (:func:`reweighted`): weights times
N_new(u) / N_old(u), not normalised per type for a resampled type (their sum
estimates E_N_new[L] / E_N_old[L], a ratio of evidences);
:meth:`SamplingOptions.moved` says when the Gaussian moved too far. docs/design.md
works the algebra out. The estimate is consistent, not unbiased (the tests
bound its error against a 40 000-sample plain Monte Carlo). Differences of
yaw are wrapped to the nearest image; the error against the wrapped Gaussian
is below exp(-pi^2 / (2 sigma^2)). The random numbers of a draw come from the
caller's seed and a digest of the filter's Gaussians (:func:`sample_set_seed`),
never from a call counter: equal Gaussians and an equal grid give equal sets.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from drake_belief._fusion_kernels import footprint_sums_kernel
from drake_belief._proposals import (
    effective_sample_size,
    ess_of_logs,
    footprint_rows,
    footprints_of,
    from_normals,
    group_scores,
    grown_pool,
    log_gaussian,
    log_ratios,
    stratified_normals,
)
from drake_belief.belief import ObjectBelief
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import SampledObject, checked_gaussians
from drake_belief.objects import ObjectSpec
from drake_belief.poses import wrap_angle
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "PoseSampleSet",
    "SamplingOptions",
    "draw_sample_set",
    "effective_sample_size",
    "reweighted",
    "sample_set_seed",
    "systematic_resample",
]

ArrayLike = np.typing.ArrayLike


def _check_fraction(value, name: str, low: float, high: float, *, open_low: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"SamplingOptions.{name} must be a number, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and (number > low if open_low else number >= low) and number <= high):
        raise InvalidParameterError(f"SamplingOptions.{name} must lie in ({low}, {high}], got {value!r}")
    return number


@dataclass(frozen=True)
class SamplingOptions:
    """How pose-sample sets are drawn and when a set is redrawn.

    Attributes:
        adapt_to_grid: when the pilot's ESS is below ``min_ess_fraction``,
            resample the set from a pool drawn from a proposal adapted to the
            grid's evidence (False: always the filter's Gaussian, stratified).
        min_ess_fraction: the pilot's ESS below which a set is resampled, and
            the tempering's target ESS per stage, as a fraction of the sample
            count, in (0, 1].
        max_stages: at most this many tempering stages per draw (a
            non-negative integer; 0: the pool is drawn from the filter's Gaussian).
        defensive_fraction: the share of each adapted proposal's draws taken
            from the filter's Gaussian, in (0, 1].
        redraw_mean_mahalanobis: a kept set serves a new Gaussian while, for
            every type, the Mahalanobis distance between the set's mean and
            the new mean under the new covariance is at most this;
        redraw_covariance_ratio: and every generalised eigenvalue of the new
            covariance against the set's lies within [1/ratio, ratio] (> 1).
        redraw_ess_fraction: and, under the current grid, every type that holds
            at least ``redraw_min_mass`` of the object's posterior keeps an ESS
            of at least this fraction of its sample count (:meth:`unrepresentative`;
            0 turns the test off): new evidence that leaves a set unrepresentative
            redraws it, other grid changes never do.
        redraw_min_mass: see ``redraw_ess_fraction`` (a type the evidence ruled
            out has no posterior to represent).
        pool_batch_multiple: a resampled set's pool grows by batches of this
            many times the sample count of draws (a positive integer),
        pool_ess_multiple: until every type holding at least
            ``redraw_min_mass`` of the pool's posterior has a pool ESS of at
            least this many times the sample count (> 0),
        max_pool_multiple: or until one more batch would pass this many times
            the sample count (an integer, at least ``pool_batch_multiple``).

    Raises:
        InvalidParameterError: a value out of its range (the message names it).
    """

    adapt_to_grid: bool = True
    min_ess_fraction: float = 0.5
    max_stages: int = 20
    defensive_fraction: float = 0.1
    redraw_mean_mahalanobis: float = 1.0
    redraw_covariance_ratio: float = 1.5
    redraw_ess_fraction: float = 0.25
    redraw_min_mass: float = 0.05
    pool_batch_multiple: int = 8
    pool_ess_multiple: float = 4.0
    max_pool_multiple: int = 128

    def __post_init__(self):
        object.__setattr__(self, "adapt_to_grid", bool(self.adapt_to_grid))
        object.__setattr__(
            self, "min_ess_fraction", _check_fraction(self.min_ess_fraction, "min_ess_fraction", 0.0, 1.0)
        )
        object.__setattr__(
            self, "defensive_fraction", _check_fraction(self.defensive_fraction, "defensive_fraction", 0.0, 1.0)
        )
        stages = self.max_stages
        if isinstance(stages, bool) or not isinstance(stages, (int, np.integer)) or stages < 0:
            raise InvalidParameterError(f"SamplingOptions.max_stages must be a non-negative integer, got {stages!r}")
        object.__setattr__(self, "max_stages", int(stages))
        distance = _check_fraction(
            self.redraw_mean_mahalanobis, "redraw_mean_mahalanobis", 0.0, math.inf, open_low=False
        )
        object.__setattr__(self, "redraw_mean_mahalanobis", distance)
        ratio = self.redraw_covariance_ratio
        if isinstance(ratio, bool) or not isinstance(ratio, (int, float, np.integer, np.floating)) or not ratio >= 1:
            raise InvalidParameterError(f"SamplingOptions.redraw_covariance_ratio must be at least 1, got {ratio!r}")
        object.__setattr__(self, "redraw_covariance_ratio", float(ratio))
        for name in ("redraw_ess_fraction", "redraw_min_mass"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.integer, np.floating))
                or not 0.0 <= value <= 1.0
            ):
                raise InvalidParameterError(f"SamplingOptions.{name} must lie in [0, 1], got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("pool_batch_multiple", "max_pool_multiple"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidParameterError(f"SamplingOptions.{name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.max_pool_multiple < self.pool_batch_multiple:
            raise InvalidParameterError(
                f"SamplingOptions.max_pool_multiple ({self.max_pool_multiple}) must be at least "
                f"pool_batch_multiple ({self.pool_batch_multiple})"
            )
        multiple = self.pool_ess_multiple
        if isinstance(multiple, bool) or not isinstance(multiple, (int, float, np.integer, np.floating)):
            raise InvalidParameterError(f"SamplingOptions.pool_ess_multiple must be a number, got {multiple!r}")
        if not (math.isfinite(float(multiple)) and multiple > 0):
            raise InvalidParameterError(f"SamplingOptions.pool_ess_multiple must be above 0, got {multiple!r}")
        object.__setattr__(self, "pool_ess_multiple", float(multiple))

    def unrepresentative(
        self, sampled: SampledObject, occupancy: OccupancyGrid, robot_cells=None, num_samples: int | None = None
    ) -> bool:
        """Whether, fused alone with ``occupancy``, some type holding at least ``redraw_min_mass`` of the
        posterior has an ESS below ``redraw_ess_fraction`` of ``num_samples`` (None: of the type's number of
        hypotheses, which merged duplicates make smaller; never, at fraction 0)."""
        if self.redraw_ess_fraction <= 0.0:
            return False
        belief = sampled.belief
        types = belief.types
        assert types is not None  # sample sets label every sample with its type
        scores = footprint_sums_kernel(
            belief.footprint_indices, belief.footprint_offsets, log_ratios(occupancy, robot_cells)
        )
        with np.errstate(divide="ignore"):
            log_w = np.log(belief.probabilities) + scores
        peak = float(np.max(log_w))
        if peak == -np.inf:
            return False  # nothing to represent: fusion reports the inconsistency
        w = np.exp(log_w - peak)
        w /= w.sum()
        count = int(types.max()) + 1
        masses = np.bincount(types, weights=w, minlength=count)
        squares = np.bincount(types, weights=w * w, minlength=count)
        sizes = np.bincount(types, minlength=count) if num_samples is None else np.full(count, num_samples)
        for t in range(count):
            if masses[t] >= self.redraw_min_mass and masses[t] ** 2 / squares[t] < self.redraw_ess_fraction * sizes[t]:
                return True
        return False

    def moved(
        self, sample_set: PoseSampleSet, type_probabilities: ArrayLike, means: ArrayLike, covariances: ArrayLike
    ) -> bool:
        """Whether the Gaussians moved beyond the tolerance from those ``sample_set`` was drawn for.

        True also when a type gained or lost all its probability (the set has
        no samples of a type that now has mass, or the reverse).
        """
        probabilities = np.asarray(type_probabilities, dtype=np.float64)
        if not np.array_equal(probabilities > 0, sample_set.support):
            return True
        mean_array, covariance_array = np.asarray(means, dtype=np.float64), np.asarray(covariances, dtype=np.float64)
        for t in np.flatnonzero(sample_set.support):
            step = mean_array[t] - sample_set.means[t]
            step[3] = wrap_angle(step[3])
            try:
                factor = np.linalg.cholesky(covariance_array[t])
                reference = np.linalg.cholesky(sample_set.covariances[t])
            except np.linalg.LinAlgError:
                return True
            whitened = np.linalg.solve(factor, step)
            if float(np.sqrt(whitened @ whitened)) > self.redraw_mean_mahalanobis:
                return True
            # eig(P_ref^-1 P_new) = eig(R^-1 P_new R^-T) with P_ref = R R^T (symmetric).
            inner = np.linalg.solve(reference, np.linalg.solve(reference, covariance_array[t]).T)
            eigenvalues = np.linalg.eigvalsh(0.5 * (inner + inner.T))
            ratio = self.redraw_covariance_ratio
            if eigenvalues.min() < 1.0 / ratio or eigenvalues.max() > ratio:
                return True
        return False


@dataclass(frozen=True)
class PoseSampleSet:
    """One object's drawn pose samples, the proposal they came from and the Gaussians they were drawn for.

    Attributes:
        sampled: the hypotheses (:class:`~drake_belief.hypotheses.SampledObject`) with the weights
            for the Gaussians they were drawn for.
        draws: (H, 4) the unwrapped draws (``sampled.poses`` wraps their yaw).
        log_proposal: (H,) log q(u) of each hypothesis, so that its prior weight is P(t) N(u; mu_t, P_t) / q(u):
            for a type drawn from the filter's Gaussian log N(u) + log N; for a resampled type
            log N(u) + s(u) - log Z_t - log(m / N) (the pool posterior per unit multiplicity, s the
            grid's log score at the draw, Z_t the pool's evidence estimate, m the multiplicity).
        means: (T, 4), covariances: (T, 4, 4): the filter's Gaussians at the draw.
        support: (T,) bool: the types with probability above 0 at the draw (the others have no samples).
        adapted: (T,) bool: the types whose pool came from a proposal adapted to the grid.
        grid: the voxel grid the footprints index.
        resampled: (T,) bool: the types resampled from a pool (their hypotheses are distinct pool draws).
        multiplicities: (H,) how often the resampling selected each hypothesis (1 when not resampled).
        pool_effective_sample_sizes: (T,) the ESS of each resampled type's pool weights (nan otherwise): the
            estimate rests on this many samples, whatever the ESS of the selected set.
    """

    sampled: SampledObject
    draws: np.ndarray
    log_proposal: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    support: np.ndarray
    adapted: np.ndarray
    grid: VoxelGrid
    resampled: np.ndarray
    multiplicities: np.ndarray
    pool_effective_sample_sizes: np.ndarray


def sample_set_seed(seed: int, index: int, type_probabilities: ArrayLike, means: ArrayLike, covariances: ArrayLike):
    """The seed of a draw: the caller's seed, the object's index and a digest of its Gaussians (equal in, equal out)."""
    digest = hashlib.blake2b(digest_size=16)
    for array in (type_probabilities, means, covariances):
        digest.update(np.ascontiguousarray(np.asarray(array, dtype=np.float64)).tobytes())
    words = np.frombuffer(digest.digest(), dtype=np.uint32).tolist()
    return np.random.SeedSequence([int(seed), int(index), *words])


STAGE_MULTIPLE = 8  # the adaptation's stages draw this many times the sample count


def systematic_resample(weights: ArrayLike, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` systematic draws from normalised ``weights``: the distinct indices drawn and how often each was.

    One uniform u in [0, 1) places the draws at (u + k) / count on the weights'
    cumulative sum, so an index of weight w is drawn floor(count w) or
    ceil(count w) times (the lowest variance of the standard resamplers).
    """
    w = np.asarray(weights, dtype=np.float64)
    cumulative = np.cumsum(w / w.sum())
    cumulative[-1] = 1.0
    positions = (rng.random() + np.arange(count)) / count
    drawn = np.minimum(np.searchsorted(cumulative, positions, side="right"), w.shape[0] - 1)
    return np.unique(drawn, return_counts=True)


def draw_sample_set(
    spec: ObjectSpec,
    type_probabilities: ArrayLike,
    means: ArrayLike,
    covariances: ArrayLike,
    grid: VoxelGrid,
    num_samples: int,
    seed: np.random.SeedSequence | int,
    *,
    occupancy: OccupancyGrid | None = None,
    robot_cells=None,
    options: SamplingOptions | None = None,
) -> PoseSampleSet:
    """At most ``num_samples`` hypotheses per type of non-zero probability, resampled from a grid-adapted pool.

    Types with the same Gaussian (the filter gives every type the same Kalman
    steps) share their pilot, proposal and pool (common random numbers: their
    evidence estimates differ by the types' shapes, not by luck), adapted to
    the mixture of their likelihoods weighted by the type probabilities. A
    resampled type has one hypothesis per distinct pool draw selected, with
    its multiplicity in the weight (so fewer than ``num_samples`` hypotheses).

    Args:
        spec, type_probabilities, means, covariances, grid, num_samples: as
            :func:`drake_belief.hypotheses.sample_object`.
        seed: the draw's seed (:func:`sample_set_seed` gives one from the Gaussians).
        occupancy: the grid fusion will weigh the samples by (None: the filter's Gaussian, stratified).
        robot_cells: cells counted as swept, as ``fuse(..., robot_cells=...)``.
        options: :class:`SamplingOptions` (default: its defaults).

    Raises:
        InvalidHypothesesError: bad probabilities, means or covariances (as sample_object).
        InvalidTypeError: ``occupancy`` not an OccupancyGrid on ``grid``, or ``options`` not SamplingOptions.
    """
    options = SamplingOptions() if options is None else options
    if not isinstance(options, SamplingOptions):
        raise InvalidTypeError(f"options must be SamplingOptions, got {type(options).__name__}")
    if occupancy is not None and (not isinstance(occupancy, OccupancyGrid) or occupancy.grid != grid):
        raise InvalidTypeError(f"occupancy must be an OccupancyGrid on {grid!r}, got {occupancy!r}")
    probabilities, mean_array, covariance_array = checked_gaussians(spec, type_probabilities, means, covariances)
    rng = np.random.default_rng(seed)
    pilot_normals = stratified_normals(rng, num_samples)  # shared by the types (common random numbers)
    ratios = log_ratios(occupancy, robot_cells) if occupancy is not None and options.adapt_to_grid else None
    groups: dict[bytes, list[int]] = {}
    for t in range(len(spec.types)):
        if probabilities[t] > 0.0:
            groups.setdefault(mean_array[t].tobytes() + covariance_array[t].tobytes(), []).append(t)
    count = len(spec.types)
    per_type: dict[int, tuple] = {}
    adapted, resampled = np.zeros(count, dtype=bool), np.zeros(count, dtype=bool)
    pool_ess = np.full(count, np.nan)
    log_n = math.log(num_samples)
    for members in groups.values():
        mean, covariance = mean_array[members[0]], covariance_array[members[0]]
        parts_list = [spec.types[t].parts for t in members]
        masses = probabilities[members]
        log_mix = np.log(masses / masses.sum())
        draws = from_normals(pilot_normals, mean, covariance)
        log_prior = log_gaussian(draws, mean, covariance)
        cache: dict = {}  # boxes shared by the types are voxelised once
        footprints = [footprints_of(grid, parts, draws, cache) for parts in parts_list]
        plain = True
        if ratios is not None:
            scores, _ = group_scores(grid, parts_list, log_mix, draws, ratios)
            plain = ess_of_logs(scores) >= options.min_ess_fraction * num_samples
        if plain:
            for k, t in enumerate(members):  # weight P(t) / N: log q = log N(u) + log N
                per_type[t] = (draws, log_prior + log_n, footprints[k], np.ones(num_samples, dtype=np.int64))
            continue
        pool, pool_prior, pool_q, log_weights, evidences, pool_scores, pool_prints, fitted = grown_pool(
            grid,
            parts_list,
            log_mix,
            masses,
            ratios,
            mean,
            covariance,
            rng,
            num_samples,
            options,
            STAGE_MULTIPLE,
        )
        adapted[members] = fitted
        for k, t in enumerate(members):
            if evidences[k] == -np.inf:  # the grid rules the type out: its first draws, weighted N(u) / (N q(u))
                rows = np.arange(num_samples)
                log_q = pool_q[rows] + log_n
                multiplicity = np.ones(num_samples, dtype=np.int64)
            else:
                w = np.exp(log_weights[k] - np.max(log_weights[k]))
                rows, multiplicity = systematic_resample(w, num_samples, rng)
                pool_ess[t] = effective_sample_size(w)
                resampled[t] = True
                # The weight P(t) (m / N) Z_t exp(-s) = P(t) N(u) / q with q = N(u) e^s / (Z_t m / N).
                log_q = pool_prior[rows] + pool_scores[k][rows] - evidences[k] - np.log(multiplicity / num_samples)
            poses, matrices, indices, offsets = pool_prints[k]
            sub_indices, sub_offsets = footprint_rows(indices, offsets, rows)
            per_type[t] = (pool[rows], log_q, (poses[rows], matrices[rows], sub_indices, sub_offsets), multiplicity)
    chunks = {name: [] for name in ("indices", "sizes", "types", "poses", "matrices", "draws", "log_q", "counts")}
    weights = []
    for t in sorted(per_type):
        draws, log_q, (poses, matrices, indices, offsets), multiplicity = per_type[t]
        chunks["indices"].append(indices)
        chunks["sizes"].append(np.diff(offsets))
        chunks["types"].append(np.full(draws.shape[0], t, dtype=np.int64))
        chunks["poses"].append(poses)
        chunks["matrices"].append(matrices)
        chunks["draws"].append(draws)
        chunks["log_q"].append(log_q)
        chunks["counts"].append(multiplicity)
        weights.append(math.log(probabilities[t]) + log_gaussian(draws, mean_array[t], covariance_array[t]) - log_q)
    log_w = np.concatenate(weights)
    sampled = _assemble(spec, grid, chunks, np.exp(log_w - np.max(log_w)))
    return PoseSampleSet(
        sampled,
        np.concatenate(chunks["draws"]),
        np.concatenate(chunks["log_q"]),
        mean_array.copy(),
        covariance_array.copy(),
        probabilities > 0,
        adapted,
        grid,
        resampled,
        np.concatenate(chunks["counts"]),
        pool_ess,
    )


def _assemble(spec: ObjectSpec, grid: VoxelGrid, chunks: dict, weights: np.ndarray) -> SampledObject:
    offsets = np.zeros(sum(c.shape[0] for c in chunks["sizes"]) + 1, dtype=np.int64)
    np.cumsum(np.concatenate(chunks["sizes"]), out=offsets[1:])
    types = np.concatenate(chunks["types"])
    counts = tuple((int(c[0]), c.shape[0]) for c in chunks["types"])

    def make_labels(kinds=counts):  # (t, k), built when first read
        return [(t, k) for t, n in kinds for k in range(n)]

    belief = ObjectBelief.from_trusted_flat(
        np.concatenate(chunks["indices"]),
        offsets,
        weights,
        make_labels,
        spec.name,
        np.concatenate(chunks["matrices"]),
        types,
        grid,
    )
    return SampledObject(belief, np.concatenate(chunks["poses"]))


def reweighted(
    sample_set: PoseSampleSet, type_probabilities: ArrayLike, means: ArrayLike, covariances: ArrayLike
) -> SampledObject:
    """The set's poses and footprints weighed for new Gaussians: P'(t) N(u; mu'_t, P'_t) / q(u).

    ``q`` is the set's :attr:`PoseSampleSet.log_proposal`: for a resampled
    type the old pool posterior per unit multiplicity, so the weight is the
    stored one times N_new(u) / N_old(u), not normalised per type (its sum
    over the type estimates the moved prior's evidence ratio, see
    docs/design.md); for a type drawn from a proposal, normalised per type
    (self-normalised importance sampling). Consistent however far the
    Gaussians moved; the ESS falls as they move, which
    :meth:`SamplingOptions.moved` bounds.

    Raises:
        InvalidParameterError: a type with probability above 0 that the set has no samples of.
    """
    probabilities = np.asarray(type_probabilities, dtype=np.float64)
    probabilities = probabilities / probabilities.sum()
    missing = (probabilities > 0) & ~sample_set.support
    if np.any(missing):
        raise InvalidParameterError(f"the sample set has no samples of types {np.flatnonzero(missing).tolist()}")
    belief = sample_set.sampled.belief
    types = belief.types
    assert types is not None  # a sample set labels every sample with its type
    mean_array, covariance_array = np.asarray(means, dtype=np.float64), np.asarray(covariances, dtype=np.float64)
    log_w = np.full(types.shape[0], -np.inf)
    for t in np.flatnonzero(sample_set.support):
        rows = types == t
        if probabilities[t] <= 0.0:
            continue
        ratio = log_gaussian(sample_set.draws[rows], mean_array[t], covariance_array[t]) - sample_set.log_proposal[rows]
        if not sample_set.resampled[t]:
            ratio = ratio - (float(np.max(ratio)) + math.log(float(np.sum(np.exp(ratio - np.max(ratio))))))
        log_w[rows] = math.log(probabilities[t]) + ratio
    matrices = belief.poses
    assert matrices is not None  # a sample set gives every sample its pose
    new_belief = ObjectBelief.from_trusted_flat(
        belief.footprint_indices,
        belief.footprint_offsets,
        np.exp(log_w - np.max(log_w)),
        lambda old=belief: old.labels,
        belief.name,
        matrices,
        types,
        sample_set.grid,
    )
    return SampledObject(new_belief, sample_set.sampled.poses)
