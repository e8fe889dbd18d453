"""Dense pose beliefs: every grid cell as an anchor, for each of K orientation bins; their templates and priors.

A :class:`DensePoseBelief` is the filter's distribution over one object's pose
when the pose is known only coarsely: for each orientation bin k the object's
cells are a voxel template ``templates[k]`` (bool, anchored at its cell
(0, 0, 0)), and the belief holds P(x = (k, a) | z) for every anchor cell a of
the grid. The object then covers the cells ``a + t`` for every set cell t of
``templates[k]``; anchors where the shape would leave the grid are excluded (their
prior must be zero).

:func:`box_templates` voxelises a box at K yaws; :func:`uniform_pose_prior`
and :func:`gaussian_pose_prior` build priors. Fusion with an occupancy grid
(by FFT) is :func:`drake_belief.dense_fusion.fuse_dense`.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence

import numpy as np

from drake_belief._dense_kernels import TemplateSpectra, anchor_sums_kernel, convolve_templates
from drake_belief._validation import validate_resolution_and_yaws
from drake_belief.belief import ObjectBelief
from drake_belief.errors import (
    CellOutOfGridError,
    InvalidGeometryError,
    InvalidHypothesesError,
    InvalidParameterError,
    InvalidTypeError,
)
from drake_belief.voxel_grid import VoxelGrid

ArrayLike = np.typing.ArrayLike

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
        occupied = np.asarray(array.any(axis=other))  # (K, t_axis)
        extents[:, axis] = occupied.shape[1] - np.argmax(occupied[:, ::-1], axis=1)
    return extents


def valid_anchors(templates: ArrayLike, shape: Sequence[int] | VoxelGrid) -> np.ndarray:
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
            raise InvalidTypeError(f"name must be a str or None, got {name!r}")
        for array in (template_array, prior_array, extents):
            array.setflags(write=False)
        self._templates = template_array
        self._prior = prior_array
        self._name = name
        self._labels = label_tuple
        self._extents = extents
        self._log_prior = None
        self._spectra = TemplateSpectra(template_array)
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
        nx, ny, nz = self._prior.shape[1:]
        return int(nx), int(ny), int(nz)

    @property
    def num_hypotheses(self) -> int:
        """K · nx · ny · nz: every (bin, anchor) pair, valid or not."""
        return int(self._prior.size)

    @property
    def extents(self) -> np.ndarray:
        """(K, 3) see :func:`template_extents`."""
        return self._extents

    @property
    def template_spectra(self) -> TemplateSpectra:
        """The FFTs of the distinct templates, kept with the belief (fusion's correlations and convolutions)."""
        return self._spectra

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
            counts = convolve_templates(self._spectra, indicator, 1, clip=False)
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
        flat = np.asarray(cells)
        if flat.dtype == np.bool_ or (flat.size and not np.issubdtype(flat.dtype, np.integer)):  # never read as 0/1
            raise InvalidParameterError(
                f"poses_meeting takes flat cell indices (integers), got dtype {flat.dtype}; "
                "for a bool mask pass np.flatnonzero(mask)"
            )
        flat = flat.reshape(-1).astype(np.int64)
        num_cells = int(np.prod(self.grid_shape))
        if flat.size and (int(flat.min()) < 0 or int(flat.max()) >= num_cells):
            bad = int(flat[(flat < 0) | (flat >= num_cells)][0])
            raise CellOutOfGridError(f"poses_meeting cell {bad} is outside the grid of {num_cells} cells")
        ijk = np.stack(np.unravel_index(flat, self.grid_shape), axis=1).astype(np.int64)
        weights = np.ones(flat.shape[0]) if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
        out = np.zeros((self.num_orientations, *self.grid_shape))
        for k in range(self.num_orientations):
            anchor_sums_kernel(ijk, weights, self.template_cells(k), out[k])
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
    res, yaw_array = validate_resolution_and_yaws(resolution, yaws)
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
        raise InvalidParameterError(f"centers must be a finite ({count}, 3) array, got shape {offsets.shape}")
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


__all__ = [
    "DensePoseBelief",
    "box_templates",
    "gaussian_pose_prior",
    "template_extents",
    "uniform_pose_prior",
    "valid_anchors",
]
