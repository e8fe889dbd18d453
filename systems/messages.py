"""Values that travel on the belief stack's abstract ports.

All of them hold plain numpy arrays (and core objects), so the systems layer
converts Drake types only at its edges, and cloning a Context stays cheap.
Poses of objects resting on a surface are (x, y, z, yaw); ``pose_to_matrix``
turns one (or an (N, 4) array of them) into a 4x4 X_WO. The object model
(the parts :class:`BoxPart`, :class:`CylinderPart`, :class:`SpherePart`,
:class:`CapsulePart`, :class:`MeshPart`; :class:`ObjectType`, :class:`ObjectSpec`,
:class:`Detection`) and the pose helpers live in the core (:mod:`drake_belief.parts`,
:mod:`drake_belief.objects`, :mod:`drake_belief.poses`); :mod:`drake_belief.systems`
exports the object model too.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from drake_belief._typed_dense import bin_group_overlaps
from drake_belief.dense import DensePoseBelief
from drake_belief.dense_fusion import DenseObjectPosterior
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import SampledObject
from drake_belief.objects import ObjectSpec
from drake_belief.poses import (
    mean_poses,
    type_mean_poses,
)
from drake_belief.posterior import ObjectPosterior, Posterior
from drake_belief.sampling import effective_sample_size
from drake_belief.voxel_grid import VoxelGrid


@dataclass
class ObjectBeliefMessage:
    """Output ``object_belief`` of ObjectFilter: per object, type probabilities and
    a Gaussian over (x, y, z, yaw) per type.

    Attributes:
        specs: the ObjectSpecs, in order.
        type_probabilities: list of (T_i,) arrays.
        means: list of (T_i, 4) arrays.
        covariances: list of (T_i, 4, 4) arrays.
        num_detections: (num_objects,) detections integrated so far.
        rejected_detections: (num_objects,) detections the filter's gate rejected
            so far (clutter, a detector's wrong-object reports); None from an
            older producer.
    """

    specs: tuple[ObjectSpec, ...]
    type_probabilities: list[np.ndarray]
    means: list[np.ndarray]
    covariances: list[np.ndarray]
    num_detections: np.ndarray
    rejected_detections: np.ndarray | None = None


@dataclass
class OccupancyMessage:
    """Output ``occupancy`` of OccupancyGridFilter.

    Attributes:
        occupancy: the metric filter. OccupancyGridFilter shares it with its
            state (no update changes a stored state): read it, copy it before
            changing it.
        robot_cells: bool array of grid.shape (read-only): cells wholly inside the robot now.
        contact_sets: the link contacts' sets kept so far (each sorted flat
            cell indices, read-only): at least one cell of each is occupied
            (``drake_belief.fuse(..., contact_sets=...)``); () for none.
    """

    occupancy: OccupancyGrid
    robot_cells: np.ndarray
    contact_sets: tuple[np.ndarray, ...] = ()


@dataclass(frozen=True)
class ContactBodiesMessage:
    """Output ``contact_bodies`` of :class:`~drake_belief.systems.ContactSensor`: which robot bodies touch something.

    What a joint-torque observer (or an external-force estimate per link) knows
    of a contact: the link, not the point on it. Empty tuples: no contact.

    Attributes:
        body_indices: the plant's BodyIndex (as ints, ascending) of every robot body
            in contact with a non-robot geometry at this moment.
        body_names: their names (``plant.get_body(BodyIndex(i)).name()``), in the same order.
    """

    body_indices: tuple[int, ...] = ()
    body_names: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.body_indices)


@dataclass
class ObjectPosteriorMessage:
    """Output ``object_posterior`` of BeliefFusion: one entry per object.

    Attributes:
        names: object names.
        type_probabilities: list of (T_i,) fused type probabilities.
        sample_poses: list of (N_i, 4) pose samples (x, y, z, yaw); empty ((0, 4),
            and ``sample_types``, ``sample_weights`` (0,)) for an object that
            BeliefFusion gives a dense pose belief (its ``dense_objects``).
        sample_types: list of (N_i,) type index of each sample.
        sample_weights: list of (N_i,) normalised weights (the fused posterior).
        mean_poses: list of (4,) weighted mean pose (yaw as a circular mean).
        consistent: False when the evidence was inconsistent; the entries then
            carry the filter-only belief.
        message: why it is inconsistent ('' when consistent).
        type_mean_poses: list of (T_i, 4) weighted mean pose of each type's
            samples (circular mean yaw; the object's mean pose for a type
            without samples). BeliefFusion gives them; when a producer leaves
            them out they are computed from the samples at construction.
        effective_sample_sizes: list of each object's effective sample size,
            Kish's (sum w)^2 / sum w^2 of its ``sample_weights``
            (:attr:`drake_belief.posterior.ObjectPosterior.effective_sample_size`);
            ``math.inf`` for a dense object (enumerated, no sampling error).
        type_effective_sample_sizes: list of (T_i,) the same per type (0 for
            a type without mass; ``inf`` for a dense object). Computed from
            the samples at construction when a producer leaves them out.
    """

    names: tuple[str, ...]
    type_probabilities: list[np.ndarray]
    sample_poses: list[np.ndarray]
    sample_types: list[np.ndarray]
    sample_weights: list[np.ndarray]
    mean_poses: list[np.ndarray]
    consistent: bool = True
    message: str = ""
    # None: computed by __post_init__ (a dataclass default that pyright reads as the field's type).
    type_mean_poses: list[np.ndarray] = None  # pyright: ignore[reportAssignmentType]
    effective_sample_sizes: list[float] = None  # pyright: ignore[reportAssignmentType]
    type_effective_sample_sizes: list[np.ndarray] = None  # pyright: ignore[reportAssignmentType]

    def __post_init__(self):
        if self.type_effective_sample_sizes is None:
            self.type_effective_sample_sizes = [
                _type_ess(self.sample_types[i], self.sample_weights[i], len(self.type_probabilities[i]))
                for i in range(len(self.names))
            ]
        if self.effective_sample_sizes is None:
            self.effective_sample_sizes = [
                math.inf if np.size(w) == 0 else effective_sample_size(w) for w in self.sample_weights
            ]
        if self.type_mean_poses is None:
            self.type_mean_poses = [
                type_mean_poses(
                    self.sample_poses[i],
                    self.sample_types[i],
                    self.sample_weights[i],
                    np.tile(
                        np.asarray(self.mean_poses[i], dtype=np.float64).reshape(1, 4),
                        (len(self.type_probabilities[i]), 1),
                    ),
                )
                for i in range(len(self.names))
            ]


def _type_ess(types, weights, count: int) -> np.ndarray:
    """(count,) Kish's ESS of each type's weights; inf for an object without samples (a dense one)."""
    if np.size(weights) == 0:
        return np.full(count, math.inf)
    w = np.asarray(weights, dtype=np.float64)
    kinds = np.asarray(types, dtype=np.int64)
    sums = np.bincount(kinds, weights=w, minlength=count)
    squares = np.bincount(kinds, weights=w**2, minlength=count)
    result = np.zeros(sums.shape[0])
    np.divide(sums**2, squares, out=result, where=squares > 0)
    return result


@dataclass
class OccupancyPosteriorMessage:
    """Output ``occupancy_posterior`` of BeliefFusion.

    Attributes:
        grid: the VoxelGrid the arrays are of (None only in a port's empty model value).
        occupied: float array of grid.shape: P(m_j occupied | z, w).
        object_cells: (num_objects, *grid.shape) float32: P(m_j = object i).
        object_type_cells: list per object of (T_i, *grid.shape) float32:
            P(m_j = object i with type t).
        robot_cells: bool array of grid.shape.
        observed: bool array of grid.shape (cells the grid has evidence for).
        grid_probabilities: float array of grid.shape: the grid's own p_j.
        consistent, message: as in ObjectPosteriorMessage.
        swept: bool array of grid.shape: cells the robot swept without contact
            (BeliefFusion gives them; a producer that leaves them out means none).

    BeliefFusion's messages compute ``occupied``, ``object_cells``,
    ``object_type_cells`` and ``grid_probabilities`` when each is first read
    (then keep it), from the posterior's sums at the cells its hypotheses
    cover: a step whose reader does not ask for a dense map costs nothing per
    grid cell for it. Every field reads as the array described above.
    """

    grid: VoxelGrid | None
    occupied: np.ndarray
    object_cells: np.ndarray
    object_type_cells: list[np.ndarray]
    robot_cells: np.ndarray
    observed: np.ndarray
    grid_probabilities: np.ndarray
    consistent: bool = True
    message: str = ""
    # None: no swept cells, filled by __post_init__ (a dataclass default that pyright reads as the field's type).
    swept: np.ndarray = None  # pyright: ignore[reportAssignmentType]

    def __post_init__(self):
        if self.swept is None:
            self.swept = np.zeros(np.shape(self.observed), dtype=bool)


class _Deferred:
    """A dense map of an :class:`OccupancyPosteriorMessage` not computed yet: ``compute()`` makes it.

    It reads a posterior that no one changes, so a deep copy (a Drake context's clone) shares it.
    """

    __slots__ = ("compute",)

    def __init__(self, compute):
        self.compute = compute

    def __deepcopy__(self, memo: dict) -> _Deferred:
        return self


def _computed_when_read(name: str, doc: str) -> property:
    """A field of OccupancyPosteriorMessage that may hold a :class:`_Deferred`, computed on first read."""
    private = "_" + name

    def get(self):
        value = self.__dict__[private]
        if isinstance(value, _Deferred):
            value = value.compute()
            self.__dict__[private] = value
        return value

    def set(self, value):
        self.__dict__[private] = value

    return property(get, set, doc=doc)


_DEFERRED_FIELDS = ("occupied", "object_cells", "object_type_cells", "grid_probabilities")


def _message_state(self) -> dict:
    """What pickling an OccupancyPosteriorMessage keeps: every field computed (a deferred one is computed now)."""
    for name in _DEFERRED_FIELDS:
        getattr(self, name)
    return dict(self.__dict__)


# BeliefFusion's dense per-cell maps are computed when a reader first asks for them (posterior_messages).
for _name in _DEFERRED_FIELDS:
    setattr(
        OccupancyPosteriorMessage,
        _name,
        _computed_when_read(_name, f"The message's ``{_name}`` (see the class), computed when first read."),
    )


def _message_deepcopy(self, memo: dict):
    """A deep copy that leaves a deferred field deferred (a Drake context's clone stays cheap)."""
    result = object.__new__(type(self))
    memo[id(self)] = result
    for key, value in self.__dict__.items():
        result.__dict__[key] = copy.deepcopy(value, memo)  # a _Deferred gives itself
    return result


OccupancyPosteriorMessage.__getstate__ = _message_state  # pyright: ignore[reportAttributeAccessIssue]
OccupancyPosteriorMessage.__deepcopy__ = _message_deepcopy  # pyright: ignore[reportAttributeAccessIssue]


@dataclass
class FusionResult:
    """Both outputs of one fusion (the value of BeliefFusion's cache entry) and the core Posterior."""

    object_posterior: ObjectPosteriorMessage
    occupancy_posterior: OccupancyPosteriorMessage
    posterior: Posterior | None = None


@dataclass
class DenseHypotheses:
    """A dense object's belief as BeliefFusion builds it: bins are (type, yaw) pairs.

    Attributes:
        belief: the :class:`~drake_belief.DensePoseBelief`; bin ``t * K + k`` is
            type t at ``yaws[k]`` (K = ``yaws.size``).
        centers: (T * K, 3) the object frame's origin relative to the anchor
            cell's centre in each bin (metres).
        yaws: (K,) the yaw of each bin of a type.
        num_types: T.
    """

    belief: DensePoseBelief
    centers: np.ndarray
    yaws: np.ndarray
    num_types: int

    def type_bins(self) -> list[range]:
        """The bins of each type."""
        count = self.yaws.size
        return [range(t * count, (t + 1) * count) for t in range(self.num_types)]


def dense_pose_summary(
    hypotheses: DenseHypotheses, posterior: DenseObjectPosterior, grid: VoxelGrid, means: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Type probabilities (T,), the mean pose (4,) and each type's mean pose (T, 4) under a dense posterior.

    A bin's mean pose is its probability-weighted mean anchor centre plus the
    bin's centre offset, at the bin's yaw; the means over bins are
    :func:`~drake_belief.poses.mean_poses` of those weighted by the bins'
    probabilities (circular mean yaw). A type with no posterior mass gets
    ``means[t]`` (the filter's mean).
    """
    probabilities = posterior.probabilities
    bins = probabilities.shape[0]
    masses = probabilities.reshape(bins, -1).sum(axis=1)
    count = hypotheses.yaws.size
    bin_types = np.repeat(np.arange(hypotheses.num_types), count)
    type_probabilities = np.bincount(bin_types, weights=masses, minlength=hypotheses.num_types)
    axes = [grid.origin[a] + (np.arange(n) + 0.5) * grid.resolution for a, n in enumerate(grid.shape)]
    kept = np.flatnonzero(masses > 0.0)
    bin_poses = np.zeros((kept.size, 4))
    for row, b in enumerate(kept):
        for a, other in enumerate(((1, 2), (0, 2), (0, 1))):
            marginal = probabilities[b].sum(axis=other)
            bin_poses[row, a] = float((marginal * axes[a]).sum()) / masses[b] + hypotheses.centers[b, a]
        bin_poses[row, 3] = hypotheses.yaws[b % count]
    overall, per_type = mean_poses(bin_poses, bin_types[kept], masses[kept] / masses[kept].sum(), means)
    return type_probabilities, overall, per_type


def posterior_messages(
    specs: tuple[ObjectSpec, ...],
    sampled: Sequence[SampledObject | DenseHypotheses],
    means: Sequence[np.ndarray],
    posterior: Posterior,
    robot_cells: np.ndarray,
) -> FusionResult:
    """The two output messages: views of ``posterior`` (no equation is computed here).

    An object given as :class:`DenseHypotheses` (a dense pose belief) has empty
    sample arrays, its type probabilities and mean poses from
    :func:`dense_pose_summary`, and its per-type cell maps from
    :func:`drake_belief._typed_dense.bin_group_overlaps` over each type's bins.
    """
    counts = [len(spec.types) for spec in specs]
    type_probabilities, sample_poses, sample_types, sample_weights, overall_means, per_type_means = (
        [],
        [],
        [],
        [],
        [],
        [],
    )
    for i, entry in enumerate(sampled):
        object_posterior = posterior.objects[i]
        if isinstance(entry, DenseHypotheses):
            assert isinstance(object_posterior, DenseObjectPosterior)  # fused from the entry's dense belief
            probabilities, overall, per_type = dense_pose_summary(entry, object_posterior, posterior.grid, means[i])
            poses, types, weights = np.zeros((0, 4)), np.zeros(0, dtype=np.int64), np.zeros(0)
        else:
            poses, types, weights = entry.poses, entry.belief.types, object_posterior.probabilities
            assert types is not None  # sample_objects labels every pose sample with its type
            overall, per_type = mean_poses(poses, types, weights, means[i])
            probabilities = np.bincount(types, weights=weights, minlength=counts[i])
        type_probabilities.append(probabilities)
        sample_poses.append(poses)
        sample_types.append(types)
        sample_weights.append(weights)
        overall_means.append(overall)
        per_type_means.append(per_type)
    objects = ObjectPosteriorMessage(
        names=tuple(spec.name for spec in specs),
        type_probabilities=type_probabilities,
        sample_poses=sample_poses,
        sample_types=sample_types,
        sample_weights=sample_weights,
        mean_poses=overall_means,
        consistent=posterior.consistent,
        message=posterior.message,
        type_mean_poses=per_type_means,
        effective_sample_sizes=posterior.object_effective_sample_sizes(),
        type_effective_sample_sizes=[
            np.full(counts[i], math.inf)
            if isinstance(entry, DenseHypotheses)
            else _padded(cast(ObjectPosterior, posterior.objects[i]).type_effective_sample_sizes, counts[i])
            for i, entry in enumerate(sampled)
        ],
    )
    grid = posterior.grid
    # The dense per-cell maps (8 or 4 bytes per grid cell each) are computed when a reader first asks for them,
    # from the posterior's sparse sums at the cells the hypotheses cover: nothing per grid cell until then.
    entries = tuple(sampled)
    # (A _Deferred stands where the field's array will be; the field's property computes it when first read.)
    cells = OccupancyPosteriorMessage(
        grid=grid,
        occupied=cast(np.ndarray, _Deferred(lambda: posterior.occupancy)),
        object_cells=cast(np.ndarray, _Deferred(lambda: _object_cells(posterior, len(specs)))),
        object_type_cells=cast(list, _Deferred(lambda: _object_type_cells(posterior, entries, counts))),
        robot_cells=robot_cells,
        observed=posterior.observed,
        grid_probabilities=cast(np.ndarray, _Deferred(posterior.grid_probabilities)),
        consistent=posterior.consistent,
        message=posterior.message,
        swept=posterior.swept,
    )
    return FusionResult(objects, cells, posterior)


def _object_cells(posterior: Posterior, count: int) -> np.ndarray:
    """(count, *grid.shape) float32: each object's ``posterior.overlap(i)``, written at its covered cells only."""
    grid = posterior.grid
    values = np.zeros((count, grid.num_cells), dtype=np.float32)
    for i in range(count):
        if posterior.is_dense(i):
            values[i] = posterior.overlap(i).reshape(-1)
        else:
            cells, overlap = posterior.overlap_near(i)
            values[i, cells] = overlap
    return values.reshape((count,) + grid.shape)


def _object_type_cells(
    posterior: Posterior, sampled: Sequence[SampledObject | DenseHypotheses], counts: list[int]
) -> list[np.ndarray]:
    """Per object (T_i, *grid.shape) float32: P(m_j = object i with type t), a dense object's by its bins."""
    shape = posterior.grid.shape
    return [
        bin_group_overlaps(cast(DenseObjectPosterior, posterior.objects[i]), entry.type_bins()).astype(np.float32)
        if isinstance(entry, DenseHypotheses)
        else posterior.type_overlap_flat(i, counts[i], np.float32).reshape((counts[i],) + shape)
        for i, entry in enumerate(sampled)
    ]


def _padded(values: np.ndarray, count: int) -> np.ndarray:
    result = np.zeros(count)
    result[: min(count, values.shape[0])] = values[:count]
    return result


def empty_fusion_result(specs: tuple[ObjectSpec, ...], grid: VoxelGrid) -> FusionResult:
    """A placeholder of the right types (what the ports allocate)."""
    zeros = np.zeros(grid.shape)
    return FusionResult(
        ObjectPosteriorMessage(
            names=tuple(s.name for s in specs),
            type_probabilities=[np.asarray(s.type_prior, dtype=np.float64) / np.sum(s.type_prior) for s in specs],
            sample_poses=[np.zeros((0, 4)) for _ in specs],
            sample_types=[np.zeros(0, dtype=np.int64) for _ in specs],
            sample_weights=[np.zeros(0) for _ in specs],
            mean_poses=[np.asarray(s.initial_pose, dtype=np.float64) for s in specs],
        ),
        OccupancyPosteriorMessage(
            grid=grid,
            occupied=zeros,
            object_cells=np.zeros((len(specs),) + grid.shape, dtype=np.float32),
            object_type_cells=[np.zeros((len(s.types),) + grid.shape, dtype=np.float32) for s in specs],
            robot_cells=np.zeros(grid.shape, dtype=bool),
            observed=np.zeros(grid.shape, dtype=bool),
            grid_probabilities=zeros,
            swept=np.zeros(grid.shape, dtype=bool),
        ),
    )


__all__ = [
    "ContactBodiesMessage",
    "DenseHypotheses",
    "FusionResult",
    "ObjectBeliefMessage",
    "ObjectPosteriorMessage",
    "OccupancyMessage",
    "OccupancyPosteriorMessage",
    "dense_pose_summary",
    "empty_fusion_result",
    "posterior_messages",
]
