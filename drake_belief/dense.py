"""Dense pose beliefs: every grid cell as an anchor, for each of K orientation bins.

A :class:`DensePoseBelief` is the filter's distribution over one object's pose
when the pose is known only coarsely: for each orientation bin k the object's
cells are a voxel template ``templates[k]`` (bool, anchored at its cell
(0, 0, 0)), and the belief holds P(x = (k, a) | z) for every anchor cell a of
the grid. The object then covers the cells ``a + t`` for every set cell t of
``templates[k]``; anchors where the shape would leave the grid are excluded (their
prior must be zero).

Fusing it with an occupancy grid is Eqn 14 of the paper for one object,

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
from collections.abc import Hashable, Sequence

import numpy as np
import scipy.fft

from drake_belief._jit import njit
from drake_belief.belief import ObjectBelief
from drake_belief.errors import (
    InconsistentEvidenceError,
    InvalidGeometryError,
    InvalidHypothesesError,
    InvalidParameterError,
)
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import voxelise_boxes
from drake_belief.poses import pose_to_matrix
from drake_belief.voxel_grid import VoxelGrid

ArrayLike = np.typing.ArrayLike

# log(p_j / psi) below this is "impossible" (the cell rules out every pose that covers it). Every cell whose
# p_j is positive in float64 has log(p_j / psi) >= log(5e-324) > -745, so only cells at p_j = 0 fall below.
IMPOSSIBLE_LOG_RATIO = -800.0

# scipy.fft worker threads when the caller names none: one, so that fusion's speed does not depend on how
# loaded the machine is (threaded numerical libraries were 2-3x slower on a loaded 2-core machine).
DEFAULT_FFT_WORKERS = 1

# Shifted log weights below this are flushed to weight 0 before exponentiating: exp into the subnormal range
# (below 2.2e-308) is ~70x slower on x86, and so is arithmetic on subnormals. Probabilities under about
# 1e-300 therefore come out as 0, where the direct sum gives subnormal numbers.
_LOG_SMALLEST_NORMAL = -708.0
_SMALLEST_NORMAL = float(np.finfo(np.float64).tiny)

# A belief keeps the FFTs of its distinct templates (for one FFT shape) while they take at most this many
# bytes (16 distinct 128^3 templates: 272 MB); larger sets are transformed anew on every fusion.
TEMPLATE_SPECTRA_CACHE_BYTES = 512 * 2**20

# Tolerance (metres) of the voxelisation's inside test, as in drake_belief.footprints.
_TOLERANCE = 1e-9


# -- validation helpers ----------------------------------------------------------------------------------------
def _as_templates(templates: ArrayLike) -> np.ndarray:
    array = np.asarray(templates)
    if array.dtype != np.bool_:
        raise InvalidGeometryError(f"templates must be a bool array (K, tx, ty, tz), got dtype {array.dtype}")
    if array.ndim != 4:
        raise InvalidGeometryError(f"templates must have shape (K, tx, ty, tz), got shape {array.shape}")
    if array.shape[0] == 0:
        raise InvalidHypothesesError("templates has K = 0 orientation bins; a dense belief needs at least one")
    if 0 in array.shape[1:]:
        raise InvalidGeometryError(f"templates has an empty voxel extent: shape {array.shape}")
    empty = ~array.reshape(array.shape[0], -1).any(axis=1)
    if np.any(empty):
        raise InvalidGeometryError(f"templates[{int(np.argmax(empty))}] is empty: it covers no cell")
    return np.array(array, dtype=bool, order="C")


def template_extents(templates: ArrayLike) -> np.ndarray:
    """(K, 3) int64: along each axis, one past the highest set cell of each template.

    Anchor a of bin k keeps the shape inside a grid of shape n exactly when
    ``a + extents[k] <= n`` on every axis.
    """
    array = _as_templates(templates)
    extents = np.zeros((array.shape[0], 3), dtype=np.int64)
    for axis in range(3):
        other = tuple(ax for ax in (1, 2, 3) if ax != axis + 1)
        occupied = array.any(axis=other)  # (K, t_axis)
        extents[:, axis] = occupied.shape[1] - np.argmax(occupied[:, ::-1], axis=1)
    return extents


def valid_anchors(templates: ArrayLike, shape: Sequence[int]) -> np.ndarray:
    """Bool (K, nx, ny, nz): the anchors at which each template stays inside a grid of ``shape``."""
    extents = template_extents(templates)
    grid_shape = _grid_shape(shape)
    _check_fits(extents, grid_shape)
    mask = np.zeros((extents.shape[0], *grid_shape), dtype=bool)
    for k, extent in enumerate(extents):
        ends = [n - e + 1 for n, e in zip(grid_shape, extent)]
        mask[k, : ends[0], : ends[1], : ends[2]] = True
    return mask


def _grid_shape(shape) -> tuple[int, int, int]:
    if isinstance(shape, VoxelGrid):
        return shape.shape
    try:
        values = tuple(int(n) for n in shape)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"grid shape must be three positive integers, got {shape!r}") from None
    if len(values) != 3 or min(values) < 1:
        raise InvalidParameterError(f"grid shape must be three positive integers, got {shape!r}")
    return values


def _check_fits(extents: np.ndarray, grid_shape: tuple[int, int, int]) -> None:
    too_big = np.any(extents > np.array(grid_shape), axis=1)
    if np.any(too_big):
        k = int(np.argmax(too_big))
        raise InvalidGeometryError(
            f"templates[{k}] spans {tuple(int(v) for v in extents[k])} cells, larger than the grid {grid_shape}"
        )


# -- the belief --------------------------------------------------------------------------------------------------
class DensePoseBelief:
    """The filter's distribution over one object's pose on a dense grid of anchors.

    Hypothesis (k, a): the object in orientation bin k, its template's cell
    (0, 0, 0) at grid cell a, covering the cells ``a + t`` for each set cell t of
    ``templates[k]``.

    Args:
        templates: bool (K, tx, ty, tz): one voxel template per orientation bin,
            anchored at its cell (0, 0, 0); none may be empty or larger than the grid.
        prior: (K, nx, ny, nz) non-negative finite P(k, a | z), not all zero,
            and zero wherever the shape would leave the grid (see
            :func:`valid_anchors`); normalised. ``prior.shape[1:]`` is the grid shape.
        name: the object's name (used in messages).
        labels: optional label per orientation bin (for example its yaw); by
            default the bin index.

    Raises:
        InvalidGeometryError: templates not a bool (K, tx, ty, tz) array, an empty
            template, a template larger than the grid.
        InvalidHypothesesError: K = 0; a prior of the wrong shape, with negative,
            NaN or infinite entries, all zero, or non-zero where the shape would
            leave the grid; labels of the wrong length.
    """

    __slots__ = (
        "_templates",
        "_prior",
        "_name",
        "_labels",
        "_extents",
        "_log_prior",
        "_spectra",
        "_support",
        "_covered",
    )

    def __init__(
        self,
        templates: ArrayLike,
        prior: ArrayLike,
        name: str | None = None,
        labels: Sequence[Hashable] | None = None,
    ):
        template_array = _as_templates(templates)
        count = template_array.shape[0]
        try:
            prior_array = np.array(prior, dtype=np.float64, order="C")
        except (TypeError, ValueError):
            raise InvalidHypothesesError(f"prior must be an array of numbers, got {type(prior).__name__}") from None
        if prior_array.ndim != 4 or prior_array.shape[0] != count:
            raise InvalidHypothesesError(
                f"prior must have shape (K={count}, nx, ny, nz) to match templates, got shape {prior_array.shape}"
            )
        if 0 in prior_array.shape:
            raise InvalidHypothesesError(f"prior has no cells: shape {prior_array.shape}")
        grid_shape = prior_array.shape[1:]
        extents = template_extents(template_array)
        _check_fits(extents, grid_shape)
        bad = ~np.isfinite(prior_array)
        if np.any(bad):
            where = tuple(int(v) for v in np.argwhere(bad)[0])
            raise InvalidHypothesesError(
                f"prior must be finite; got {float(prior_array[where])!r} at prior{list(where)}"
            )
        negative = prior_array < 0
        if np.any(negative):
            where = tuple(int(v) for v in np.argwhere(negative)[0])
            raise InvalidHypothesesError(
                f"prior must be non-negative; got {float(prior_array[where])!r} at prior{list(where)}"
            )
        outside = (prior_array != 0) & ~valid_anchors(template_array, grid_shape)
        if np.any(outside):
            where = tuple(int(v) for v in np.argwhere(outside)[0])
            raise InvalidHypothesesError(
                f"prior{list(where)} is {float(prior_array[where])!r}, but there templates[{where[0]}] (extent "
                f"{tuple(int(v) for v in extents[where[0]])}) would leave the grid {grid_shape}; it must be 0"
            )
        total = float(prior_array.sum())
        if not total > 0.0:
            raise InvalidHypothesesError(f"prior is all zero (shape {prior_array.shape})")
        if abs(total - 1.0) > 1e-12:
            prior_array /= total
        if labels is None:
            label_tuple = tuple(range(count))
        else:
            label_tuple = tuple(labels)
            if len(label_tuple) != count:
                raise InvalidHypothesesError(f"labels has {len(label_tuple)} entries for {count} orientation bins")
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a str or None, got {name!r}")
        for array in (template_array, prior_array, extents):
            array.setflags(write=False)
        self._templates = template_array
        self._prior = prior_array
        self._name = name
        self._labels = label_tuple
        self._extents = extents
        self._log_prior = None
        self._spectra: dict = {}
        self._support = None
        self._covered = None

    # -- access ----------------------------------------------------------------------------------------------
    @property
    def templates(self) -> np.ndarray:
        """bool (K, tx, ty, tz), read-only."""
        return self._templates

    @property
    def prior(self) -> np.ndarray:
        """Normalised P(k, a | z), (K, nx, ny, nz), read-only."""
        return self._prior

    @property
    def probabilities(self) -> np.ndarray:
        """Same as :attr:`prior` (the name :class:`~drake_belief.ObjectBelief` uses)."""
        return self._prior

    @property
    def name(self) -> str | None:
        return self._name

    @property
    def labels(self) -> tuple:
        """One label per orientation bin."""
        return self._labels

    @property
    def num_orientations(self) -> int:
        return self._templates.shape[0]

    @property
    def grid_shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self._prior.shape[1:])

    @property
    def num_hypotheses(self) -> int:
        """K · nx · ny · nz: every (bin, anchor) pair, valid or not."""
        return int(self._prior.size)

    @property
    def extents(self) -> np.ndarray:
        """(K, 3) see :func:`template_extents`."""
        return self._extents

    def display_name(self, index: int) -> str:
        return self._name if self._name is not None else str(index)

    def log_prior(self) -> np.ndarray:
        """log P(k, a | z) (-inf where the prior is 0), computed once, read-only."""
        if self._log_prior is None:
            with np.errstate(divide="ignore"):
                values = np.log(self._prior)
            values.setflags(write=False)
            self._log_prior = values
        return self._log_prior

    def template_cells(self, k: int) -> np.ndarray:
        """(M, 3) int64 offsets of the cells that bin k covers, relative to the anchor."""
        return np.argwhere(self._templates[k]).astype(np.int64)

    def check_grid(self, grid: VoxelGrid) -> None:
        """Raise InvalidParameterError unless the belief's anchors are the cells of ``grid``."""
        if tuple(grid.shape) != self.grid_shape:
            where = f" of object {self._name!r}" if self._name is not None else ""
            raise InvalidParameterError(
                f"dense belief{where} has prior over a grid of shape {self.grid_shape}, but the grid is {grid.shape}"
            )

    def support(self) -> np.ndarray:
        """Flat indices into ``prior`` (C order of (k, a)) of the poses with prior above 0, read-only, cached.

        :func:`drake_belief.fuse` numbers a dense object's hypotheses this way
        wherever it needs them one by one (a group's joint or samples, the
        planning queries): hypothesis h is the pose ``support()[h]``, the h-th
        hypothesis of :meth:`to_object_belief`.
        """
        if self._support is None:
            values = np.flatnonzero(self._prior.reshape(-1) > 0.0)
            values.setflags(write=False)
            self._support = values
        return self._support

    def covered_cells(self) -> np.ndarray:
        """Sorted flat grid cells that some pose with prior above 0 covers (read-only, cached).

        The prior's support dilated by each bin's template: the convolution of
        the support's indicator with the template (by FFT, one worker),
        thresholded at 0.5 (the exact sums are integers).
        """
        if self._covered is None:
            indicator = (self._prior > 0.0).astype(np.float64)
            counts = _dense_overlap(self, indicator, 1, clip=False)
            values = np.flatnonzero(counts.reshape(-1) > 0.5)
            values.setflags(write=False)
            self._covered = values
        return self._covered

    def poses_meeting(self, cells: np.ndarray, values: np.ndarray | None = None) -> np.ndarray:
        """For every pose (k, a): does its footprint hold one of ``cells``, or the sum of ``values`` over them.

        Args:
            cells: flat grid cell indices (unique).
            values: optional float per cell; without it the result is bool.

        Returns:
            (K, nx, ny, nz): bool [a + T_k meets ``cells``] (the cell set
            dilated by -T_k), or the float sum over t in T_k of values[a + t]
            where a + t is in ``cells``. Exact (a compiled loop over
            |cells| · |T_k| per bin, no FFT).
        """
        flat = np.asarray(cells, dtype=np.int64).reshape(-1)
        ijk = np.stack(np.unravel_index(flat, self.grid_shape), axis=1).astype(np.int64)
        weights = np.ones(flat.shape[0]) if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
        out = np.zeros((self.num_orientations, *self.grid_shape))
        for k in range(self.num_orientations):
            _anchor_sums(ijk, weights, self.template_cells(k), out[k])
        return out > 0.5 if values is None else out

    def to_object_belief(self, min_probability: float = 0.0, hypotheses: np.ndarray | None = None) -> ObjectBelief:
        """The same belief as an explicit hypothesis list (the paper's direct form).

        One hypothesis per (k, a) with prior above ``min_probability``, labelled
        ``(k, i, j, l)``, in C order of (k, a). Its size is K · N · |T| cell
        indices: only for small grids (or with a threshold).

        Args:
            min_probability: poses with prior at most this are left out.
            hypotheses: optional indices into :meth:`support`: only those poses
                (in that order; ``min_probability`` is then ignored), with their
                prior probabilities (not renormalised).
        """
        if hypotheses is not None:
            return self._subset_belief(np.asarray(hypotheses, dtype=np.int64).reshape(-1))
        keep = self._prior > min_probability
        labels, chunks, sizes = [], [], []
        shape = self.grid_shape
        for k in range(self.num_orientations):
            anchors = np.argwhere(keep[k])
            if anchors.shape[0] == 0:
                continue
            offsets = self.template_cells(k)
            cells = anchors[:, None, :] + offsets[None, :, :]  # (A, M, 3), inside the grid
            flat = np.ravel_multi_index(cells.reshape(-1, 3).T, shape).reshape(anchors.shape[0], -1)
            chunks.append(np.sort(flat, axis=1).reshape(-1))
            sizes.append(np.full(anchors.shape[0], offsets.shape[0], dtype=np.int64))
            labels.extend((k, int(a[0]), int(a[1]), int(a[2])) for a in anchors)
        sizes_array = np.concatenate(sizes)
        offsets_array = np.zeros(sizes_array.shape[0] + 1, dtype=np.int64)
        np.cumsum(sizes_array, out=offsets_array[1:])
        probabilities = self._prior[keep]
        return ObjectBelief.from_flat(
            np.concatenate(chunks), offsets_array, probabilities, labels=labels, name=self._name
        )

    def _subset_belief(self, hypotheses: np.ndarray) -> ObjectBelief:
        poses = self.support()[hypotheses]
        k, i, j, l_ = np.unravel_index(poses, self._prior.shape)
        shape = self.grid_shape
        sizes = np.array([int(self._templates[b].sum()) for b in range(self.num_orientations)], dtype=np.int64)
        offsets = np.zeros(poses.shape[0] + 1, dtype=np.int64)
        np.cumsum(sizes[k], out=offsets[1:])
        indices = np.empty(offsets[-1], dtype=np.int64)
        anchors = np.stack([i, j, l_], axis=1)
        for b in range(self.num_orientations):
            rows = np.flatnonzero(k == b)
            if rows.shape[0] == 0:
                continue
            cells = anchors[rows][:, None, :] + self.template_cells(b)[None, :, :]
            flat = np.sort(np.ravel_multi_index(cells.reshape(-1, 3).T, shape).reshape(rows.shape[0], -1), axis=1)
            positions = offsets[rows][:, None] + np.arange(sizes[b])[None, :]
            indices[positions.reshape(-1)] = flat.reshape(-1)
        labels = [(int(a), int(b), int(c), int(d)) for a, b, c, d in zip(k, i, j, l_)]
        return ObjectBelief.from_flat(indices, offsets, self._prior.reshape(-1)[poses], labels=labels, name=self._name)

    def __repr__(self) -> str:
        return (
            f"DensePoseBelief(name={self._name!r}, orientations={self.num_orientations}, "
            f"grid_shape={self.grid_shape}, template_shape={self._templates.shape[1:]})"
        )


