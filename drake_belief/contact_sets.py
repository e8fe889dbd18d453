"""Contact sets: evidence that at least one cell of a set is occupied, conditioned on exactly.

A contact of unknown location (a link that touched something, somewhere) says
of a set c of cells: *at least one of them is occupied*, by an object or by
stuff. Under the generative model of fusion (Sec. VI of the paper: given the
joint object state x, a footprint cell holds its object, every other cell holds
stuff independently with the grid's p_j), the evidence E = "every set holds an
occupied cell" has the likelihood::

    P(E | x, w) = f(U(x)),   U(x) = the sets that no footprint of x meets,
    f(U) = P(every set of U holds a stuff cell)

(a set met by a footprint is satisfied; a set not met has none of its cells
covered, so only stuff can satisfy it). Sets that share no cell are
independent, so f is a product over the **components** of the "shares a cell"
graph of the sets, and each component's f is computed for every subset U of
its k sets at once by a dynamic programme over its n cells::

    F_n(U) = [U empty],   F_t(U) = p_t F_{t+1}(U minus the sets holding cell t) + (1 - p_t) F_{t+1}(U)

f(U) = F_0(U): a sum of non-negative terms (no inclusion-exclusion, so no
cancellation), O(n 2^k) time and O(2^k) memory per component. A component is
refused (:class:`~drake_belief.errors.ContactSetsTooLargeError`) past
``MAX_SETS_PER_COMPONENT`` sets or ``MAX_COMPONENT_WORK`` cells x 2^k.

Cell posteriors: a cell j of a component, not covered by x, holds stuff with
P(stuff_j | x, E, w) = p_j f(U(x) minus the sets holding j) / f(U(x)); cells in no
set keep p_j. Collision with a cell set D (no footprint meeting it):
P(no stuff in D | x, E, w) = prod_{j in D} (1 - p_j) f_{D free}(U(x)) / f(U(x)),
f_{D free} being f with p_j = 0 on D.

:mod:`drake_belief.fusion` multiplies each joint object state's weight by
P(E | x, w) (objects whose hypotheses reach one component are fused as one
group); the :class:`~drake_belief.posterior.Posterior` keeps a
:class:`ContactState` so that its cell posteriors, ``sample_worlds`` and the
planning queries condition on E too.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from drake_belief.errors import ContactSetsTooLargeError, InvalidParameterError, InvalidTypeError
from drake_belief.sensor_model import probability_from_log_odds
from drake_belief.voxel_grid import VoxelGrid, cell_indices

__all__ = [
    "MAX_COMPONENT_WORK",
    "MAX_SAMPLING_TABLE",
    "MAX_SETS_PER_COMPONENT",
    "ContactComponent",
    "ContactState",
    "contact_components",
    "contact_set_indices",
    "footprints_meet",
    "merge_groups",
    "stuff_probabilities",
]

MAX_SETS_PER_COMPONENT = 16  # 2^16 subsets U per component
MAX_COMPONENT_WORK = 1 << 26  # cells x 2^sets of one component's dynamic programme
MAX_SAMPLING_TABLE = 1 << 22  # (cells + 1) x 2^sets floats kept to sample a component's stuff (32 MiB)


def stuff_probabilities(occupancy, flat: np.ndarray, unobserved: float | None = None) -> np.ndarray:
    """The fusion probabilities p_j of the given flat cells (swept cells at the swept value).

    The same numbers as ``occupancy.fusion_probabilities().reshape(-1)[flat]``,
    computed for these cells only. With ``unobserved`` (a contact stuff prior,
    ``fuse(..., contact_stuff_prior=...)``), the cells without evidence (never
    observed, not swept) take that value instead of the grid's prior.
    """
    values = probability_from_log_odds(np.asarray(occupancy.log_odds).reshape(-1)[flat])
    swept = np.asarray(occupancy.swept).reshape(-1)[flat]
    if unobserved is not None:
        values[~np.asarray(occupancy.observed).reshape(-1)[flat] & ~swept] = unobserved
    values[swept] = occupancy.swept_occupancy
    return values


def footprints_meet(belief, cell_mask: np.ndarray) -> np.ndarray:
    """Bool (H,): does hypothesis h's footprint hold a cell of ``cell_mask`` (flat bool of num_cells).

    One gather over every footprint entry and one OR-reduction per hypothesis.
    """
    result = np.zeros(belief.num_hypotheses, dtype=bool)
    indices = belief.footprint_indices
    if indices.shape[0] == 0:
        return result
    hit = cell_mask[indices]
    starts = belief.footprint_offsets[:-1]
    nonempty = starts < belief.footprint_offsets[1:]
    # reduceat of a slice [a, a) returns entry a, so only non-empty slices are reduced.
    result[nonempty] = np.logical_or.reduceat(hit, starts[nonempty])
    return result


def contact_set_indices(grid: VoxelGrid, contact_sets: object) -> list[np.ndarray]:
    """Each contact set's sorted unique flat cells (:func:`~drake_belief.voxel_grid.cell_indices`'s rule).

    Args:
        grid: the voxel grid.
        contact_sets: a list or tuple of cell sets, each a bool mask (of
            ``grid.shape`` or flat) or flat indices.

    Raises:
        InvalidTypeError: ``contact_sets`` not a list or tuple (a lone mask or array included).
        InvalidParameterError: a bad mask or index array, or an empty set (named ``contact_sets[k]``).
        CellOutOfGridError: an index outside the grid.
    """
    if isinstance(contact_sets, np.ndarray) or not isinstance(contact_sets, (list, tuple)):
        raise InvalidTypeError(
            f"contact_sets must be a list of cell sets (masks or flat indices), got {type(contact_sets).__name__}; "
            "pass one set as [cells]"
        )
    result = []
    for k, cells in enumerate(contact_sets):
        flat = cell_indices(grid, cells, f"contact_sets[{k}]")
        if flat.shape[0] == 0:
            raise InvalidParameterError(f"contact_sets[{k}] is empty: a contact set needs at least one cell")
        result.append(flat)
    return result


class ContactComponent:
    """A connected component of contact sets that share cells, with its f(U) for every subset U.

    Attributes:
        set_numbers: the sets' indices in the ``contact_sets`` given to ``fuse``; bit b of a subset is set_numbers[b].
        cells: (n,) sorted flat cells of the sets' union.
        membership: (n,) int64 bits: which of the component's sets hold each cell.
        p: (n,) the cells' stuff probabilities p_j.
        satisfied: (2^k,) f(U) = P(every set of U holds a stuff cell), read-only.
    """

    def __init__(self, set_numbers: Sequence[int], sets: Sequence[np.ndarray], p_of: dict):
        self.set_numbers = tuple(int(s) for s in set_numbers)
        k = len(sets)
        self.cells = np.unique(np.concatenate(sets)).astype(np.int64)
        n = self.cells.shape[0]
        if k > MAX_SETS_PER_COMPONENT or n * (1 << k) > MAX_COMPONENT_WORK:
            raise ContactSetsTooLargeError(
                f"contact_sets {list(self.set_numbers)} share cells: {k} sets over {n} cells, exact conditioning "
                f"costs {n} x 2^{k} (at most {MAX_SETS_PER_COMPONENT} sets and {MAX_COMPONENT_WORK} cells x 2^sets "
                "per component of overlapping sets)"
            )
        membership = np.zeros(n, dtype=np.int64)
        for bit, flat in enumerate(sets):
            membership[np.searchsorted(self.cells, flat)] |= np.int64(1) << bit
        self.membership = membership
        self.p = np.array([p_of[int(j)] for j in self.cells], dtype=np.float64)
        self.full = (1 << k) - 1
        self.satisfied = self.table()
        self.satisfied.setflags(write=False)
        self._rows: np.ndarray | None = None

    @property
    def num_sets(self) -> int:
        return len(self.set_numbers)

    def _rows_backward(self, p: np.ndarray, keep: bool) -> np.ndarray:
        size = self.full + 1
        subsets = np.arange(size, dtype=np.int64)
        f = np.zeros(size)
        f[0] = 1.0
        rows = [f] if keep else None
        for t in range(self.cells.shape[0] - 1, -1, -1):
            f = p[t] * f[subsets & ~self.membership[t]] + (1.0 - p[t]) * f
            if rows is not None:
                rows.append(f)
        return np.array(rows[::-1]) if rows is not None else f

    def table(self, free: np.ndarray | None = None) -> np.ndarray:
        """(2^k,) P(every set of U holds a stuff cell), with no stuff in the cells where ``free`` (n,) is True."""
        p = self.p if free is None else np.where(free, 0.0, self.p)
        return self._rows_backward(p, keep=False)

    def free_ratio(self, free: np.ndarray) -> np.ndarray:
        """(2^k,) f_{free}(U) / f(U): P(no stuff in the ``free`` cells | E_U) / prod over them of (1 - p_j).

        0 where f(U) is 0 (no state of positive probability has that U).
        """
        numerator = self.table(free)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.satisfied > 0.0, numerator / np.where(self.satisfied > 0.0, self.satisfied, 1.0), 0.0)

    def bits(self, belief) -> np.ndarray:
        """(H,) int64: which of the component's sets each hypothesis's footprint meets (bit b: set b)."""
        result = np.zeros(belief.num_hypotheses, dtype=np.int64)
        indices = belief.footprint_indices
        if indices.shape[0] == 0:
            return result
        positions = np.minimum(np.searchsorted(self.cells, indices), self.cells.shape[0] - 1)
        inside = self.cells[positions] == indices
        if not inside.any():
            return result
        entry_bits = np.where(inside, self.membership[positions], 0)
        starts = belief.footprint_offsets[:-1]
        nonempty = starts < belief.footprint_offsets[1:]
        result[nonempty] = np.bitwise_or.reduceat(entry_bits, starts[nonempty])
        return result

    def stuff_given(self, unmet: np.ndarray) -> np.ndarray:
        """(len(unmet), n): P(stuff_j | E, the sets ``unmet`` not met by objects), for each pattern and cell j."""
        unmet = np.asarray(unmet, dtype=np.int64)
        f = self.satisfied
        denominator = f[unmet]
        numerator = f[unmet[:, None] & ~self.membership[None, :]]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(
                denominator[:, None] > 0.0, numerator / np.where(denominator > 0.0, denominator, 1.0)[:, None], 0.0
            )
        return self.p[None, :] * ratio

    def sample(self, unmet: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N, n) bool stuff of the component's cells, drawn exactly given E and each world's unmet sets.

        Cell by cell: P(stuff_t | the draws so far) = p_t F_{t+1}(U') / F_t(U'), U' the
        sets still unsatisfied. Keeps the (n + 1) x 2^k table F.

        Raises:
            ContactSetsTooLargeError: the table would hold more than ``MAX_SAMPLING_TABLE`` floats.
        """
        n = self.cells.shape[0]
        if (n + 1) * (self.full + 1) > MAX_SAMPLING_TABLE:
            raise ContactSetsTooLargeError(
                f"sampling contact_sets {list(self.set_numbers)} needs a table of {n + 1} x 2^{self.num_sets} "
                f"floats (at most {MAX_SAMPLING_TABLE})"
            )
        if self._rows is None:
            self._rows = self._rows_backward(self.p, keep=True)
        rows = self._rows
        state = np.asarray(unmet, dtype=np.int64).copy()
        out = np.zeros((state.shape[0], n), dtype=bool)
        for t in range(n):
            after = state & ~self.membership[t]
            with np.errstate(divide="ignore", invalid="ignore"):
                chance = np.where(rows[t, state] > 0.0, self.p[t] * rows[t + 1, after] / rows[t, state], 0.0)
            drawn = rng.random(state.shape[0]) < chance
            out[:, t] = drawn
            state = np.where(drawn, after, state)
        return out


