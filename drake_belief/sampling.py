"""Pose-sample sets that stay representative: stratified draws, a proposal adapted to the grid, kept sets.

The fused posterior over an object's pose samples is an importance-sampling
estimate: a sample u of type t drawn from a proposal q_t carries the prior
weight P(t) N(u; mu_t, P_t) / q_t(u) (normalised within the type, so the types
keep the filter's probabilities), and :func:`~drake_belief.fuse` multiplies it
by the grid's likelihood prod_{j in J(u)} p_j / psi. With q_t the filter's
Gaussian every weight is P(t) / N, which is what
:func:`drake_belief.hypotheses.sample_objects` does; but when the grid knows the
object far better than the filter (camera hits in a cell whose centre only a
sample in the Gaussian's tail covers) nearly all the posterior mass falls on
one or two samples. :func:`draw_sample_set` then adapts the proposal:

1. the pilot: ``N`` draws of the filter's Gaussian, stratified per whitened
   axis (a Latin hypercube of standard normals, shared by the object's types);
   the types sharing it keep it, with weights exactly P(t) / N, when each of
   them that holds at least ``redraw_min_mass`` of their posterior has an
   effective sample size (Kish's (sum w)^2 / sum w^2 of its posterior
   weights) of at least ``min_ess_fraction * N``;
2. otherwise, adaptive tempering: the
   largest beta in (0, 1] whose weights prior · L^beta / q keep the ESS of a
   stage's ``max(512, 2 N)`` draws at ``min_ess_fraction`` of their number gives, in the
   pose whitened by the filter's Gaussian (z = L^-1 (u - mu)), the weighted
   draws' principal axes (the eigenvectors of their weighted covariance) and on
   each a weighted histogram (80 bins over +- 8 weighted standard deviations,
   so the bins narrow as the posterior does; 10% of the mass as a normal of
   that spread); the next proposal is the mixture ``(1 - defensive_fraction)
   prod_axes hist + defensive_fraction N(mu_t, P_t)`` (the filter's Gaussian
   in the mixture bounds every prior weight by 1 / defensive_fraction), drawn
   stratified per axis; at beta = 1 a fit pools the draws of the last
   ``POOLED_STAGES`` stages; this repeats until beta = 1 and the ESS target is
   met, or for ``max_stages`` stages, and the proposal kept is the one whose
   draws had the largest ESS under the full likelihood;
3. the set: ``N`` fresh draws of that proposal; while some type that holds at
   least ``redraw_min_mass`` of the group's posterior has an ESS below
   ``redraw_ess_fraction * N`` in the set, another batch of ``N`` draws joins
   it (at most ``max_sample_factor`` batches), half of them from the same
   proposal and half from Gaussian kernels (``KERNEL_SD`` per whitened axis)
   at the pool's heavy draws (each holding at least ``HEAVY_SHARE`` of its
   posterior weight: mass the proposal gives little density to), and every
   draw of the pool is weighed by the equal mixture of the batches' proposals
   (the balance heuristic of multiple importance sampling), so that a draw
   that found a narrow peak no longer holds most of the weight once kernels
   cover it. The number of samples adapts to what the proposal can represent
   (as KLD-sampling adapts a particle filter's), and no draw is chosen by its
   weight.

(The proposals and the constants named here live in the private module
``drake_belief._proposal``.) A product of histograms on the principal axes follows what the grid makes of
a pose posterior: a sharp step where a face's cells begin, over a broad
plateau (a Gaussian fit cannot, and left an ESS near 8 of 64), and the
rotation follows the coupling of position and yaw that a yawed face gives
(histograms on the filter's own axes reached about 0.4 of the draws' number
where these reach about 0.6).

Whatever the proposal, the weights prior / proposal are exact, so the fused
posterior is a consistent estimate of the same posterior (the tests compare it
with a fine enumeration). Differences of yaw are wrapped to the nearest
image; the error against the wrapped Gaussian is below exp(-pi^2 / (2 sigma^2)).

A set drawn for one Gaussian serves a nearby one (:func:`reweighted`): the
same poses and footprints, each weight multiplied by N(u; mu', P') / N(u; mu, P)
(normalised per type), exact in the same sense. :meth:`SamplingOptions.moved`
says when the Gaussian moved too far for that, and
:meth:`SamplingOptions.unrepresentative` when new grid evidence left a type's
ESS below ``redraw_ess_fraction`` (then a set is drawn afresh). The stopping
rules of the adaptation (the stages' ESS) and of the pooling, and the kernels
placed from earlier draws, make the estimate consistent rather than unbiased.
The random numbers of a draw come from the caller's seed and a digest of the
filter's Gaussians (:func:`sample_set_seed`), never from a call counter: equal
Gaussians and an equal grid give equal sets.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from drake_belief._fusion_kernels import FootprintScorer
from drake_belief._proposal import (
    ADAPTATION_DRAWS,
    ADAPTATION_OVERSAMPLING,
    adapt,
    effective_sample_size,
    final_set,
    from_normals,
    least_type_ess,
    log_gaussian,
    pose_footprints,
    stratified_normals,
)
from drake_belief.belief import ObjectBelief
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import SampledObject, checked_gaussians
from drake_belief.objects import ObjectSpec
from drake_belief.poses import wrap_angle
from drake_belief.voxel_grid import VoxelGrid, cell_set

__all__ = [
    "PoseSampleSet",
    "SamplingOptions",
    "draw_sample_set",
    "effective_sample_size",
    "reweighted",
    "sample_set_seed",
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
        adapt_to_grid: adapt the proposal to the grid's evidence when the
            pilot's ESS is below ``min_ess_fraction`` (False: always the
            filter's Gaussian, stratified).
        min_ess_fraction: the adaptation's target ESS per type, as a fraction
            of the sample count, in (0, 1].
        max_stages: at most this many adapted proposals per draw (a
            non-negative integer; 0: no adaptation).
        defensive_fraction: the share of each adapted proposal's draws taken
            from the filter's Gaussian, in (0, 1].
        max_sample_factor: an adapted set whose ``N`` draws leave a type
            holding at least ``redraw_min_mass`` of the posterior below an ESS
            of ``redraw_ess_fraction * N`` gets another batch of ``N`` draws
            (half of the same proposal, half of kernels at its heaviest draws;
            step 3 of the module docstring), pooled, until it does or holds
            this many times ``N`` samples per type (an integer >= 1; 1: never
            more than ``N``): the number of samples adapts to what the proposal
            can represent (as KLD-sampling adapts a particle filter's).
        redraw_mean_mahalanobis: a kept set serves a new Gaussian while, for
            every type, the Mahalanobis distance between the set's mean and
            the new mean under the new covariance is at most this;
        redraw_covariance_ratio: and every generalised eigenvalue of the new
            covariance against the set's lies within [1/ratio, ratio] (> 1).
        redraw_ess_fraction: and, under the current grid, every type that holds
            at least ``redraw_min_mass`` of the object's posterior keeps an ESS
            of at least this fraction of its sample count (:meth:`unrepresentative`;
            0 turns the test off): new evidence that leaves a set unrepresentative
            redraws it, other grid changes never do. ``N`` is the sample count
            asked for (``num_samples``), also for a set that grew.
        redraw_min_mass: see ``redraw_ess_fraction`` (a type the evidence ruled
            out has no posterior to represent).

    Raises:
        InvalidParameterError: a value out of its range (the message names it).
    """

    adapt_to_grid: bool = True
    min_ess_fraction: float = 0.5
    max_stages: int = 20
    defensive_fraction: float = 0.1
    max_sample_factor: int = 4
    redraw_mean_mahalanobis: float = 1.0
    redraw_covariance_ratio: float = 1.5
    redraw_ess_fraction: float = 0.25
    redraw_min_mass: float = 0.05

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
        factor = self.max_sample_factor
        if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
            raise InvalidParameterError(f"SamplingOptions.max_sample_factor must be an integer >= 1, got {factor!r}")
        object.__setattr__(self, "max_sample_factor", int(factor))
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

    def unrepresentative(
        self, sampled: SampledObject, occupancy: OccupancyGrid, robot_cells=None, num_samples: int | None = None
    ) -> bool:
        """Whether, fused alone with ``occupancy``, some type holding at least ``redraw_min_mass`` of the
        posterior has an ESS below ``redraw_ess_fraction * num_samples`` (the sample count the set was drawn
        for; None: each type's number of samples in ``sampled``); never, at fraction 0."""
        if self.redraw_ess_fraction <= 0.0:
            return False
        belief = sampled.belief
        types = belief.types
        assert types is not None  # sample sets label every sample with its type
        scores = _log_ratios(occupancy, robot_cells).sums(belief.footprint_indices, belief.footprint_offsets)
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
        log_proposal: (H,) log q_t(u) of each draw under its type's proposal.
        means: (T, 4), covariances: (T, 4, 4): the filter's Gaussians at the draw.
        support: (T,) bool: the types with probability above 0 at the draw (the others have no samples).
        adapted: (T,) bool: the types whose proposal was adapted to the grid.
        grid: the voxel grid the footprints index.
    """

    sampled: SampledObject
    draws: np.ndarray
    log_proposal: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    support: np.ndarray
    adapted: np.ndarray
    grid: VoxelGrid


def sample_set_seed(seed: int, index: int, type_probabilities: ArrayLike, means: ArrayLike, covariances: ArrayLike):
    """The seed of a draw: the caller's seed, the object's index and a digest of its Gaussians (equal in, equal out)."""
    digest = hashlib.blake2b(digest_size=16)
    for array in (type_probabilities, means, covariances):
        digest.update(np.ascontiguousarray(np.asarray(array, dtype=np.float64)).tobytes())
    words = np.frombuffer(digest.digest(), dtype=np.uint32).tolist()
    return np.random.SeedSequence([int(seed), int(index), *words])


def _log_ratios(occupancy: OccupancyGrid, robot_cells) -> FootprintScorer:
    """Footprint sums of log(p_j / psi) as :func:`~drake_belief.fuse` weighs the cells (the robot's cells counted
    as swept), each cell's ratio computed when a footprint first reaches it: no pass over the grid's other cells."""
    mask = flat = None
    if robot_cells is not None:
        mask, flat = cell_set(occupancy.grid, robot_cells, "robot_cells")
    return FootprintScorer.of_grid(occupancy, mask, flat)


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
    """``num_samples`` pose samples per type of non-zero probability, adapted to ``occupancy`` where it helps.

    Types with the same Gaussian (the filter gives every type the same Kalman
    steps) share their draws and proposal (common random numbers: their fused
    weights differ by the types' shapes, not by luck), adapted to the
    mixture of their likelihoods weighted by the type probabilities.

    Args:
        spec, type_probabilities, means, covariances, grid, num_samples: as
            :func:`drake_belief.hypotheses.sample_object`.
        seed: the draw's seed (:func:`sample_set_seed` gives one from the Gaussians).
        occupancy: the grid fusion will weigh the samples by (None: no adaptation).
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
    ratios = _log_ratios(occupancy, robot_cells) if occupancy is not None and options.adapt_to_grid else None
    groups: dict[bytes, list[int]] = {}
    for t in range(len(spec.types)):
        if probabilities[t] > 0.0:
            groups.setdefault(mean_array[t].tobytes() + covariance_array[t].tobytes(), []).append(t)
    per_type: dict[int, tuple] = {}
    adapted = np.zeros(len(spec.types), dtype=bool)
    for members in groups.values():
        mean, covariance = mean_array[members[0]], covariance_array[members[0]]
        parts_list = [spec.types[t].parts for t in members]
        masses = probabilities[members]
        log_mix = np.log(masses / masses.sum())
        draws = from_normals(pilot_normals, mean, covariance)
        log_prior = log_gaussian(draws, mean, covariance)
        log_proposal = log_prior
        caches = [{}]  # boxes shared by the types are voxelised once
        footprints = [pose_footprints(grid, parts, draws, caches[0]) for parts in parts_list]
        if ratios is not None and options.max_stages > 0:
            pilot_scores = [ratios.sums(prints[2], prints[3]) for prints in footprints]
            least = least_type_ess(np.zeros(num_samples), log_mix, pilot_scores, options.redraw_min_mass)
            if least < options.min_ess_fraction * num_samples:
                fit = adapt(
                    grid,
                    parts_list,
                    log_mix,
                    ratios,
                    mean,
                    covariance,
                    rng,
                    max(ADAPTATION_DRAWS, ADAPTATION_OVERSAMPLING * num_samples),
                    options,
                )
                if fit is not None:
                    draws, log_proposal, log_prior, footprints = final_set(
                        grid, parts_list, log_mix, ratios, mean, covariance, rng, fit, num_samples, options
                    )
                    adapted[members] = True
        log_w = log_prior - log_proposal
        weights = np.exp(log_w - np.max(log_w))
        weights /= weights.sum()
        for k, t in enumerate(members):
            per_type[t] = (draws, log_proposal, footprints[k], probabilities[t] * weights)
    chunks = {name: [] for name in ("indices", "sizes", "weights", "types", "poses", "matrices", "draws", "log_q")}
    for t in sorted(per_type):
        draws, log_proposal, (poses, matrices, indices, offsets), weights = per_type[t]
        chunks["indices"].append(indices)
        chunks["sizes"].append(np.diff(offsets))
        chunks["weights"].append(weights)
        chunks["types"].append(np.full(draws.shape[0], t, dtype=np.int64))
        chunks["poses"].append(poses)
        chunks["matrices"].append(matrices)
        chunks["draws"].append(draws)
        chunks["log_q"].append(log_proposal)
    sampled = _assemble(spec, grid, chunks)
    return PoseSampleSet(
        sampled,
        np.concatenate(chunks["draws"]),
        np.concatenate(chunks["log_q"]),
        mean_array.copy(),
        covariance_array.copy(),
        probabilities > 0,
        adapted,
        grid,
    )


def _assemble(spec: ObjectSpec, grid: VoxelGrid, chunks: dict, weights=None) -> SampledObject:
    offsets = np.zeros(sum(c.shape[0] for c in chunks["sizes"]) + 1, dtype=np.int64)
    np.cumsum(np.concatenate(chunks["sizes"]), out=offsets[1:])
    types = np.concatenate(chunks["types"])
    sampled_types = tuple((int(c[0]), c.shape[0]) for c in chunks["types"])

    def make_labels(kinds=sampled_types):  # (t, k), built when first read
        return [(t, k) for t, n in kinds for k in range(n)]

    belief = ObjectBelief.from_trusted_flat(
        np.concatenate(chunks["indices"]),
        offsets,
        np.concatenate(chunks["weights"]) if weights is None else weights,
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
    """The set's poses and footprints weighed for new Gaussians: P'(t) N(u; mu'_t, P'_t) / q_t(u), per type normalised.

    Exact importance weights (the proposal q is the set's own), so the fused
    posterior stays a consistent estimate however far the Gaussians moved;
    the ESS falls as they move, which :meth:`SamplingOptions.moved` bounds.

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
    weights = np.zeros(types.shape[0])
    for t in np.flatnonzero(sample_set.support):
        rows = types == t
        if probabilities[t] <= 0.0:
            continue
        log_w = log_gaussian(sample_set.draws[rows], mean_array[t], covariance_array[t]) - sample_set.log_proposal[rows]
        w = np.exp(log_w - np.max(log_w))
        weights[rows] = probabilities[t] * w / w.sum()
    matrices = belief.poses
    assert matrices is not None  # a sample set gives every sample its pose
    new_belief = ObjectBelief.from_trusted_flat(
        belief.footprint_indices,
        belief.footprint_offsets,
        weights,
        lambda old=belief: old.labels,
        belief.name,
        matrices,
        types,
        sample_set.grid,
    )
    return SampledObject(new_belief, sample_set.sampled.poses)
