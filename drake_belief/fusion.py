"""Query-time fusion of object beliefs with an occupancy grid (Sec. V-VI of the paper).

Object posterior (Eqn 14 with the labelled-cell link of Sec. VI-B)::

    P(x | z, w)  ∝  prod_i P(x_i | z_i) · prod_{j in J(x)} (p_j / psi) · [no cell in two footprints]

Cell posterior (Eqns 6 and 10, with labels)::

    P(m_j = object i | z, w) = P(object i's footprint contains j | z, w)
    P(m_j occupied | z, w)   = s_j + p_j (1 - s_j),   s_j = sum_i P(m_j = object i | z, w)

Everything is computed in log space: a hypothesis scores
``log P(x_i = h | z_i) + sum_{j in J(h)} log(p_j / psi)``; a cell at p_j = 0
contributes -inf and rules the hypothesis out. Objects whose footprints can
never share a cell are independent given w, so the "may touch" graph is split
into connected groups and each group is fused on its own: exactly, by
enumerating its joint states, while their number stays below
``max_joint_hypotheses``; otherwise by sampling.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_belief.belief import ObjectBelief
from drake_belief.errors import InconsistentEvidenceError, InvalidParameterError
from drake_belief.grid import OccupancyGrid

DEFAULT_MAX_JOINT_HYPOTHESES = 4_000_000  # 32 MB of float64: two objects of 2000 samples each
DEFAULT_NUM_JOINT_SAMPLES = 20_000


def _log_sigmoid(log_odds: np.ndarray) -> np.ndarray:
    """log(1 / (1 + exp(-l))), stable for large |l| and exact at +-inf."""
    values = np.asarray(log_odds, dtype=np.float64)
    # log(sigmoid(l)) = min(l, 0) - log1p(exp(-|l|)): one branch-free form, exact at +-inf.
    with np.errstate(over="ignore"):
        return np.minimum(values, 0.0) - np.log1p(np.exp(-np.abs(values)))


def cell_log_ratios(occupancy: OccupancyGrid, flat_cells: np.ndarray) -> np.ndarray:
    """log(p_j / psi) for the given flat cells, with swept cells at ``swept_occupancy``.

    psi is the prior as the grid stores it, so an untouched cell gives exactly 0.
    """
    log_odds = occupancy.log_odds.reshape(-1)[flat_cells].astype(np.float64)
    swept = occupancy.swept.reshape(-1)[flat_cells]
    if np.any(swept):
        swept_log_odds = np.log(occupancy.swept_occupancy) - np.log1p(-occupancy.swept_occupancy)
        log_odds[swept] = swept_log_odds
    return _log_sigmoid(log_odds) - float(_log_sigmoid(np.float64(occupancy.prior_log_odds)))


def hypothesis_log_scores(belief: ObjectBelief, occupancy: OccupancyGrid) -> np.ndarray:
    """sum_{j in J(h)} log(p_j / psi) for every hypothesis h (0 for an empty footprint)."""
    ratios = cell_log_ratios(occupancy, belief.footprint_indices)
    scores = np.zeros(belief.num_hypotheses, dtype=np.float64)
    sizes = belief.footprint_sizes
    nonempty = sizes > 0
    if np.any(nonempty):
        # reduceat sums each slice exactly (no cumulative-sum cancellation); only
        # non-empty slices are passed because reduceat mishandles empty ones.
        scores[nonempty] = np.add.reduceat(ratios, belief.footprint_offsets[:-1][nonempty])
    return scores


def _log_normalise(log_weights: np.ndarray) -> tuple[np.ndarray, float]:
    peak = float(np.max(log_weights))
    if peak == -np.inf:
        return np.zeros_like(log_weights), -np.inf
    shifted = np.exp(log_weights - peak)
    total = float(shifted.sum())
    return shifted / total, peak + float(np.log(total))


def _groups_of_touching_objects(beliefs: Sequence[ObjectBelief]) -> list[tuple[int, ...]]:
    """Connected components of the graph "object i and k have a cell in common"."""
    count = len(beliefs)
    parent = list(range(count))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    cells = [belief.cells() for belief in beliefs]
    if count > 1:
        all_cells = np.concatenate(cells)
        owners = np.concatenate([np.full(c.shape[0], i, dtype=np.int64) for i, c in enumerate(cells)])
        order = np.argsort(all_cells, kind="stable")
        all_cells, owners = all_cells[order], owners[order]
        same_cell = all_cells[1:] == all_cells[:-1]
        # Within one cell the owners are consecutive, so linking neighbours links them all.
        for a, b in np.unique(np.stack([owners[:-1][same_cell], owners[1:][same_cell]], axis=1), axis=0):
            root_a, root_b = find(int(a)), find(int(b))
            if root_a != root_b:
                parent[max(root_a, root_b)] = min(root_a, root_b)
    groups: dict[int, list[int]] = {}
    for i in range(count):
        groups.setdefault(find(i), []).append(i)
    return [tuple(members) for members in groups.values()]


def footprint_overlaps(belief_a: ObjectBelief, belief_b: ObjectBelief) -> np.ndarray:
    """Bool (H_a, H_b): do hypothesis h_a of one object and h_b of the other share a cell."""
    shared = np.intersect1d(belief_a.cells(), belief_b.cells(), assume_unique=True)
    if shared.size == 0:
        return np.zeros((belief_a.num_hypotheses, belief_b.num_hypotheses), dtype=bool)

    def incidence(belief: ObjectBelief) -> np.ndarray:
        position = np.searchsorted(shared, belief.footprint_indices)
        position = np.minimum(position, shared.shape[0] - 1)
        in_shared = shared[position] == belief.footprint_indices
        matrix = np.zeros((belief.num_hypotheses, shared.shape[0]), dtype=np.float32)
        matrix[belief.hypothesis_of_entry()[in_shared], position[in_shared]] = 1.0
        return matrix

    return (incidence(belief_a) @ incidence(belief_b).T) > 0.5


class ObjectPosterior:
    """The fused distribution of one object: P(x_i = h | z, w) over its hypotheses."""

    __slots__ = ("belief", "probabilities", "log_scores")

    def __init__(self, belief: ObjectBelief, probabilities: np.ndarray, log_scores: np.ndarray):
        self.belief = belief
        probabilities.setflags(write=False)
        log_scores.setflags(write=False)
        self.probabilities = probabilities
        self.log_scores = log_scores  # sum over the footprint of log(p_j / psi)

    @property
    def name(self) -> str | None:
        return self.belief.name

    @property
    def labels(self) -> tuple:
        return self.belief.labels

    def __repr__(self) -> str:
        best = int(np.argmax(self.probabilities))
        return (
            f"ObjectPosterior(name={self.name!r}, hypotheses={self.probabilities.shape[0]}, "
            f"best={self.labels[best]!r} at {self.probabilities[best]:.3g})"
        )


class _Group:
    """One connected group of objects, fused jointly."""

    def __init__(self, members: tuple[int, ...]):
        self.members = members
        self.joint: np.ndarray | None = None  # dense joint over members (exact)
        self.samples: np.ndarray | None = None  # (N, len(members)) accepted joint samples
        self.num_proposed = 0


class Posterior:
    """Result of :func:`fuse`: object posteriors, pairwise joints and cell posteriors.

    The cell arrays are computed when first asked for, from a snapshot of the
    grid taken by :func:`fuse` (later changes to the grid do not leak in).

    Attributes:
        objects: one :class:`ObjectPosterior` per fused belief, in the given order.
        groups: tuples of object indices fused jointly (objects that may touch).
        sampled_groups: the groups fused by sampling instead of enumeration.
    """

    def __init__(self, occupancy: OccupancyGrid, objects: list[ObjectPosterior], groups: list[_Group]):
        self._grid = occupancy.grid
        self._snapshot = occupancy.copy()
        self.objects = objects
        self._groups = groups
        self._group_of = {i: g for g in groups for i in g.members}
        self._overlaps: dict[int, np.ndarray] = {}
        self._object_cells: np.ndarray | None = None
        self._cell_probabilities: np.ndarray | None = None

    @property
    def grid(self):
        return self._grid

    @property
    def groups(self) -> list[tuple[int, ...]]:
        return [g.members for g in self._groups]

    @property
    def sampled_groups(self) -> list[tuple[int, ...]]:
        return [g.members for g in self._groups if g.samples is not None]

    def sampling_acceptance(self) -> dict[tuple[int, ...], tuple[int, int]]:
        """(accepted, proposed) joint samples of each sampled group: how much the estimate rests on."""
        return {g.members: (g.samples.shape[0], g.num_proposed) for g in self._groups if g.samples is not None}

    def index_of(self, name: str) -> int:
        """Index of the object called ``name``."""
        for i, posterior in enumerate(self.objects):
            if posterior.name == name:
                return i
        raise KeyError(f"no object named {name!r}; objects are {[p.name for p in self.objects]}")

    def _check_index(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < len(self.objects):
            raise IndexError(f"object index {i!r} out of range for {len(self.objects)} objects")
        return int(i)

    def joint(self, i: int, k: int) -> np.ndarray:
        """P(x_i, x_k | z, w) as an array (H_i, H_k)."""
        i, k = self._check_index(i), self._check_index(k)
        p_i, p_k = self.objects[i].probabilities, self.objects[k].probabilities
        if i == k:
            return np.diag(p_i)
        group = self._group_of[i]
        if group is not self._group_of[k]:
            return np.outer(p_i, p_k)
        a, b = group.members.index(i), group.members.index(k)
        if group.joint is not None:
            other_axes = tuple(ax for ax in range(group.joint.ndim) if ax not in (a, b))
            pair = group.joint.sum(axis=other_axes)
            return pair if a < b else pair.T
        counts = np.zeros((p_i.shape[0], p_k.shape[0]))
        np.add.at(counts, (group.samples[:, a], group.samples[:, b]), 1.0)
        return counts / group.samples.shape[0]

    def overlap(self, i: int) -> np.ndarray:
        """P(object i occupies cell j | z, w), array of ``grid.shape``."""
        i = self._check_index(i)
        if i not in self._overlaps:
            values = _cell_sums(self.grid.num_cells, [self.objects[i]]).reshape(self.grid.shape)
            values.setflags(write=False)
            self._overlaps[i] = values
        return self._overlaps[i]

    def object_cell_probability(self) -> np.ndarray:
        """s_j = sum_i P(m_j = object i | z, w), array of ``grid.shape``."""
        if self._object_cells is None:
            values = _cell_sums(self.grid.num_cells, self.objects).reshape(self.grid.shape)
            values.setflags(write=False)
            self._object_cells = values
        return self._object_cells

    @property
    def occupancy(self) -> np.ndarray:
        """P(m_j occupied | z, w) = s_j + p_j (1 - s_j), array of ``grid.shape``."""
        if self._cell_probabilities is None:
            s = self.object_cell_probability()
            values = s + self._snapshot.fusion_probabilities() * (1.0 - s)
            values.setflags(write=False)
            self._cell_probabilities = values
        return self._cell_probabilities


def _cell_sums(num_cells: int, posteriors: Sequence[ObjectPosterior]) -> np.ndarray:
    """sum over the given objects and their hypotheses of P(h) [j in J(h)], flat, clipped to 1.

    The overlaps of different objects are exclusive, so the sum is a probability
    (up to rounding, hence the clip).
    """
    if not posteriors:
        return np.zeros(num_cells)
    indices = np.concatenate([p.belief.footprint_indices for p in posteriors])
    weights = np.concatenate([np.repeat(p.probabilities, p.belief.footprint_sizes) for p in posteriors])
    return np.minimum(np.bincount(indices, weights=weights, minlength=num_cells), 1.0)


def fuse(
    beliefs: Sequence[ObjectBelief],
    occupancy: OccupancyGrid,
    *,
    max_joint_hypotheses: int = DEFAULT_MAX_JOINT_HYPOTHESES,
    num_joint_samples: int = DEFAULT_NUM_JOINT_SAMPLES,
    rng: np.random.Generator | int | None = None,
) -> Posterior:
    """Fuse object beliefs with an occupancy grid (the paper's combine-on-demand).

    Args:
        beliefs: the objects' filter beliefs; their footprints index ``occupancy.grid``.
        occupancy: the metric filter; swept cells count as observed empty.
        max_joint_hypotheses: a group of touching objects is enumerated exactly
            while the product of its hypothesis counts is at most this.
        num_joint_samples: joint samples drawn for a larger group. Each object's
            sample comes from its own fused posterior (the filter weighted by its
            footprint's cells, Eqn 14 for one object), so only the
            non-interpenetration indicator remains to weigh them by.
        rng: numpy Generator or seed for that sampling (never used otherwise).

    Returns:
        A :class:`Posterior`.

    Raises:
        FootprintOutOfGridError: a footprint index outside the grid.
        InconsistentEvidenceError: the evidence rules out every joint state of
            some group of objects (the error names them).
    """
    belief_list = list(beliefs)
    for i, belief in enumerate(belief_list):
        if not isinstance(belief, ObjectBelief):
            raise TypeError(f"beliefs[{i}] must be an ObjectBelief, got {type(belief).__name__}")
        belief.check_grid(occupancy.grid)
    max_joint = _positive_count(max_joint_hypotheses, "max_joint_hypotheses")
    sample_count = _positive_count(num_joint_samples, "num_joint_samples")
    generator = np.random.default_rng(rng)  # one stream for every sampled group

    scores = [hypothesis_log_scores(b, occupancy) for b in belief_list]
    with np.errstate(divide="ignore"):
        log_weights = [np.log(b.probabilities) + s for b, s in zip(belief_list, scores)]
    names = [b.display_name(i) for i, b in enumerate(belief_list)]
    # Each object fused alone (Eqn 14 for one object): the answer for a group of one,
    # and the proposal from which a large group is sampled.
    alone = []
    for i, weights in enumerate(log_weights):
        probabilities, log_total = _log_normalise(weights)
        if log_total == -np.inf:
            raise InconsistentEvidenceError([i], [names[i]], "every hypothesis covers a cell known to be free")
        alone.append(probabilities)

    marginals: list[np.ndarray | None] = [None] * len(belief_list)
    groups = []
    for members in _groups_of_touching_objects(belief_list):
        group = _Group(members)
        groups.append(group)
        if len(members) == 1:
            marginals[members[0]] = alone[members[0]]
            continue
        sizes = [belief_list[i].num_hypotheses for i in members]
        pair_overlaps = {
            (a, b): footprint_overlaps(belief_list[members[a]], belief_list[members[b]])
            for a in range(len(members))
            for b in range(a + 1, len(members))
        }
        if float(np.prod(np.array(sizes, dtype=np.float64))) <= max_joint:
            _enumerate_group(group, members, sizes, log_weights, pair_overlaps, names, marginals)
        else:
            _sample_group(group, members, [alone[i] for i in members], pair_overlaps, names, marginals,
                          sample_count, generator)
    objects = [ObjectPosterior(b, marginals[i], scores[i]) for i, b in enumerate(belief_list)]
    return Posterior(occupancy, objects, groups)


def _positive_count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidParameterError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _enumerate_group(group, members, sizes, log_weights, pair_overlaps, names, marginals):
    dims = len(members)
    joint_log = np.zeros(sizes, dtype=np.float64)
    for a, i in enumerate(members):
        shape = [1] * dims
        shape[a] = sizes[a]
        joint_log = joint_log + log_weights[i].reshape(shape)
    for (a, b), overlaps in pair_overlaps.items():
        if not overlaps.any():
            continue
        shape = [1] * dims
        shape[a], shape[b] = sizes[a], sizes[b]
        joint_log = np.where(overlaps.reshape(shape), -np.inf, joint_log)
    joint, log_total = _log_normalise(joint_log.reshape(-1))
    if log_total == -np.inf:
        raise InconsistentEvidenceError(
            list(members), [names[i] for i in members],
            "every joint state either overlaps two objects or covers a cell known to be free",
        )
    joint = joint.reshape(sizes)
    group.joint = joint
    for a, i in enumerate(members):
        marginals[i] = joint.sum(axis=tuple(ax for ax in range(dims) if ax != a))


def _sample_group(group, members, proposals, pair_overlaps, names, marginals, count, rng):
    samples = np.stack([rng.choice(p.shape[0], size=count, p=p) for p in proposals], axis=1)
    valid = np.ones(count, dtype=bool)
    for (a, b), overlaps in pair_overlaps.items():
        valid &= ~overlaps[samples[:, a], samples[:, b]]
    if not valid.any():
        raise InconsistentEvidenceError(
            list(members), [names[i] for i in members],
            f"none of {count} sampled joint states is free of overlapping objects",
        )
    group.samples = samples[valid]
    group.num_proposed = count
    for a, i in enumerate(members):
        marginals[i] = np.bincount(group.samples[:, a], minlength=proposals[a].shape[0]) / group.samples.shape[0]