def contact_components(
    flats: Sequence[np.ndarray], occupancy, unobserved: float | None = None
) -> list[ContactComponent]:
    """The components of the "shares a cell" graph of the sets, each with its f(U) table.

    ``occupancy`` gives the p_j (:func:`stuff_probabilities`; fusion passes its
    evidence grid, the robot's cells counted as swept), the cells without
    evidence at ``unobserved`` where given (the contact stuff prior).

    Raises:
        ContactSetsTooLargeError: a component past the stated size.
    """
    count = len(flats)
    parent = list(range(count))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if count:
        cells = np.concatenate(flats)
        owners = np.concatenate([np.full(f.shape[0], k, dtype=np.int64) for k, f in enumerate(flats)])
        order = np.argsort(cells, kind="stable")
        cells, owners = cells[order], owners[order]
        same = cells[1:] == cells[:-1]
        for a, b in zip(owners[:-1][same], owners[1:][same]):
            root_a, root_b = find(int(a)), find(int(b))
            if root_a != root_b:
                parent[max(root_a, root_b)] = min(root_a, root_b)
        union = np.unique(cells)
        p_of = dict(zip(union.tolist(), stuff_probabilities(occupancy, union, unobserved).tolist()))
    else:
        p_of = {}
    members: dict[int, list[int]] = {}
    for k in range(count):
        members.setdefault(find(k), []).append(k)
    return [ContactComponent(ks, [flats[k] for k in ks], p_of) for ks in members.values()]


