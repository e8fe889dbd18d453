"""Object beliefs: a finite set of hypotheses with footprints (the paper's object filter).

Each hypothesis h of an object is a state (a type and a pose, or one sample of
a continuous pose) with filter probability P(x = h | z) and a footprint J(h):
the flat indices of the grid cells that the object occupies in that state. An
empty footprint is a valid hypothesis: "the object is not in this region".
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Sequence

import numpy as np

from drake_belief._validation import real_array_or_none
from drake_belief.errors import (
    FootprintOutOfGridError,
    InvalidHypothesesError,
    InvalidParameterError,
    InvalidProbabilityError,
    InvalidTypeError,
)
from drake_belief.voxel_grid import VoxelGrid, check_flat_indices

ArrayLike = np.typing.ArrayLike


def _normalised_probabilities(probabilities: ArrayLike, count: int | None, name: str) -> np.ndarray:
    raw = real_array_or_none(probabilities)
    if raw is None:  # bools, strings, complex numbers and objects are not probabilities
        raise InvalidHypothesesError(f"{name} must be real numbers, got {probabilities!r}")
    values = np.array(raw, dtype=np.float64).reshape(-1)
    if count is not None and values.shape[0] != count:
        raise InvalidHypothesesError(f"{name} has {values.shape[0]} entries for {count} hypotheses")
    if values.shape[0] == 0:
        raise InvalidHypothesesError(f"{name} is empty: an object needs at least one hypothesis")
    if np.any(np.isnan(values)):
        raise InvalidHypothesesError(f"{name} contains NaN at hypothesis {int(np.argmax(np.isnan(values)))}")
    if np.any(values < 0):
        index = int(np.argmax(values < 0))
        raise InvalidHypothesesError(f"{name} must be non-negative; got {values[index]!r} at hypothesis {index}")
    if np.any(np.isinf(values)):
        index = int(np.argmax(np.isinf(values)))
        raise InvalidHypothesesError(f"{name} must be finite; got {values[index]!r} at hypothesis {index}")
    peak = float(values.max())
    if peak <= 0.0:
        raise InvalidHypothesesError(f"{name} are all zero: {values.tolist()[:8]}")
    with np.errstate(over="ignore"):
        total = float(values.sum())  # inf for huge weights: normalised below
    # Already-normalised input (for example a loaded file) is kept bit for bit.
    if abs(total - 1.0) <= 1e-12:
        return values
    # Divided by the largest first, so that huge weights (a sum that overflows to inf) still normalise.
    scaled = values / peak
    return scaled / float(scaled.sum())


def _as_int64(array: np.ndarray, what: str, error: type[Exception]) -> np.ndarray:
    """An integer array as int64 (1-D); an unsigned entry above the int64 range is named as given, not wrapped."""
    if not np.issubdtype(array.dtype, np.integer):
        raise error(f"{what} must be integers, got dtype {array.dtype}")
    if array.dtype.kind == "u" and array.size and array.max() > np.iinfo(np.int64).max:
        raise error(f"{what} holds {int(array.max())}, beyond the int64 range")
    return array.reshape(-1).astype(np.int64)


def _sorted_unique_cells(indices: np.ndarray) -> np.ndarray:
    """``np.unique(indices)`` for flat cell indices: by a bitmap when they span a compact range.

    Footprints of pose samples cover a few thousand cells many times over
    (180,000 entries on 1,500 cells at the paper's scale), where marking a
    bitmap is much faster than numpy's sort or hash.
    """
    if indices.shape[0] == 0:
        return np.unique(indices)
    low, high = int(indices.min()), int(indices.max())
    span = high - low + 1
    if span > 4 * indices.shape[0] + 4096:
        return np.unique(indices)
    marked = np.zeros(span, dtype=bool)
    marked[indices - low] = True
    return (np.flatnonzero(marked) + low).astype(indices.dtype, copy=False)


class ObjectBelief:
    """The filter's distribution over one object's state, as weighted hypotheses.

    Args:
        footprints: one array of flat C-order cell indices per hypothesis
            (duplicates are removed; an empty array means "not in the region").
        probabilities: P(x = h | z) per hypothesis, non-negative, not all zero;
            they are normalised.
        labels: optional label per hypothesis (for example ``("L=3", 4)``); by
            default the hypothesis index. Labels that are str, int, float, bool,
            None or tuples / lists of these survive saving and loading.
        name: the object's name (used in messages and files).
        poses: optional (H, 4, 4) world poses X_WO of the hypotheses (the pose
            samples of a continuous belief), carried through fusion.
        types: optional (H,) int type index of each hypothesis, carried through fusion.
        grid: if given, the footprints are checked against it now.

    Raises:
        InvalidHypothesesError: mismatched lengths, negative / NaN / all-zero probabilities.
        FootprintOutOfGridError: with ``grid``: a footprint index outside the grid.
    """

    __slots__ = (
        "_indices",
        "_offsets",
        "_probabilities",
        "_labels",
        "_name",
        "_poses",
        "_types",
        "_cells",
        "_checked_grid",
    )

    def __init__(
        self,
        footprints: Sequence[ArrayLike],
        probabilities: ArrayLike,
        labels: Sequence[Hashable] | None = None,
        name: str | None = None,
        poses: ArrayLike | None = None,
        types: ArrayLike | None = None,
        grid: VoxelGrid | None = None,
    ):
        if isinstance(footprints, (str, bytes)) or not isinstance(footprints, Iterable):
            raise InvalidTypeError(f"footprints must be a sequence of cell index arrays, got {footprints!r}")
        footprint_list = list(footprints)
        cleaned = []
        for h, footprint in enumerate(footprint_list):
            array = np.asarray(footprint)
            if array.size == 0:
                cleaned.append(np.zeros(0, dtype=np.int64))
                continue
            if array.ndim > 1:  # a grid-shaped 0/1 array is not a list of cells (voxel_grid.cell_indices)
                raise FootprintOutOfGridError(
                    f"footprint of hypothesis {h} must be a 1-D array of flat cell indices, got shape {array.shape}"
                )
            array = np.unique(_as_int64(array, f"footprint of hypothesis {h}", FootprintOutOfGridError))
            if array[0] < 0:
                raise FootprintOutOfGridError(f"footprint of hypothesis {h} holds negative cell index {int(array[0])}")
            cleaned.append(array)
        sizes = np.array([a.shape[0] for a in cleaned], dtype=np.int64)
        offsets = np.zeros(len(cleaned) + 1, dtype=np.int64)
        np.cumsum(sizes, out=offsets[1:])
        indices = np.concatenate(cleaned) if cleaned else np.zeros(0, dtype=np.int64)
        self._init_from_arrays(indices, offsets, probabilities, labels, name, poses, types, grid)

    @classmethod
    def from_flat(
        cls,
        footprint_indices: ArrayLike,
        footprint_offsets: ArrayLike,
        probabilities: ArrayLike,
        labels: Sequence[Hashable] | None = None,
        name: str | None = None,
        poses: ArrayLike | None = None,
        types: ArrayLike | None = None,
        grid: VoxelGrid | None = None,
    ) -> ObjectBelief:
        """Build from the compressed layout: hypothesis h owns
        ``footprint_indices[footprint_offsets[h]:footprint_offsets[h + 1]]``.

        Each slice must already be sorted and free of duplicates (as
        :func:`drake_belief.footprints` helpers return them); this is checked.
        """
        self = cls.__new__(cls)
        indices = np.asarray(footprint_indices)
        if indices.size == 0:
            indices = np.zeros(0, dtype=np.int64)
        indices = _as_int64(indices, "footprint indices", FootprintOutOfGridError)
        offsets = _as_int64(np.asarray(footprint_offsets), "footprint_offsets", InvalidHypothesesError)
        if offsets.shape[0] < 2 or offsets[0] != 0 or offsets[-1] != indices.shape[0] or np.any(np.diff(offsets) < 0):
            raise InvalidHypothesesError(
                f"footprint_offsets must rise from 0 to {indices.shape[0]}, got {offsets.tolist()[:8]}..."
            )
        if indices.size:
            if indices.min() < 0:
                raise FootprintOutOfGridError(f"footprint holds negative cell index {int(indices.min())}")
            step = np.diff(indices)
            starts = np.zeros(indices.shape[0], dtype=bool)
            starts[offsets[:-1][offsets[:-1] < indices.shape[0]]] = True
            if np.any((step <= 0) & ~starts[1:]):
                raise InvalidHypothesesError("each footprint slice must be sorted without duplicates")
        self._init_from_arrays(indices, offsets, probabilities, labels, name, poses, types, grid)
        return self

    @classmethod
    def from_trusted_flat(
        cls,
        footprint_indices: np.ndarray,
        footprint_offsets: np.ndarray,
        probabilities: np.ndarray,
        labels,
        name: str | None,
        poses: np.ndarray,
        types: np.ndarray,
        grid: VoxelGrid,
    ) -> ObjectBelief:
        """:meth:`from_flat` without its per-entry checks, for arrays valid by construction.

        A producer that builds footprints with a kernel whose output is valid
        (the pose-sample hypotheses of :mod:`drake_belief.hypotheses`) skips the
        checks that :meth:`from_flat` makes of every footprint entry. Nothing
        but the probabilities is checked, so a caller that passes anything else
        gets undefined results: use :meth:`from_flat` unless the arrays are
        known to be valid.

        The arrays must be: int64
        footprints sorted and duplicate-free per slice and inside ``grid`` (the
        voxelisation kernel's output, checked cell for cell in the tests),
        finite (H, 4, 4) float64 poses and (H,) int64 types, which are taken
        without copies; ``labels`` may be a callable that returns them, called
        the first time they are read. The probabilities are checked and normalised.
        """
        self = cls.__new__(cls)
        count = footprint_offsets.shape[0] - 1
        probability_array = _normalised_probabilities(probabilities, count, "hypothesis probabilities")
        for array in (footprint_indices, footprint_offsets, probability_array, poses, types):
            array.setflags(write=False)
        self._indices, self._offsets, self._probabilities = footprint_indices, footprint_offsets, probability_array
        self._labels = labels
        self._name, self._poses, self._types = name, poses, types
        self._cells = None
        self._checked_grid = grid
        return self

    def _init_from_arrays(self, indices, offsets, probabilities, labels, name, poses, types, grid):
        if grid is not None and not isinstance(grid, VoxelGrid):
            raise InvalidTypeError(f"grid must be a VoxelGrid or None, got {type(grid).__name__}")
        count = offsets.shape[0] - 1
        probability_array = _normalised_probabilities(probabilities, count, "hypothesis probabilities")
        if labels is None:
            label_tuple = tuple(range(count))
        else:
            if isinstance(labels, (str, bytes)) or not isinstance(labels, Iterable):
                raise InvalidTypeError(f"labels must be a sequence with one label per hypothesis, got {labels!r}")
            label_tuple = tuple(labels)
            if len(label_tuple) != count:
                raise InvalidHypothesesError(f"labels has {len(label_tuple)} entries for {count} hypotheses")
        if name is not None and not isinstance(name, str):
            raise InvalidTypeError(f"name must be a str or None, got {name!r}")
        pose_array = None
        if poses is not None:
            try:
                pose_array = np.array(poses, dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidHypothesesError(f"poses must be numbers, got {poses!r}") from None
            if pose_array.shape != (count, 4, 4) or not np.all(np.isfinite(pose_array)):
                raise InvalidHypothesesError(
                    f"poses must be a finite array of shape ({count}, 4, 4), got shape {pose_array.shape}"
                )
            pose_array.setflags(write=False)
        type_array = None
        if types is not None:
            type_array = np.array(types).reshape(-1)
            if type_array.size == 0:
                type_array = type_array.astype(np.int64)
            if type_array.shape != (count,) or not np.issubdtype(type_array.dtype, np.integer):
                raise InvalidHypothesesError(f"types must be {count} integers, got {types!r}")
            type_array = _as_int64(type_array, "types", InvalidHypothesesError)
            if type_array.size and type_array.min() < 0:
                raise InvalidHypothesesError(f"types must be non-negative type indices, got {int(type_array.min())}")
            type_array.setflags(write=False)
        if grid is not None:
            check_flat_indices(grid, indices, what="footprint cell index", error=FootprintOutOfGridError)
        for array in (indices, offsets, probability_array):
            array.setflags(write=False)
        self._indices = indices
        self._offsets = offsets
        self._probabilities = probability_array
        self._labels = label_tuple
        self._name = name
        self._poses = pose_array
        self._types = type_array
        self._cells = None
        self._checked_grid = grid  # the footprints are immutable: checked once per grid

    # -- access --------------------------------------------------------------------
    @property
    def num_hypotheses(self) -> int:
        return self._offsets.shape[0] - 1

    def __len__(self) -> int:
        return self.num_hypotheses

    @property
    def probabilities(self) -> np.ndarray:
        """Normalised P(x = h | z), read-only."""
        return self._probabilities

    @property
    def labels(self) -> tuple:
        if callable(self._labels):
            self._labels = tuple(self._labels())
        return self._labels

    @property
    def name(self) -> str | None:
        return self._name

    @property
    def poses(self) -> np.ndarray | None:
        """(H, 4, 4) poses of the hypotheses, if given."""
        return self._poses

    @property
    def types(self) -> np.ndarray | None:
        """(H,) type index of the hypotheses, if given."""
        return self._types

    @property
    def footprint_indices(self) -> np.ndarray:
        """All footprints concatenated (read-only); see :attr:`footprint_offsets`."""
        return self._indices

    @property
    def footprint_offsets(self) -> np.ndarray:
        """(H + 1,) offsets: hypothesis h owns ``footprint_indices[offsets[h]:offsets[h+1]]``."""
        return self._offsets

    @property
    def footprint_sizes(self) -> np.ndarray:
        return np.diff(self._offsets)

    def footprint(self, hypothesis: int) -> np.ndarray:
        """Sorted flat cell indices of one hypothesis (read-only)."""
        if (
            isinstance(hypothesis, (bool, np.bool_))
            or not isinstance(hypothesis, (int, np.integer))
            or not -self.num_hypotheses <= hypothesis < self.num_hypotheses
        ):
            raise InvalidParameterError(
                f"hypothesis {hypothesis!r} is not an integer in range for {self.num_hypotheses} hypotheses"
            )
        hypothesis = int(hypothesis)
        hypothesis %= self.num_hypotheses
        return self._indices[self._offsets[hypothesis] : self._offsets[hypothesis + 1]]

    @property
    def footprints(self) -> list[np.ndarray]:
        return [self.footprint(h) for h in range(self.num_hypotheses)]

    def hypothesis_of_entry(self) -> np.ndarray:
        """(len(footprint_indices),) the hypothesis each footprint entry belongs to."""
        return np.repeat(np.arange(self.num_hypotheses), self.footprint_sizes)

    def cells(self) -> np.ndarray:
        """Sorted union of all footprints: every cell this object can occupy (computed once, read-only)."""
        if self._cells is None:
            cells = _sorted_unique_cells(self._indices)
            cells.setflags(write=False)
            self._cells = cells
        return self._cells

    def check_grid(self, grid: VoxelGrid) -> None:
        """Raise FootprintOutOfGridError if a footprint index is not a cell of ``grid``; InvalidTypeError: no grid."""
        if not isinstance(grid, VoxelGrid):
            raise InvalidTypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
        if self._checked_grid is not None and self._checked_grid == grid:
            return
        where = f" of object {self._name!r}" if self._name is not None else ""
        # Only the extremes can be out of range: checked on them, without a pass of comparisons per entry.
        if self._indices.size and 0 <= int(self._indices.min()) and int(self._indices.max()) < grid.num_cells:
            self._checked_grid = grid
            return
        check_flat_indices(grid, self._indices, what=f"footprint cell index{where}", error=FootprintOutOfGridError)
        self._checked_grid = grid

    def display_name(self, index: int) -> str:
        return self._name if self._name is not None else str(index)

    def __repr__(self) -> str:
        return (
            f"ObjectBelief(name={self._name!r}, hypotheses={self.num_hypotheses}, cells={int(self._indices.shape[0])})"
        )

    def equals(self, other: ObjectBelief) -> bool:
        """Exact equality of every field (used to check save / load round trips)."""

        def same_optional(a, b):
            return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))

        return (
            isinstance(other, ObjectBelief)
            and self._name == other._name
            and self.labels == other.labels
            and np.array_equal(self._indices, other._indices)
            and np.array_equal(self._offsets, other._offsets)
            and np.array_equal(self._probabilities, other._probabilities)
            and same_optional(self._poses, other._poses)
            and same_optional(self._types, other._types)
        )


def entropy(probabilities: ArrayLike) -> float:
    """Shannon entropy in nats of a discrete distribution.

    Raises:
        InvalidProbabilityError: values that are not real numbers, negative or not finite.
    """
    raw = real_array_or_none(probabilities)
    if raw is None:
        raise InvalidProbabilityError(f"probabilities must be real numbers, got {probabilities!r}")
    values = np.asarray(raw, dtype=np.float64)
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise InvalidProbabilityError(f"probabilities must be non-negative and finite, got {values.tolist()[:8]}")
    values = values[values > 0]
    return float(-(values * np.log(values)).sum()) if values.size else 0.0


__all__ = ["ObjectBelief", "entropy"]
