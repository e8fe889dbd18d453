"""The result of :func:`~drake_belief.fuse`: object, group and cell posteriors (Sec. V-VI of the paper).

Object posterior (Eqn 14 with the labelled-cell link of Sec. VI-B), per
object (:class:`ObjectPosterior`) and per group of touching objects
(:class:`GroupDistribution`)::

    P(x | z, w)  ∝  prod_i P(x_i | z_i) · prod_{j in J(x)} (p_j / psi) · [no cell in two footprints]

Cell posterior (Eqns 6 and 10, with labels), in :class:`Posterior`::

    P(m_j = object i | z, w) = P(object i's footprint contains j | z, w)
    P(m_j occupied | z, w)   = s_j + p_j (1 - s_j),   s_j = sum_i P(m_j = object i | z, w)

The cell posteriors are computed only at the cells some footprint covers
(:mod:`drake_belief._cells`); elsewhere the posterior is the grid's p_j.
:mod:`drake_belief.fusion` computes the object and group posteriors and builds
a :class:`Posterior` from them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from drake_belief import _cells
from drake_belief._validation import check_object_index
from drake_belief.contact_sets import ContactState
from drake_belief.dense_fusion import DenseObjectPosterior
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid
from drake_belief.object_posterior import GroupDistribution, JointGroup, ObjectPosterior

__all__ = [
    "GroupDistribution",
    "JointGroup",
    "ObjectPosterior",
    "Posterior",
]


class Posterior:
    """Result of :func:`~drake_belief.fuse`: object posteriors, pairwise joints and cell posteriors.

    ``objects[i]`` is an :class:`ObjectPosterior` for an explicit belief and a
    :class:`~drake_belief.DenseObjectPosterior` (``probabilities`` of shape
    (K, nx, ny, nz)) for a dense one; :meth:`overlap`, :meth:`type_overlap`,
    :meth:`occupancy` and :meth:`joint` take both.

    Memory per grid cell: the snapshots share the grid's state arrays
    (copy-on-write, nothing per cell); the grid's fusion probabilities (8
    bytes per cell) are shared by every posterior of one grid state; the
    dense :attr:`occupancy` and :meth:`object_cell_probability` cost 8 bytes
    per cell each once asked for; :meth:`occupancy_near_objects` 16 bytes per
    covered cell and nothing per grid cell.

    The cell arrays are computed when first asked for, from a snapshot of the
    grid taken by :func:`~drake_belief.fuse` (later changes to the grid do not leak in).
    That one snapshot, taken when ``fuse`` starts, serves the fusion, the
    cell arrays and :meth:`grid_probabilities` alike, so they agree even
    while another thread updates the grid; a posterior may be read from
    several threads (a lazily computed array may then be computed twice, to
    the same values).

    Attributes:
        objects: one :class:`ObjectPosterior` per fused belief, in the given order.
        groups: tuples of object indices fused jointly (objects that may touch).
        sampled_groups: the groups fused by sampling instead of enumeration.
        consistent: False when the evidence ruled out every joint state of some
            group and ``fuse(..., on_inconsistent="filter")`` fell back to the
            filter-only belief (every object then alone, at its filter
            probabilities, and the cell arrays follow from those; contact sets
            are then left out too).
        message: why it is inconsistent ('' when consistent).

    With contact sets (``fuse(..., contact_sets=...)``) the object posteriors
    and joints are conditioned on them, and so are :attr:`occupancy` and
    :meth:`occupancy_near_objects` at the sets' cells: P(m_j occupied) =
    s_j + sum_x P(x | z, w, E) [j not in J(x)] P(stuff_j | x, E, w)
    (:mod:`drake_belief.contact_sets`); :attr:`contact` holds what the
    queries need. :meth:`object_cell_probability` stays the object part s_j.
    """

    def __init__(
        self,
        occupancy: OccupancyGrid,
        objects: Sequence[ObjectPosterior | DenseObjectPosterior],
        groups: list[JointGroup],
        *,
        evidence: OccupancyGrid | None = None,
        robot_cells: np.ndarray | None = None,
        consistent: bool = True,
        message: str = "",
        contact: ContactState | None = None,
    ):
        self._grid = occupancy.grid
        self._original = occupancy.copy()
        # The grid fusion weighed the hypotheses by: the robot's cells counted as swept (None: this grid with
        # ``robot_cells`` marked swept, built when first read; the cell arrays need only the robot's mask).
        self._snapshot = evidence
        if robot_cells is None:
            robot_cells = np.zeros(self._grid.shape, dtype=bool)
            robot_cells.setflags(write=False)
        self._robot_cells = robot_cells
        self.objects = list(objects)
        self._groups = groups
        self._group_of = {i: g for g in groups for i in g.members}
        self.consistent = bool(consistent)
        self.message = str(message)
        self._type_sums: dict[int, np.ndarray] = {}
        self._sparse_type_sums: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._overlaps: dict[int, np.ndarray] = {}
        self._object_cells: np.ndarray | None = None
        self._sparse: tuple[np.ndarray, np.ndarray] | None = None
        self._cell_probabilities: np.ndarray | None = None
        self._evidence_probabilities: np.ndarray | None = None
        self._grid_probabilities: np.ndarray | None = None
        self._contact = contact
        self._contact_values: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def grid(self):
        return self._grid

    @property
    def groups(self) -> list[tuple[int, ...]]:
        return [g.members for g in self._groups]

    @property
    def sampled_groups(self) -> list[tuple[int, ...]]:
        return [g.members for g in self._groups if g.samples is not None]

    @property
    def contact(self) -> ContactState | None:
        """The contact sets fusion conditioned on (:class:`~drake_belief.contact_sets.ContactState`), or None."""
        return self._contact

    @property
    def contact_sets(self) -> tuple[np.ndarray, ...]:
        """Each contact set given to ``fuse``, as sorted flat cells (read-only); empty without any."""
        return () if self._contact is None else self._contact.sets

    def group_array(self, members: tuple[int, ...]) -> np.ndarray:
        """The exact joint of the group with these members (1-D for a group of one; not for a sampled group)."""
        group = next(g for g in self._groups if tuple(g.members) == tuple(members))
        if len(members) == 1:
            return self.hypothesis_probabilities(members[0])
        joint = group.joint
        assert joint is not None  # a contact group is enumerated exactly
        return joint

    def _contact_occupancy(self) -> tuple[np.ndarray, np.ndarray]:
        """(cells, P(m_j occupied | z, w, contact sets)) at every contact set's cells (sorted)."""
        if self._contact_values is None:
            assert self._contact is not None  # called with contact sets only
            self._contact_values = self._contact.occupancy(*self._near_objects(), self.group_array)
        return self._contact_values

    @property
    def robot_cells(self) -> np.ndarray:
        """Bool array of ``grid.shape`` (read-only): the cells ``fuse`` counted as the robot's (no object there)."""
        return self._robot_cells

    @property
    def observed(self) -> np.ndarray:
        """Bool array of ``grid.shape`` (read-only): the cells the grid has evidence for."""
        return self._original.observed

    @property
    def swept(self) -> np.ndarray:
        """Bool array of ``grid.shape`` (read-only): the cells the robot swept without contact."""
        return self._original.swept

    def grid_probabilities(self) -> np.ndarray:
        """The grid's own p_j (:meth:`OccupancyGrid.fusion_probabilities`, swept cells included), read-only."""
        if self._grid_probabilities is None:
            self._grid_probabilities = _cells.grid_fusion_probabilities(self._original)  # shared per grid state
        return self._grid_probabilities

    def evidence_probabilities(self) -> np.ndarray:
        """The p_j fusion used: :meth:`grid_probabilities` with the robot's cells counted as swept, read-only.

        A copy of :meth:`grid_probabilities` (computed once per grid state)
        with the robot's cells at ``swept_occupancy``: the same values as the
        evidence grid's own :meth:`~OccupancyGrid.fusion_probabilities`.
        """
        if self._evidence_probabilities is None:
            if not self._robot_cells.any():
                values = self.grid_probabilities()
            else:
                values = self._evidence_copy()
                values.setflags(write=False)
            self._evidence_probabilities = values
        return self._evidence_probabilities

    def _evidence_copy(self) -> np.ndarray:
        """A new, writable array of :meth:`evidence_probabilities`' values."""
        if self._evidence_probabilities is not None or not self._robot_cells.any():
            return np.array(self.evidence_probabilities())
        if self._snapshot is not None and self._snapshot.log_odds is not self._original.log_odds:
            return np.array(_cells.grid_fusion_probabilities(self._snapshot))
        # fuse's evidence: the grid's own state with the robot's cells marked swept.
        values = np.array(self.grid_probabilities())
        values[self._robot_cells] = self._original.swept_occupancy
        return values

    def _evidence(self) -> OccupancyGrid:
        """The grid fusion weighed the hypotheses by (built on first read: a whole-grid mark of the robot's cells)."""
        if self._snapshot is None:
            snapshot = self._original.copy()
            if self._robot_cells.any():
                snapshot.mark_swept(self._robot_cells)
            self._snapshot = snapshot
        return self._snapshot

    def effective_sample_size(self) -> dict[tuple[int, ...], float]:
        """Kish's effective sample size, (sum w)^2 / sum w^2, of each sampled group's weighted joint samples.

        The estimate of a sampled group's marginals has a standard error of
        about sqrt(P (1 - P) / ESS) per probability P.
        """
        return {g.members: g.effective_sample_size() for g in self._groups if g.samples is not None}

    def object_effective_sample_sizes(self) -> list[float]:
        """Each object's effective sample size, in object order.

        An explicit object's :attr:`ObjectPosterior.effective_sample_size`; a
        dense object's posterior is enumerated over every pose, with no
        sampling error, so its ESS is ``math.inf``.
        """
        return [
            math.inf if isinstance(p, DenseObjectPosterior) else float(p.effective_sample_size) for p in self.objects
        ]

    def sampling_acceptance(self) -> dict[tuple[int, ...], tuple[int, int]]:
        """(accepted, proposed) joint samples of each sampled group: how much the estimate rests on."""
        return {g.members: (g.samples.shape[0], g.num_proposed) for g in self._groups if g.samples is not None}

    def index_of(self, name: str) -> int:
        """Index of the object called ``name``.

        Raises:
            InvalidTypeError: ``name`` is not a str.
            InvalidParameterError: no object has that name (the message lists the names).
        """
        if not isinstance(name, str):
            raise InvalidTypeError(f"an object name must be a str, got {name!r}")
        for i, posterior in enumerate(self.objects):
            if posterior.name == name:
                return i
        raise InvalidParameterError(f"no object named {name!r}; objects are {[p.name for p in self.objects]}")

    def _check_index(self, i: int) -> int:
        # An int (not a bool, a float or a name) in [0, len(objects)), named in the message as given.
        return check_object_index(len(self.objects), i)

    def _is_dense(self, i: int) -> bool:
        return isinstance(self.objects[i], DenseObjectPosterior)

    def is_dense(self, i: int) -> bool:
        """Whether object i has a dense pose belief (``objects[i]`` a :class:`~drake_belief.DenseObjectPosterior`)."""
        return self._is_dense(self._check_index(i))

    def group_distributions(self) -> list[GroupDistribution]:
        """The fused joint distribution of each group of :attr:`groups`, in that order.

        An exact group holds its joint (built when first read), a sampled one
        its accepted samples and weights, a group of one its object's
        :meth:`hypothesis_probabilities`.
        """
        result = []
        for group in self._groups:
            members = tuple(int(i) for i in group.members)
            joint = group.joint
            if joint is not None:
                result.append(GroupDistribution(members, joint=joint))
            elif group.samples is not None:
                weights = group.sample_weights
                assert weights is not None  # set with the samples
                result.append(GroupDistribution(members, samples=group.samples, weights=weights / weights.sum()))
            else:
                result.append(GroupDistribution(members, probabilities=self.hypothesis_probabilities(members[0])))
        return result

    def evidence_grid(self) -> OccupancyGrid:
        """A copy of the grid fusion weighed the hypotheses by: the robot's cells counted as swept.

        Copy-on-write; with robot cells, the first read marks them swept on a copy of the grid (``fuse``
        scores hypotheses from the robot's mask at their cells, and builds this grid only for dense
        beliefs and contact sets). Its p_j are :meth:`evidence_probabilities`.
        """
        return self._evidence().copy()

    def sample_worlds(self, n: int, seed=None) -> tuple[np.ndarray, np.ndarray]:
        """Draw ``n`` joint worlds from the fused model: which cells are occupied, and by which object states.

        Each group's joint state is drawn from its fused distribution (a group
        of one from its object's posterior, an exact group from its joint, a
        sampled group from its weighted joint samples); every cell an object's
        footprint covers is occupied, and every other cell holds stuff
        independently with its p_j (:meth:`evidence_probabilities`), the model
        :func:`~drake_belief.collision_probability` computes exactly. With
        contact sets, the stuff of their cells is drawn exactly given that
        every set holds an occupied cell (cell by cell, from the dynamic
        programme of :mod:`drake_belief.contact_sets`).

        Args:
            n: the number of worlds (at least 0).
            seed: a seed or ``numpy.random.Generator``.

        Returns:
            ``(occupied, hypotheses)``: bool (n, num_cells) occupied cells (flat
            indices), and int64 (n, num_objects) each object's hypothesis index
            (numbered as :meth:`hypothesis_probabilities`).

        Raises:
            InvalidParameterError: ``n`` not a non-negative integer.
            ContactSetsTooLargeError: a component of contact sets too large to
                sample (more than ``contact_sets.MAX_SAMPLING_TABLE`` table entries).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise InvalidParameterError(f"n must be a non-negative integer, got {n!r}")
        count = int(n)
        rng = np.random.default_rng(seed)
        num_cells = self._grid.num_cells
        hypotheses = np.zeros((count, len(self.objects)), dtype=np.int64)
        for group in self.group_distributions():
            members = list(group.members)
            if group.probabilities is not None:
                weights = np.asarray(group.probabilities, dtype=np.float64)
                hypotheses[:, members[0]] = rng.choice(weights.shape[0], size=count, p=weights / weights.sum())
            elif group.joint is not None:
                joint = np.asarray(group.joint, dtype=np.float64).reshape(-1)
                flat = rng.choice(joint.shape[0], size=count, p=joint / joint.sum())
                hypotheses[:, members] = np.stack(np.unravel_index(flat, group.joint.shape), axis=1)
            else:
                assert group.samples is not None and group.weights is not None  # a sampled group
                rows = rng.choice(group.samples.shape[0], size=count, p=group.weights / group.weights.sum())
                hypotheses[:, members] = group.samples[rows]
        p = np.asarray(self.evidence_probabilities(), dtype=np.float64).reshape(-1)
        occupied = np.empty((count, num_cells), dtype=bool)
        rows_per_chunk = max(1, (1 << 22) // max(num_cells, 1))
        for begin in range(0, count, rows_per_chunk):
            end = min(count, begin + rows_per_chunk)
            occupied[begin:end] = rng.random((end - begin, num_cells)) < p
        if self._contact is not None:
            # The contact sets' cells: stuff drawn given every set holds an occupied cell and each world's objects.
            for c, component in enumerate(self._contact.components):
                members = self._contact.group_of[c]
                unmet = np.full(count, component.full, dtype=np.int64)
                for i in members or ():
                    unmet &= ~self._contact.object_bits[(i, c)][hypotheses[:, i]]
                occupied[:, component.cells] = component.sample(unmet, rng)
        for i, posterior in enumerate(self.objects):
            drawn = np.unique(hypotheses[:, i])
            if isinstance(posterior, DenseObjectPosterior):
                belief = posterior.belief.to_object_belief(hypotheses=drawn)
                local = np.searchsorted(drawn, hypotheses[:, i])
            else:
                belief = posterior.belief
                local = hypotheses[:, i]
            offsets, indices = belief.footprint_offsets, belief.footprint_indices
            for h in np.unique(local):
                cells = indices[offsets[h] : offsets[h + 1]]
                if cells.size:
                    worlds = np.flatnonzero(local == h)
                    occupied[np.ix_(worlds, cells)] = True
        return occupied, hypotheses

    def hypothesis_probabilities(self, i: int) -> np.ndarray:
        """(H_i,) P(x_i = h | z, w) in the numbering of :meth:`joint` and the groups.

        An explicit object's ``probabilities``; a dense object's over the poses
        of :meth:`DensePoseBelief.support` (those with prior above 0).
        """
        i = self._check_index(i)
        posterior = self.objects[i]
        if isinstance(posterior, DenseObjectPosterior):
            return posterior.support_probabilities()
        return posterior.probabilities

    def joint(self, i: int, k: int) -> np.ndarray:
        """P(x_i, x_k | z, w) as an array (H_i, H_k) (a dense object's poses numbered as its support)."""
        i, k = self._check_index(i), self._check_index(k)
        p_i, p_k = self.hypothesis_probabilities(i), self.hypothesis_probabilities(k)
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
        assert group.samples is not None and group.sample_weights is not None  # no joint: a sampled group
        np.add.at(counts, (group.samples[:, a], group.samples[:, b]), group.sample_weights)
        return counts / counts.sum()

    def type_cell_sums(self, i: int) -> np.ndarray:
        """(T, num_cells) sum of P(h) over object i's hypotheses of type t covering each cell, unclipped.

        :meth:`type_overlap` is this clipped to at most 1 (it guards rounding) and
        shaped as the grid; a dense object has one type. Cached per object. An
        explicit object's sums are computed at its covered cells only
        (:meth:`type_cell_sums_near`) and are zero elsewhere.
        """
        i = self._check_index(i)
        posterior = self.objects[i]
        if i not in self._type_sums and isinstance(posterior, DenseObjectPosterior):
            self._type_sums[i] = posterior.overlap().reshape(1, -1)  # one type: the shape of every bin
        if i not in self._type_sums:
            cells, sums = self.type_cell_sums_near(i)
            self._type_sums[i] = _cells.scatter(self._grid.num_cells, cells, sums)
        return self._type_sums[i]

    def type_cell_sums_near(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """An explicit object's :meth:`type_cell_sums` at the cells its footprints cover only: ``(cells, sums)``.

        ``cells`` is ``belief.cells()`` (sorted flat indices, read-only) and
        ``sums`` the (T, len(cells)) sums there (read-only), the same values bit
        for bit; every other cell's sums are 0. O(footprint entries + covered
        cells), nothing per grid cell. Cached per object.

        Raises:
            InvalidParameterError: object i has a dense pose belief (its sums are
                a convolution over the grid: :meth:`type_cell_sums`).
        """
        i = self._check_index(i)
        posterior = self.objects[i]
        if isinstance(posterior, DenseObjectPosterior):
            raise InvalidParameterError(f"object {i} has a dense pose belief; use type_cell_sums({i})")
        if i not in self._sparse_type_sums:
            cells, sums, _ = _cells.type_sums_near(posterior.belief, posterior.probabilities)
            self._sparse_type_sums[i] = (cells, sums)
        return self._sparse_type_sums[i]

    def type_overlap(self, i: int, num_types: int | None = None) -> np.ndarray:
        """P(m_j = object i with type t | z, w), array ``(num_types,) + grid.shape`` (Eqn 10 per type).

        The hypotheses' ``types`` say which type each is (all type 0 without
        them; a dense object has one type); ``num_types`` (by default the largest
        type index + 1) pads types without hypotheses with zeros.
        """
        i = self._check_index(i)
        return self.type_overlap_flat(i, num_types).reshape((-1,) + self._grid.shape)

    def type_overlap_flat(self, i: int, num_types: int | None = None, dtype: type = np.float64) -> np.ndarray:
        """:meth:`type_overlap` as a new (num_types, num_cells) array of ``dtype`` (each value cast from float64).

        An explicit object's array is written at its covered cells only (the
        rest are the zeros of ``np.zeros``, pages untouched until read).
        """
        i = self._check_index(i)
        if num_types is not None and (
            isinstance(num_types, (bool, np.bool_)) or not isinstance(num_types, (int, np.integer))
        ):
            raise InvalidParameterError(f"num_types must be an integer or None, got {num_types!r}")
        dense = isinstance(self.objects[i], DenseObjectPosterior)
        sums = self.type_cell_sums(i) if dense else self.type_cell_sums_near(i)[1]
        count = sums.shape[0] if num_types is None else int(num_types)
        if count < sums.shape[0]:
            raise InvalidParameterError(f"num_types {num_types!r} is below the {sums.shape[0]} types of object {i}")
        # min(., 1) guards rounding above 1 (the sum over one object's hypotheses is a probability).
        if dense:
            values = np.zeros((count, self._grid.num_cells), dtype=dtype)
            values[: sums.shape[0]] = np.minimum(sums, 1.0)
            return values
        cells = self.type_cell_sums_near(i)[0]
        padded = np.zeros((count, cells.shape[0]))
        np.minimum(sums, 1.0, out=padded[: sums.shape[0]])
        return _cells.scatter(self._grid.num_cells, cells, padded, dtype)

    def overlap(self, i: int) -> np.ndarray:
        """P(object i occupies cell j | z, w), array of ``grid.shape`` (Eqn 10).

        For a dense object, :meth:`DenseObjectPosterior.overlap`: the convolution
        of its pose posterior with its templates.
        """
        i = self._check_index(i)
        dense = self.objects[i]
        if isinstance(dense, DenseObjectPosterior):
            return dense.overlap()
        if i not in self._overlaps:
            cells, values = self.overlap_near(i)
            dense = _cells.scatter(self._grid.num_cells, cells, values).reshape(self.grid.shape)
            dense.setflags(write=False)
            self._overlaps[i] = dense
        return self._overlaps[i]

    def overlap_near(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`overlap` of an explicit object at the cells its footprints cover: ``(cells, values)``.

        ``cells`` as :meth:`type_cell_sums_near`, ``values`` P(object i occupies
        cell j | z, w) there (read-only; the same values bit for bit as
        :meth:`overlap`, which is 0 at every other cell).

        Raises:
            InvalidParameterError: object i has a dense pose belief.
        """
        cells, sums = self.type_cell_sums_near(i)
        values = np.minimum(sums.sum(axis=0), 1.0)
        values.setflags(write=False)
        return cells, values

    def _near_objects(self) -> tuple[np.ndarray, np.ndarray]:
        """The sorted flat cells some footprint covers, and s_j there (:func:`._cells.sparse_object_cells`)."""
        if self._sparse is None:
            explicit = [p for p in self.objects if not isinstance(p, DenseObjectPosterior)]
            cells, s = _cells.sparse_object_cells(explicit)
            for i, posterior in enumerate(self.objects):
                if isinstance(posterior, DenseObjectPosterior):
                    # A dense object's overlap is zero outside the cells its support covers (there
                    # its FFT convolution holds rounding only).
                    covered = posterior.belief.covered_cells()
                    values = self.overlap(i).reshape(-1)[covered]
                    union = np.union1d(cells, covered)
                    total = np.zeros(union.shape[0])
                    total[np.searchsorted(union, cells)] += s
                    total[np.searchsorted(union, covered)] += values
                    cells, s = union, np.minimum(total, 1.0)
            cells.setflags(write=False)
            s.setflags(write=False)
            self._sparse = (cells, s)
        return self._sparse

    def object_cell_probability(self) -> np.ndarray:
        """s_j = sum_i P(m_j = object i | z, w), array of ``grid.shape``."""
        if self._object_cells is None:
            # The overlaps of different objects are exclusive, so the sum is a probability (up to rounding).
            cells, s = self._near_objects()
            values = np.zeros(self._grid.num_cells)
            values[cells] = s
            values = values.reshape(self.grid.shape)
            values.setflags(write=False)
            self._object_cells = values
        return self._object_cells

    def occupancy_near_objects(self) -> tuple[np.ndarray, np.ndarray]:
        """The cell posterior only where it differs from the grid's own: ``(cells, values)``.

        Every cell outside some footprint has s_j = 0, so its posterior is the
        grid's p_j (:meth:`evidence_probabilities`); this returns the sorted flat
        indices of the covered cells (int64) and s_j + p_j (1 - s_j) there
        (Eqns 6 and 10), in O(covered cells) time and memory, nothing per grid
        cell. Both arrays are read-only. With contact sets their cells are
        included too (there the posterior is conditioned on the sets).
        """
        cells, s = self._near_objects()
        if self._snapshot is None:  # the grid's own values, the robot's cells at the swept occupancy
            values = _cells.occupancy_near_objects(self._original, cells, s, self._robot_cells)
        else:
            values = _cells.occupancy_near_objects(self._snapshot, cells, s)
        if self._contact is not None:
            # The contact sets' cells differ from the grid's own too: their values replace or join these.
            contact_cells, contact_values = self._contact_occupancy()
            union = np.union1d(cells, contact_cells)
            merged = np.zeros(union.shape[0])
            merged[np.searchsorted(union, cells)] = values
            merged[np.searchsorted(union, contact_cells)] = contact_values
            cells, values = union, merged
        values.setflags(write=False)
        return cells, values

    @property
    def occupancy(self) -> np.ndarray:
        """P(m_j occupied | z, w) = s_j + p_j (1 - s_j) (Eqns 6 and 10), array of ``grid.shape``.

        p_j is :meth:`evidence_probabilities`: the robot's cells hold no object.
        Computed when first read, as a copy of :meth:`evidence_probabilities`
        with the covered cells overwritten; see
        :meth:`occupancy_near_objects` for the covered cells alone.
        """
        if self._cell_probabilities is None:
            cells, s = self._near_objects()
            values = self._evidence_copy()  # with the covered cells overwritten
            flat = values.reshape(-1)
            p = flat[cells]
            flat[cells] = s + p * (1.0 - s)
            if self._contact is not None:
                contact_cells, contact_values = self._contact_occupancy()
                values.reshape(-1)[contact_cells] = contact_values
            values.setflags(write=False)
            self._cell_probabilities = values
        return self._cell_probabilities