# -- building templates and priors --------------------------------------------------------------------------------
def _resolution_and_yaws(resolution, yaws) -> tuple[float, np.ndarray]:
    """A checked cell size, and the yaw of every bin: ``yaws`` bins evenly spaced, or the given yaws."""
    res = float(resolution)
    if not math.isfinite(res) or res <= 0:
        raise InvalidGeometryError(f"resolution must be positive and finite, got {resolution!r}")
    if isinstance(yaws, (int, np.integer)) and not isinstance(yaws, bool):
        if yaws < 1:
            raise InvalidGeometryError(f"yaws must be a bin count >= 1 or an array of yaws, got {yaws!r}")
        return res, 2.0 * np.pi * np.arange(int(yaws)) / int(yaws)
    yaw_array = np.asarray(yaws, dtype=np.float64).reshape(-1)
    if yaw_array.size == 0 or not np.all(np.isfinite(yaw_array)):
        raise InvalidGeometryError(f"yaws must be finite and not empty, got {yaws!r}")
    return res, yaw_array


def box_templates(size: ArrayLike, resolution: float, yaws: int | ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Voxel templates of a box at several yaws (rotations about z), for :class:`DensePoseBelief`.

    A cell is covered when its centre lies in the box (boundary included), the
    rule of :func:`drake_belief.box_footprint`. The box centre sits on a cell
    corner along an axis where the box spans an even number of cells at yaw 0,
    on a cell centre where odd, so an axis-aligned box of ``n`` cells covers
    exactly ``n`` cells; each template is shifted so that its lowest covered
    cell on each axis is 0, and all are padded to one common shape.

    Args:
        size: full edge lengths (x, y, z) of the box in metres.
        resolution: the grid's cell edge in metres.
        yaws: the yaw of each bin in radians, or a bin count K for yaws
            ``2 pi k / K``.

    Returns:
        ``(templates, centers)``: bool (K, tx, ty, tz), and (K, 3) the box
        centre relative to the centre of the anchor cell, in metres (the box is
        centred at ``grid.cell_center(a) + centers[k]`` in hypothesis (k, a)).

    Raises:
        InvalidGeometryError: a non-positive or non-finite size or resolution, no
            yaws or a non-finite yaw.
    """
    sizes = np.asarray(size, dtype=np.float64).reshape(-1)
    if sizes.shape != (3,) or not np.all(np.isfinite(sizes)) or np.any(sizes <= 0):
        raise InvalidGeometryError(f"box size must be three positive finite numbers, got {size!r}")
    res, yaw_array = _resolution_and_yaws(resolution, yaws)
    half = sizes / 2.0
    cells_at_zero = np.round(sizes / res).astype(np.int64)
    phase = np.where(cells_at_zero % 2 == 1, 0.5, 0.0)  # box centre in cell units, within cell 0
    radius = float(np.hypot(half[0], half[1]))
    reach = np.array([radius, radius, half[2]]) / res + 2.0
    axes = [np.arange(-int(np.ceil(r)) - 1, int(np.ceil(r)) + 2) for r in reach]
    ijk = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    relative = (ijk + 0.5 - phase) * res  # cell centres relative to the box centre, metres
    cell_sets, lows = [], []
    for yaw in yaw_array:
        c, s = math.cos(yaw), math.sin(yaw)
        body_x = c * relative[:, 0] + s * relative[:, 1]
        body_y = -s * relative[:, 0] + c * relative[:, 1]
        inside = (
            (np.abs(body_x) <= half[0] + _TOLERANCE)
            & (np.abs(body_y) <= half[1] + _TOLERANCE)
            & (np.abs(relative[:, 2]) <= half[2] + _TOLERANCE)
        )
        cells = ijk[inside]
        if cells.shape[0] == 0:
            raise InvalidGeometryError(f"box of size {sizes.tolist()} covers no cell centre at resolution {res}")
        low = cells.min(axis=0)
        cell_sets.append(cells - low)
        lows.append(low)
    shape = np.max([cells.max(axis=0) + 1 for cells in cell_sets], axis=0)
    templates = np.zeros((len(cell_sets), *shape), dtype=bool)
    for k, cells in enumerate(cell_sets):
        templates[k, cells[:, 0], cells[:, 1], cells[:, 2]] = True
    # The anchor cell is ijk = low; its centre is at (low + 0.5) cells, the box centre at ``phase``.
    centers = (phase[None, :] - (np.array(lows) + 0.5)) * res
    return templates, centers


def uniform_pose_prior(templates: ArrayLike, shape: Sequence[int] | VoxelGrid) -> np.ndarray:
    """(K, nx, ny, nz): equal probability for every bin and every anchor where the shape stays in the grid."""
    mask = valid_anchors(templates, shape)
    return mask / float(mask.sum())


def gaussian_pose_prior(
    templates: ArrayLike,
    grid: VoxelGrid,
    mean: ArrayLike,
    stddev: float | ArrayLike,
    centers: ArrayLike | None = None,
    orientation_weights: ArrayLike | None = None,
) -> np.ndarray:
    """(K, nx, ny, nz): a Gaussian over the object's centre in each bin, zero where the shape would leave the grid.

    The object's centre in hypothesis (k, a) is ``grid.cell_center(a) + centers[k]``
    (``centers`` from :func:`box_templates`; by default the anchor cell's centre).

    Args:
        templates: bool (K, tx, ty, tz).
        grid: the voxel grid of the anchors.
        mean: (3,) mean of the centre in the world frame.
        stddev: standard deviation in metres, one number or one per axis (positive).
        centers: optional (K, 3) centre offsets.
        orientation_weights: optional (K,) non-negative weight of each bin (default equal).

    Raises:
        InvalidParameterError: bad mean, stddev, centers or weights, or a prior
            that vanishes on every anchor where the shape fits.
    """
    mask = valid_anchors(templates, grid)
    count = mask.shape[0]
    mean_array = np.asarray(mean, dtype=np.float64).reshape(-1)
    if mean_array.shape != (3,) or not np.all(np.isfinite(mean_array)):
        raise InvalidParameterError(f"mean must be three finite numbers, got {mean!r}")
    sigma = (
        np.broadcast_to(np.asarray(stddev, dtype=np.float64).reshape(-1), (3,)) if np.size(stddev) in (1, 3) else None
    )
    if sigma is None or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        raise InvalidParameterError(f"stddev must be one or three positive finite numbers, got {stddev!r}")
    offsets = np.zeros((count, 3)) if centers is None else np.asarray(centers, dtype=np.float64)
    if offsets.shape != (count, 3) or not np.all(np.isfinite(offsets)):
        raise InvalidParameterError(f"centers must be a finite ({count}, 3) array, got shape {np.shape(centers)}")
    weights = np.ones(count) if orientation_weights is None else np.asarray(orientation_weights, dtype=np.float64)
    if weights.shape != (count,) or not np.all(np.isfinite(weights)) or np.any(weights < 0) or weights.sum() <= 0:
        raise InvalidParameterError(
            f"orientation_weights must be {count} non-negative finite numbers, not all zero, "
            f"got {orientation_weights!r}"
        )
    axes = [grid.origin[a] + (np.arange(n) + 0.5) * grid.resolution for a, n in enumerate(grid.shape)]
    log_prior = np.full(mask.shape, -np.inf)
    with np.errstate(divide="ignore"):
        log_weights = np.log(weights)
    for k in range(count):
        terms = [-0.5 * ((axes[a] + offsets[k, a] - mean_array[a]) / sigma[a]) ** 2 for a in range(3)]
        values = terms[0][:, None, None] + terms[1][None, :, None] + terms[2][None, None, :] + log_weights[k]
        log_prior[k] = np.where(mask[k], values, -np.inf)
    peak = float(log_prior.max())
    if peak == -np.inf:
        raise InvalidParameterError("the Gaussian prior is zero on every anchor where the shape fits the grid")
    prior = np.exp(log_prior - peak)
    return prior / prior.sum()


# -- fusion ----------------------------------------------------------------------------------------------------
def _log_sigmoid(log_odds: np.ndarray) -> np.ndarray:
    """log(1 / (1 + exp(-l))), stable for large |l| and exact at +-inf (the formula of fusion's cell ratios)."""
    values = np.asarray(log_odds, dtype=np.float64)
    with np.errstate(over="ignore"):
        return np.minimum(values, 0.0) - np.log1p(np.exp(-np.abs(values)))


def grid_log_ratios(occupancy: OccupancyGrid) -> np.ndarray:
    """log(p_j / psi) of every cell, array of ``grid.shape``, swept cells at ``swept_occupancy``.

    The same formula as fusion's per-cell ratios: psi is the prior as the grid
    stores it (float32 log-odds), so an untouched cell gives exactly 0.
    """
    log_odds = occupancy.log_odds.astype(np.float64)
    swept = occupancy.swept
    if np.any(swept):
        swept_log_odds = np.log(occupancy.swept_occupancy) - np.log1p(-occupancy.swept_occupancy)
        log_odds[swept] = swept_log_odds
    return _log_sigmoid(log_odds) - float(_log_sigmoid(np.float64(occupancy.prior_log_odds)))


def _fft_shape(shape: tuple[int, int, int]) -> tuple[int, ...]:
    # The grid's own shape already avoids wrap-around (a valid anchor's cells never pass the grid's end);
    # padding only rounds up to sizes the FFT handles fast.
    return tuple(scipy.fft.next_fast_len(int(n), real=True) for n in shape)


def _template_spectrum(template: np.ndarray, fft_shape: tuple[int, ...], workers: int) -> np.ndarray:
    """rfftn of the template zero-padded to ``fft_shape``, pruned: each pass transforms only non-zero lines."""
    spectrum = scipy.fft.rfft(template.astype(np.float64), n=fft_shape[2], axis=2, workers=workers)
    spectrum = scipy.fft.fft(spectrum, n=fft_shape[1], axis=1, workers=workers)
    return scipy.fft.fft(spectrum, n=fft_shape[0], axis=0, workers=workers)


def _template_spectra(belief: DensePoseBelief, fft_shape: tuple[int, ...], workers: int):
    """(bins, spectrum) for each distinct template; kept on the belief when they fit the cache bound."""
    groups = _unique_templates(belief.templates)
    cached = belief._spectra.get(fft_shape)
    if cached is not None:
        return cached
    spectrum_bytes = 16 * fft_shape[0] * fft_shape[1] * (fft_shape[2] // 2 + 1)
    if len(groups) * spectrum_bytes > TEMPLATE_SPECTRA_CACHE_BYTES:
        return ((bins, _template_spectrum(belief.templates[bins[0]], fft_shape, workers)) for bins in groups)
    spectra = []
    for bins in groups:
        spectrum = _template_spectrum(belief.templates[bins[0]], fft_shape, workers)
        spectrum.setflags(write=False)
        spectra.append((bins, spectrum))
    belief._spectra.clear()
    belief._spectra[fft_shape] = spectra
    return spectra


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
            self._overlap = _dense_overlap(self.belief, self.probabilities, self._workers)
            self._overlap.setflags(write=False)
        return self._overlap

    def __repr__(self) -> str:
        best = np.unravel_index(int(np.argmax(self.probabilities)), self.probabilities.shape)
        return (
            f"DenseObjectPosterior(name={self.name!r}, orientations={self.probabilities.shape[0]}, "
            f"best=(bin {self.labels[best[0]]!r}, anchor {tuple(int(v) for v in best[1:])}) "
            f"at {self.probabilities[best]:.3g})"
        )


@njit
def _anchor_sums(cells, values, offsets, out):  # pragma: no cover (compiled)
    """out[c - t] += values[c] for every cell c and template offset t with c - t inside the grid."""
    nx, ny, nz = out.shape
    for n in range(cells.shape[0]):
        for m in range(offsets.shape[0]):
            a0 = cells[n, 0] - offsets[m, 0]
            a1 = cells[n, 1] - offsets[m, 1]
            a2 = cells[n, 2] - offsets[m, 2]
            if 0 <= a0 < nx and 0 <= a1 < ny and 0 <= a2 < nz:
                out[a0, a1, a2] += values[n]


def _dense_overlap(belief: DensePoseBelief, probabilities: np.ndarray, workers: int, clip: bool = True) -> np.ndarray:
    shape = belief.grid_shape
    fft_shape = _fft_shape(shape)
    total = None
    for bins, template_spectrum in _template_spectra(belief, fft_shape, workers):
        # Bins with one template share one convolution: of the sum of their pose posteriors.
        poses = probabilities[bins[0]] if len(bins) == 1 else probabilities[bins].sum(axis=0)
        if not np.any(poses):
            continue
        spectrum = scipy.fft.rfftn(poses, s=fft_shape, workers=workers)
        spectrum *= template_spectrum
        total = spectrum if total is None else np.add(total, spectrum, out=total)
    if total is None:
        return np.zeros(shape)
    values = scipy.fft.irfftn(total, s=fft_shape, workers=workers, overwrite_x=True)[: shape[0], : shape[1], : shape[2]]
    return np.clip(values, 0.0, 1.0) if clip else values


def _unique_templates(templates: np.ndarray) -> list[list[int]]:
    """Bins grouped by identical template (a box at yaw and yaw + pi, say): each group needs one correlation."""
    groups: dict[bytes, list[int]] = {}
    for k in range(templates.shape[0]):
        groups.setdefault(templates[k].tobytes(), []).append(k)
    return list(groups.values())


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
    fft_shape = _fft_shape(shape)
    ratios = grid_log_ratios(occupancy)
    impossible = ratios < IMPOSSIBLE_LOG_RATIO
    any_impossible = bool(np.any(impossible))
    if any_impossible:
        ratios[impossible] = 0.0  # the finite part; the count of impossible cells is correlated on its own
    ratio_spectrum = scipy.fft.rfftn(ratios, s=fft_shape, workers=workers)
    del ratios
    impossible_spectrum = (
        scipy.fft.rfftn(impossible.astype(np.float64), s=fft_shape, workers=workers) if any_impossible else None
    )
    peak = -np.inf
    shifts = np.full(belief.num_orientations, -np.inf)
    sums = np.zeros(belief.num_orientations)
    product = None
    for bins, template_spectrum in _template_spectra(belief, fft_shape, workers):
        ends = tuple(int(n - e + 1) for n, e in zip(shape, belief.extents[bins[0]]))
        inside = (slice(0, ends[0]), slice(0, ends[1]), slice(0, ends[2]))
        # Cross-correlation: score(a) = sum_t T(t) R(a + t)  <=>  R^ . conj(T^); no wrap-around reaches a
        # valid anchor, since its cells a + t all lie inside the grid.
        product = np.conjugate(template_spectrum, out=product)
        np.multiply(product, ratio_spectrum, out=product)
        block = scipy.fft.irfftn(product, s=fft_shape, workers=workers)[inside]
        if any_impossible:
            np.conjugate(template_spectrum, out=product)
            np.multiply(product, impossible_spectrum, out=product)
            counts = scipy.fft.irfftn(product, s=fft_shape, workers=workers)[inside]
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
    workers = _worker_count(workers)
    probabilities = np.empty((belief.num_orientations, *belief.grid_shape))
    peak, total = _correlate(belief, occupancy, workers, probabilities, log_prior=belief.log_prior())
    if peak == -np.inf:
        raise InconsistentEvidenceError([0], [belief.display_name(0)], "every pose covers a cell known to be free")
    return DenseObjectPosterior(belief, probabilities, occupancy.copy(), peak + math.log(total), workers)


def _check_fuse_arguments(belief, occupancy) -> None:
    if not isinstance(belief, DensePoseBelief):
        raise TypeError(f"belief must be a DensePoseBelief, got {type(belief).__name__}")
    if not isinstance(occupancy, OccupancyGrid):
        raise TypeError(f"occupancy must be an OccupancyGrid, got {type(occupancy).__name__}")
    belief.check_grid(occupancy.grid)


def _worker_count(workers) -> int:
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameterError(f"workers must be a positive integer, got {workers!r}")
    return int(workers)


# -- dense beliefs of multi-box object types -------------------------------------------------------------------
# Where the object frame's origin sits inside its anchor-side cell while voxelising a type (in cells, per axis):
# a quarter cell off the centre, so that no axis-aligned face of a box centred on the origin lies on a cell
# centre (a box of n cells along an axis then covers exactly n cells, as box_templates arranges by parity).
_OBJECT_ORIGIN_PHASE = 0.75


def object_type_templates(
    types: Sequence, resolution: float, yaws: int | ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel templates of several object types (each a union of boxes) at K yaws, one bin per (type, yaw).

    Each type's :class:`~drake_belief.BoxPart` s are voxelised together, at the
    object pose (0, 0, 0, yaw), by :func:`drake_belief.hypotheses.voxelise_boxes`
    (a cell is covered when its centre lies in some box) on a local grid
    whose cells are those of the world grid shifted so that the object frame's
    origin lies a quarter cell off a cell centre; each template is the union
    of the type's boxes' cells, shifted so that its lowest covered cell on
    each axis is 0, and all are padded to one common shape. Bin ``b = t * K + k``
    is type t at ``yaws[k]``.

    Args:
        types: the :class:`~drake_belief.ObjectType` s (each with one or more boxes).
        resolution: the grid's cell edge in metres.
        yaws: the yaw of each bin in radians, or a bin count K for yaws ``2 pi k / K``.

    Returns:
        ``(templates, centers, yaw_values)``: bool (T * K, tx, ty, tz); (T * K, 3)
        the object frame's origin relative to the centre of the anchor cell, in
        metres (in hypothesis (b, a) the object is at
        ``(grid.cell_center(a) + centers[b], yaw_values[b % K])``, and covers the
        cells of ``templates[b]`` at ``a``); (K,) the yaws.

    Raises:
        InvalidGeometryError: no types, a type without boxes, a bad resolution,
            no yaws or a non-finite yaw, a type that covers no cell centre.
    """
    type_list = tuple(types)
    if not type_list:
        raise InvalidGeometryError("types is empty: a dense object needs at least one type")
    res, yaw_array = _resolution_and_yaws(resolution, yaws)
    cell_sets, lows = [], []
    for object_type in type_list:
        parts = tuple(object_type.parts)
        if not parts:
            raise InvalidGeometryError(f"object type {object_type.name!r} has no boxes")
        # Every box's farthest corner from the object origin bounds the type at any yaw (about z).
        reach = np.zeros(3)
        for part in parts:
            corners = np.array(np.meshgrid(*[[-s / 2.0, s / 2.0] for s in part.size], indexing="ij")).reshape(3, -1)
            points = part.X_OB[:3, :3] @ corners + part.X_OB[:3, 3:4]
            reach[:2] = np.maximum(reach[:2], np.hypot(points[0], points[1]).max())
            reach[2] = max(reach[2], float(np.abs(points[2]).max()))
        margin = np.ceil(reach / res).astype(np.int64) + 2
        local = VoxelGrid(tuple(int(v) for v in 2 * margin + 1), res, (0.0, 0.0, 0.0))
        origin = (margin + _OBJECT_ORIGIN_PHASE) * res  # the object origin in the local grid
        X_WOs = pose_to_matrix(np.column_stack([np.tile(origin, (yaw_array.size, 1)), yaw_array]))
        indices, offsets = voxelise_boxes(local, parts, X_WOs.reshape(-1, 4, 4))
        for k in range(yaw_array.size):
            flat = indices[offsets[k] : offsets[k + 1]]
            if flat.size == 0:
                raise InvalidGeometryError(
                    f"object type {object_type.name!r} covers no cell centre at yaw {float(yaw_array[k])!r} "
                    f"and resolution {res}"
                )
            cells = np.stack(np.unravel_index(flat, local.shape), axis=1).astype(np.int64)
            low = cells.min(axis=0)
            cell_sets.append(cells - low)
            # The object origin relative to the anchor cell's centre (the anchor is local cell ``low``).
            lows.append(origin - (low + 0.5) * res)
    shape = np.max([cells.max(axis=0) + 1 for cells in cell_sets], axis=0)
    templates = np.zeros((len(cell_sets), *shape), dtype=bool)
    for b, cells in enumerate(cell_sets):
        templates[b, cells[:, 0], cells[:, 1], cells[:, 2]] = True
    return templates, np.array(lows), yaw_array


def wrapped_normal_weights(yaws: ArrayLike, mean: float, variance: float) -> np.ndarray:
    """(K,) the wrapped normal density of a yaw Gaussian at each of ``yaws``, scaled so the largest is 1.

    Summed over the wraps ``yaw + 2 pi n`` within 8 standard deviations and
    computed in the log domain, so that a narrow Gaussian far from every bin
    still gives its nearest bin weight 1.

    Raises:
        InvalidParameterError: a non-finite mean or a variance that is not positive and finite.
    """
    values = np.asarray(yaws, dtype=np.float64).reshape(-1)
    mu, var = float(mean), float(variance)
    if not math.isfinite(mu):
        raise InvalidParameterError(f"yaw mean must be finite, got {mean!r}")
    if not (math.isfinite(var) and var > 0):
        raise InvalidParameterError(f"yaw variance must be positive and finite, got {variance!r}")
    sigma = math.sqrt(var)
    wraps = int(math.ceil(8.0 * sigma / (2.0 * math.pi))) + 1
    shifts = 2.0 * np.pi * np.arange(-wraps, wraps + 1)
    centred = np.angle(np.exp(1j * (values - mu)))  # in (-pi, pi]
    logs = -0.5 * ((centred[:, None] + shifts[None, :]) / sigma) ** 2
    peak = logs.max()
    weights = np.exp(logs - peak).sum(axis=1)
    return weights / weights.max()


def typed_dense_belief(
    templates: np.ndarray,
    centers: np.ndarray,
    yaw_values: np.ndarray,
    grid: VoxelGrid,
    type_probabilities: ArrayLike,
    means: ArrayLike,
    covariances: ArrayLike,
    name: str | None = None,
    support_stddevs: float | None = None,
) -> DensePoseBelief:
    """A :class:`DensePoseBelief` over (type, yaw) bins from the filter's Gaussian per type.

    The templates and centres come from :func:`object_type_templates` (bin
    ``t * K + k``: type t at ``yaw_values[k]``). The prior of type t's bins is
    ``P(t)`` times :func:`gaussian_pose_prior` of its templates (normalised over
    them) with the mean ``means[t][:3]``, the per-axis standard deviations
    ``sqrt(diag(covariances[t])[:3])`` and ``orientation_weights`` from
    :func:`wrapped_normal_weights` of the yaw's mean and variance: the
    Gaussian's cross-covariances (between axes, and between position and yaw)
    are dropped. Zero where the shape would leave the grid. Labels are
    ``(t, yaw)``.

    With ``support_stddevs`` = r, the prior is also zero where the object's
    centre lies farther than r from the mean in the per-axis standardised
    distance (``sum_a ((c_a - m_a) / sigma_a)^2 > r^2``), so that the belief's
    support, and with it the cells it can cover, is bounded: fusion then
    groups the object only with objects that can reach those cells. For r = 5
    the mass left out is under 2e-5 of the Gaussian's.

    Raises:
        InvalidHypothesesError: arrays of the wrong shapes, type probabilities
            negative, non-finite or all zero.
        InvalidParameterError: a non-finite mean, a non-positive variance.
    """
    count = yaw_values.shape[0]
    num_types = templates.shape[0] // count
    probabilities = np.asarray(type_probabilities, dtype=np.float64).reshape(-1)
    mean_array = np.asarray(means, dtype=np.float64)
    covariance_array = np.asarray(covariances, dtype=np.float64)
    if (
        templates.shape[0] != num_types * count
        or probabilities.shape != (num_types,)
        or mean_array.shape != (num_types, 4)
        or covariance_array.shape != (num_types, 4, 4)
    ):
        raise InvalidHypothesesError(
            f"object {name!r}: {num_types} types x {count} yaws, but type probabilities, means and covariances "
            f"have shapes {probabilities.shape}, {mean_array.shape}, {covariance_array.shape}"
        )
    if not np.all(np.isfinite(probabilities)) or np.any(probabilities < 0) or probabilities.sum() <= 0:
        raise InvalidHypothesesError(
            f"type probabilities of object {name!r} must be non-negative and finite, not all zero: "
            f"{probabilities.tolist()}"
        )
    prior = np.zeros((templates.shape[0], *grid.shape))
    for t in range(num_types):
        if probabilities[t] == 0.0:
            continue
        bins = slice(t * count, (t + 1) * count)
        variances = np.diag(covariance_array[t])
        weights = wrapped_normal_weights(yaw_values, mean_array[t, 3], variances[3])
        if not np.all(np.isfinite(variances[:3])) or np.any(variances[:3] <= 0):
            raise InvalidParameterError(
                f"object {name!r}: position variances of type {t} must be positive and finite, got "
                f"{variances[:3].tolist()}"
            )
        sigma = np.sqrt(variances[:3])
        values = gaussian_pose_prior(
            templates[bins], grid, mean_array[t, :3], sigma, centers=centers[bins], orientation_weights=weights
        )
        if support_stddevs is not None:
            axes = [grid.origin[a] + (np.arange(n) + 0.5) * grid.resolution for a, n in enumerate(grid.shape)]
            for k, b in enumerate(range(t * count, (t + 1) * count)):
                terms = [((axes[a] + centers[b, a] - mean_array[t, a]) / sigma[a]) ** 2 for a in range(3)]
                far = (
                    terms[0][:, None, None] + terms[1][None, :, None] + terms[2][None, None, :]
                    > float(support_stddevs) ** 2
                )
                values[k][far] = 0.0
            total = float(values.sum())
            if not total > 0.0:
                raise InvalidParameterError(
                    f"object {name!r}: type {t}'s Gaussian puts no anchor where the shape fits within "
                    f"{support_stddevs!r} standard deviations of its mean {mean_array[t, :3].tolist()}"
                )
            values /= total
        prior[bins] = probabilities[t] * values
    labels = [(t, float(yaw)) for t in range(num_types) for yaw in yaw_values]
    return DensePoseBelief(templates, prior, name=name, labels=labels)


def bin_group_overlaps(posterior: DenseObjectPosterior, groups: Sequence[Sequence[int]]) -> np.ndarray:
    """P(object covers cell j and its bin is in ``groups[g]`` | z, w) for each group, (G,) + grid shape.

    For bins = (type, yaw) pairs grouped by type these are the per-type cell
    maps (Eqn 10 per type): the convolution, by FFT, of the group's bins' pose
    posterior with their templates (the other bins set to 0); clipped to [0, 1].
    """
    out = np.zeros((len(groups), *posterior.belief.grid_shape))
    for g, bins in enumerate(groups):
        members = np.asarray(list(bins), dtype=np.int64)
        if members.size == 0:
            continue
        masked = np.zeros_like(posterior.probabilities)
        masked[members] = posterior.probabilities[members]
        if np.any(masked):
            out[g] = _dense_overlap(posterior.belief, masked, posterior._workers)
    return out


__all__ = [
    "DEFAULT_FFT_WORKERS",
    "IMPOSSIBLE_LOG_RATIO",
    "DenseObjectPosterior",
    "DensePoseBelief",
    "bin_group_overlaps",
    "box_templates",
    "dense_log_scores",
    "fuse_dense",
    "gaussian_pose_prior",
    "grid_log_ratios",
    "object_type_templates",
    "template_extents",
    "typed_dense_belief",
    "uniform_pose_prior",
    "valid_anchors",
    "wrapped_normal_weights",
]
