"""Fusion of a dense pose belief with an occupancy grid, every anchor at once, by FFT.

For one :class:`~drake_belief.DensePoseBelief` this is Eqn 14 of the paper,

    P(k, a | z, w)  ∝  P(k, a | z) · prod_{t in T_k} (p_{a+t} / psi),

and the cell posterior is Eqn 6 with Eqn 10's object label,

    P(object covers cell j | z, w) = sum_k sum_{t in T_k} P(k, j - t | z, w).

The direct evaluation costs O(K · N · |T|) for N cells; here the log-likelihood
of every anchor at once is the cross-correlation of the per-cell log(p_j / psi)
with each template and the cell posterior is the convolution of the pose
posterior with the template, both by FFT (O(K · N log N)). A cell whose
p_j / psi is below ``exp(IMPOSSIBLE_LOG_RATIO)`` (p_j = 0: certainly free) rules out
exactly the anchors whose template covers it: a separate correlation of the
indicator of such cells counts them (an integer up to rounding, thresholded at
0.5), and the finite part carries 0 there.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import scipy.fft

from drake_belief._dense_kernels import convolve_templates, fft_shape
from drake_belief._log_odds import cell_log_ratios
from drake_belief.dense import DensePoseBelief
from drake_belief.errors import InconsistentEvidenceError, InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid

# log(p_j / psi) below this is "impossible" (the cell rules out every pose that covers it). Every cell whose
# p_j is positive in float64 has log(p_j / psi) >= log(5e-324) > -745, so only cells at p_j = 0 fall below.
IMPOSSIBLE_LOG_RATIO = -800.0

# scipy.fft worker threads when the caller names none: one, so that fusion's speed does not depend on how
# loaded the machine is (threaded numerical libraries slow down on a loaded machine).
DEFAULT_FFT_WORKERS = 1

# Shifted log weights below this are flushed to weight 0 before exponentiating: exp into the subnormal range
# (below 2.2e-308) is much slower on x86, and so is arithmetic on subnormals. Probabilities under about
# 1e-300 therefore come out as 0, where the direct sum gives subnormal numbers.
_LOG_SMALLEST_NORMAL = -708.0
_SMALLEST_NORMAL = float(np.finfo(np.float64).tiny)


class DenseObjectPosterior:
    """The fused distribution of one dense belief: P(k, a | z, w) for every bin and anchor.

    Attributes:
        belief: the :class:`DensePoseBelief` fused.
        probabilities: (K, nx, ny, nz) P(orientation k, anchor cell a | z, w), read-only.
        log_evidence: log of the normaliser sum_{k,a} P(k, a | z) exp(sum_t log(p_{a+t} / psi)).
    """

    __slots__ = ("belief", "probabilities", "log_evidence", "_snapshot", "_workers", "_overlap", "_log_scores")

    def __init__(
        self,
        belief: DensePoseBelief,
        probabilities: np.ndarray,
        snapshot: OccupancyGrid,
        log_evidence: float,
        workers: int,
    ):
        probabilities.setflags(write=False)
        self.belief = belief
        self.probabilities = probabilities
        self.log_evidence = log_evidence
        self._snapshot = snapshot  # shares the grid's read-only state arrays
        self._workers = workers
        self._overlap = None
        self._log_scores = None

    @property
    def log_scores(self) -> np.ndarray:
        """(K, nx, ny, nz) sum over the covered cells of log(p_j / psi), read-only.

        -inf where a covered cell is impossible or the shape would leave the
        grid. Computed when first asked for (the correlations once more, from
        the grid as it was fused), so that fusion writes one array, not two.
        """
        if self._log_scores is None:
            scores = dense_log_scores(self.belief, self._snapshot, workers=self._workers)
            scores.setflags(write=False)
            self._log_scores = scores
        return self._log_scores

    @property
    def name(self) -> str | None:
        return self.belief.name

    @property
    def workers(self) -> int:
        """The scipy.fft worker threads it was fused with (and computes :meth:`overlap` with)."""
        return self._workers

    @property
    def labels(self) -> tuple:
        return self.belief.labels

    def support_probabilities(self) -> np.ndarray:
        """(H,) P(pose | z, w) over the poses of :meth:`DensePoseBelief.support` (their hypothesis numbering)."""
        return self.probabilities.reshape(-1)[self.belief.support()]

    def orientation_probabilities(self) -> np.ndarray:
        """(K,) P(orientation bin k | z, w)."""
        return self.probabilities.reshape(self.probabilities.shape[0], -1).sum(axis=1)

    def overlap(self) -> np.ndarray:
        """P(object covers cell j | z, w), array of the grid's shape (computed once, read-only).

        The convolution of each bin's pose posterior with its template, summed
        over the bins, by FFT; clipped to [0, 1] (FFT rounding is ~1e-16).
        """
        if self._overlap is None:
            self._overlap = convolve_templates(self.belief.template_spectra, self.probabilities, self._workers)
            self._overlap.setflags(write=False)
        return self._overlap

    def __repr__(self) -> str:
        best = np.unravel_index(int(np.argmax(self.probabilities)), self.probabilities.shape)
        return (
            f"DenseObjectPosterior(name={self.name!r}, orientations={self.probabilities.shape[0]}, "
            f"best=(bin {self.labels[best[0]]!r}, anchor {tuple(int(v) for v in best[1:])}) "
            f"at {self.probabilities[best]:.3g})"
        )


def _correlate(
    belief: DensePoseBelief,
    occupancy: OccupancyGrid,
    workers: int,
    out: np.ndarray,
    log_prior: np.ndarray | None = None,
) -> tuple[float, float]:
    """Fill ``out`` (K, nx, ny, nz) bin by bin from the FFT correlations.

    Without ``log_prior``: the log scores sum_{t in T_k} log(p_{a+t} / psi), -inf
    where a covered cell is impossible or the shape would leave the grid;
    returns (their peak, nan).

    With ``log_prior``: the normalised posterior. Each bin's log weights
    (score + log prior) are exponentiated while the bin is fresh in cache,
    shifted by the running peak s_b (so every value is at most 1); a last pass
    scales bin b by exp(s_b - peak) / total. Returns (peak, total): the log
    normaliser is ``peak + log(total)``; a peak of -inf means every pose is ruled out.
    """
    shape = belief.grid_shape
    padded = fft_shape(shape)
    ratios = cell_log_ratios(occupancy)
    impossible = ratios < IMPOSSIBLE_LOG_RATIO
    any_impossible = bool(np.any(impossible))
    if any_impossible:
        ratios[impossible] = 0.0  # the finite part; the count of impossible cells is correlated on its own
    ratio_spectrum = cast(np.ndarray, scipy.fft.rfftn(ratios, s=padded, workers=workers))
    del ratios
    impossible_spectrum = (
        cast(np.ndarray, scipy.fft.rfftn(impossible.astype(np.float64), s=padded, workers=workers))
        if any_impossible
        else None
    )
    peak = -np.inf
    shifts = np.full(belief.num_orientations, -np.inf)
    sums = np.zeros(belief.num_orientations)
    product = None
    for bins, template_spectrum in belief.template_spectra.for_shape(padded, workers):
        ends = tuple(int(n - e + 1) for n, e in zip(shape, belief.extents[bins[0]]))
        inside = (slice(0, ends[0]), slice(0, ends[1]), slice(0, ends[2]))
        # Cross-correlation: score(a) = sum_t T(t) R(a + t)  <=>  R^ . conj(T^); no wrap-around reaches a
        # valid anchor, since its cells a + t all lie inside the grid.
        product = np.conjugate(template_spectrum, out=product)
        np.multiply(product, ratio_spectrum, out=product)
        block = cast(np.ndarray, scipy.fft.irfftn(product, s=padded, workers=workers))[inside]
        if impossible_spectrum is not None:
            np.conjugate(template_spectrum, out=product)
            np.multiply(product, impossible_spectrum, out=product)
            counts = cast(np.ndarray, scipy.fft.irfftn(product, s=padded, workers=workers))[inside]
            block[counts > 0.5] = -np.inf
        for b in bins:
            target = out[b]
            values = target[inside]
            if log_prior is None:
                values[...] = block
                peak = max(peak, float(values.max()))
                outside_value = -np.inf
            else:
                np.add(block, log_prior[b][inside], out=values)
                peak = max(peak, float(values.max()))
                shifts[b] = peak
                if peak > -np.inf:
                    np.subtract(values, peak, out=values)
                    np.putmask(values, values < _LOG_SMALLEST_NORMAL, -np.inf)
                    np.exp(values, out=values)
                    sums[b] = float(values.sum())
                else:
                    values[...] = 0.0
                outside_value = 0.0
            # Anchors where the shape would leave the grid: the faces beyond ``ends``.
            target[ends[0] :] = outside_value
            target[:, ends[1] :] = outside_value
            target[:, :, ends[2] :] = outside_value
    if log_prior is None or peak == -np.inf:
        return peak, np.nan
    with np.errstate(invalid="ignore"):
        factors = np.where(shifts > -np.inf, np.exp(shifts - peak), 0.0)
    total = float(np.dot(sums, factors))
    for b in range(belief.num_orientations):
        factor = factors[b] / total
        if factor == 0.0:
            out[b] = 0.0  # a bin whose every pose was ruled out before the peak was found
            continue
        if factor < 1.0:
            # Values whose product would be subnormal become 0 first (see _LOG_SMALLEST_NORMAL).
            np.putmask(out[b], out[b] < _SMALLEST_NORMAL / factor, 0.0)
        np.multiply(out[b], factor, out=out[b])
    return peak, total


def dense_log_scores(
    belief: DensePoseBelief, occupancy: OccupancyGrid, *, workers: int = DEFAULT_FFT_WORKERS
) -> np.ndarray:
    """sum_{t in T_k} log(p_{a+t} / psi) for every bin k and anchor a, by FFT cross-correlation.

    Returns:
        (K, nx, ny, nz) float64; -inf where a covered cell has log(p_j / psi) below
        :data:`IMPOSSIBLE_LOG_RATIO` (p_j = 0) and where the shape would leave the grid.
    """
    _check_fuse_arguments(belief, occupancy)
    scores = np.empty((belief.num_orientations, *belief.grid_shape))
    _correlate(belief, occupancy, _worker_count(workers), scores)
    return scores


def fuse_dense(
    belief: DensePoseBelief, occupancy: OccupancyGrid, *, workers: int = DEFAULT_FFT_WORKERS
) -> DenseObjectPosterior:
    """Fuse one dense pose belief with an occupancy grid (Eqn 14 for one object, every anchor at once).

    The log-weights ``log P(k, a | z) + sum_t log(p_{a+t} / psi)`` are shifted
    by a peak, exponentiated and normalised as :func:`drake_belief.fuse` does
    for an explicit hypothesis list; here each bin is exponentiated as soon as
    its correlation is done, against the running peak, and rescaled at the end
    (the same values to a few ulps; probabilities below about 1e-300, which
    the direct sum gives as subnormal numbers, come out as 0).

    Args:
        belief: the dense belief; its prior's grid shape must be the grid's.
        occupancy: the metric filter; swept cells count at ``swept_occupancy``.
        workers: scipy.fft worker threads (a positive integer).

    Returns:
        A :class:`DenseObjectPosterior`.

    Raises:
        TypeError: ``belief`` is not a :class:`DensePoseBelief` or ``occupancy`` not an OccupancyGrid.
        InvalidParameterError: a grid of another shape than the belief's, a bad ``workers``.
        InconsistentEvidenceError: every pose with prior mass covers a cell known to be free.
    """
    _check_fuse_arguments(belief, occupancy)
    occupancy = occupancy.copy()  # one state for the scores and the posterior, whatever another thread does
    workers = _worker_count(workers)
    probabilities = np.empty((belief.num_orientations, *belief.grid_shape))
    peak, total = _correlate(belief, occupancy, workers, probabilities, log_prior=belief.log_prior())
    if peak == -np.inf:
        raise InconsistentEvidenceError([0], [belief.display_name(0)], "every pose covers a cell known to be free")
    return DenseObjectPosterior(belief, probabilities, occupancy.copy(), peak + math.log(total), workers)


def _check_fuse_arguments(belief, occupancy) -> None:
    if not isinstance(belief, DensePoseBelief):
        raise InvalidTypeError(f"belief must be a DensePoseBelief, got {type(belief).__name__}")
    if not isinstance(occupancy, OccupancyGrid):
        raise InvalidTypeError(f"occupancy must be an OccupancyGrid, got {type(occupancy).__name__}")
    belief.check_grid(occupancy.grid)


def _worker_count(workers) -> int:
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameterError(f"workers must be a positive integer, got {workers!r}")
    return int(workers)


__all__ = [
    "DEFAULT_FFT_WORKERS",
    "IMPOSSIBLE_LOG_RATIO",
    "DenseObjectPosterior",
    "dense_log_scores",
    "fuse_dense",
]