def merge_groups(groups: Iterable[tuple[int, ...]], reach: Sequence[Iterable[int]]) -> list[tuple[int, ...]]:
    """Groups of objects with those that reach a common contact component merged (sorted members).

    Args:
        groups: the groups of touching objects.
        reach: per object, the indices of the components its hypotheses' cells reach.
    """
    group_list = [tuple(g) for g in groups]
    parent = list(range(len(group_list)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    group_of_object = {i: g for g, members in enumerate(group_list) for i in members}
    first: dict[int, int] = {}
    for i, components in enumerate(reach):
        for component in components:
            g = group_of_object[i]
            if component in first:
                root_a, root_b = find(first[component]), find(g)
                if root_a != root_b:
                    parent[max(root_a, root_b)] = min(root_a, root_b)
            else:
                first[component] = g
    merged: dict[int, list[int]] = {}
    for g, members in enumerate(group_list):
        merged.setdefault(find(g), []).extend(members)
    return [tuple(sorted(members)) for members in merged.values()]


class ContactState:
    """What a fused posterior keeps of its contact sets (see the module docstring).

    Attributes:
        sets: each set's sorted flat cells, in the order given to ``fuse`` (read-only).
        components: the :class:`ContactComponent` of each group of overlapping sets.
        group_of: per component, the members of the fused group whose hypotheses
            reach it, or None when no object reaches it.
        object_bits: ``object_bits[(i, c)]``: (H_i,) which sets of component c each
            hypothesis of object i meets (hypotheses numbered as
            :meth:`Posterior.hypothesis_probabilities`), for each member i of group_of[c].
        footprints: per object index of a contact group, the explicit belief
            whose footprints those hypotheses have (a dense object's stand-in over its support).
    """

    def __init__(self, sets, components, group_of, object_bits, footprints):
        for flat in sets:
            flat.setflags(write=False)
        self.sets = tuple(sets)
        self.components = list(components)
        self.group_of = list(group_of)
        self.object_bits = dict(object_bits)
        self.footprints = dict(footprints)

    def add_group(self, members, reached, footprints, max_joint: int, names) -> list[int]:
        """Record a fused group that reaches the components ``reached``; returns its hypothesis counts.

        Args:
            members: the group's object indices.
            reached: the components its hypotheses reach.
            footprints: per member, the explicit belief of its hypotheses.
            max_joint: the most joint states fusion enumerates.
            names: every object's display name.

        Raises:
            ContactSetsTooLargeError: more than ``max_joint`` joint states.
        """
        sizes = [footprints[i].num_hypotheses for i in members]
        states = float(np.prod(np.array(sizes, dtype=np.float64)))
        if states > max_joint:
            raise ContactSetsTooLargeError(
                f"objects {[names[i] for i in members]} are coupled by contact sets; their joint has {states:.0f} "
                f"states (hypotheses {sizes}), more than max_joint_hypotheses={max_joint}: contact sets are "
                "conditioned on exactly, never by sampling"
            )
        for c in reached:
            self.group_of[c] = tuple(members)
            for i in members:
                self.object_bits[(i, c)] = self.components[c].bits(footprints[i])
        for i in members:
            self.footprints[i] = footprints[i]
        return sizes

    def occupancy(self, near_cells: np.ndarray, near_s: np.ndarray, group_array) -> tuple[np.ndarray, np.ndarray]:
        """(sorted cells, P(m_j occupied | z, w, E)) at every contact set's cells.

        Args:
            near_cells, near_s: the sorted cells some footprint covers and s_j there.
            group_array: members -> the group's exact joint (1-D for a group of one).
        """
        cells, values = [], []
        for c, component in enumerate(self.components):
            members = self.group_of[c]
            joint = None if members is None else group_array(members)
            s = np.zeros(component.cells.shape[0])
            if near_cells.shape[0]:
                positions = np.minimum(np.searchsorted(near_cells, component.cells), near_cells.shape[0] - 1)
                hit = near_cells[positions] == component.cells
                s[hit] = near_s[positions[hit]]
            cells.append(component.cells)
            values.append(np.minimum(s + self.stuff_occupancy(c, joint), 1.0))
        flat, values_flat = np.concatenate(cells), np.concatenate(values)
        order = np.argsort(flat)
        flat, values_flat = flat[order], values_flat[order]
        flat.setflags(write=False)
        values_flat.setflags(write=False)
        return flat, values_flat

    def cells(self) -> np.ndarray:
        """Sorted flat cells of every contact set."""
        if not self.components:
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.concatenate([c.cells for c in self.components]))

    def unmet_pattern(self, c: int, shape: tuple[int, ...]) -> np.ndarray:
        """int64 array of ``shape`` (the group's joint): the sets of component c that no member meets."""
        component = self.components[c]
        members = self.group_of[c]
        if members is None:
            return np.full(shape, component.full, dtype=np.int64)
        met = np.zeros(shape, dtype=np.int64)
        for a, i in enumerate(members):
            view = [1] * len(shape)
            view[a] = shape[a]
            met = met | self.object_bits[(i, c)].reshape(view)
        return component.full & ~met

    def log_likelihood(self, members: Sequence[int], shape: tuple[int, ...], components: Iterable[int]) -> np.ndarray:
        """log P(E_c for the given components | x) over a group's joint states (an array of ``shape``)."""
        total = np.zeros(shape)
        for c in components:
            with np.errstate(divide="ignore"):
                total = total + np.log(self.components[c].satisfied[self.unmet_pattern(c, shape)])
        return total

    def stuff_occupancy(self, c: int, joint: np.ndarray | None) -> np.ndarray:
        """(n,) sum_x P(x | E) [j not covered by x] P(stuff_j | x, E) at component c's cells.

        ``joint``: the reaching group's joint over its members (1-D for a group
        of one); None when no object reaches the component.
        """
        component = self.components[c]
        members = self.group_of[c]
        if members is None or joint is None:
            return component.stuff_given(np.array([component.full]))[0]
        pattern = self.unmet_pattern(c, joint.shape)
        result = np.zeros(component.cells.shape[0])
        for unmet in np.unique(pattern[joint > 0.0]):
            weights = np.where(pattern == unmet, joint, 0.0)
            mass = float(weights.sum())
            covered = np.zeros(component.cells.shape[0])
            for a, i in enumerate(members):
                marginal = weights.sum(axis=tuple(ax for ax in range(joint.ndim) if ax != a))
                covered += _coverage(self.footprints[i], marginal, component.cells)
            result += np.maximum(mass - covered, 0.0) * component.stuff_given(np.array([unmet]))[0]
        return result


def _coverage(belief, weights: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(len(cells),) sum over hypotheses h of weights[h] [cell in J(h)], at the sorted ``cells``."""
    indices = belief.footprint_indices
    if indices.shape[0] == 0:
        return np.zeros(cells.shape[0])
    positions = np.minimum(np.searchsorted(cells, indices), cells.shape[0] - 1)
    inside = cells[positions] == indices
    owners = np.repeat(np.arange(belief.num_hypotheses), np.diff(belief.footprint_offsets))
    return np.bincount(positions[inside], weights=weights[owners[inside]], minlength=cells.shape[0])
