"""Planning queries on a fused belief: collision risk, information gain, boxes for planners.

These answer, from a :class:`~drake_belief.posterior.Posterior`, the questions a
motion planner asks of the belief (``docs/design.md``, "Planning with the
belief"). A motion is represented by the set C of grid cells it sweeps.

Collision probability, exact under the generative model of fusion (Sec. VI of
the paper: the labelled-cell model behind Eqns 6, 10 and 14). Given the object
state x, a cell in some footprint holds that object, and every other cell
holds stuff independently with probability p_j (the grid's fusion probability,
swept cells at the swept value). So::

    P(no contact | x, w) = [no footprint of x meets C] · prod_{j in C} (1 - p_j)
    P(no contact | z, w) = prod_groups sum_x P(x | z, w) [no footprint of x meets C] · prod_{j in C} (1 - p_j)

where groups are the independently fused groups of objects (their joint is
exact, or a set of weighted joint samples). With contact sets (E: each set
holds an occupied cell), each joint state's term also carries
P(no stuff in C | x, E) / prod_{j in C} (1 - p_j) = f_{C free}(U(x)) / f(U(x))
per component of sets (:mod:`drake_belief.contact_sets`), exact too; groups
reaching contact sets are always enumerated, never sampled.

Expected information gain of a sweep through C that reports one bit (contact
or not) about object k: the mutual information between that bit and x_k (or
``key(label)`` of x_k), i.e. the expected decrease of the entropy of x_k's
posterior, in bits. After no contact, P(x_k) is proportional to
sum over its group-mates of P(x | z, w) [no footprint meets C]; after contact, to
P(x_k | z, w) minus that times the other factors of P(no contact).

Cost: each query builds the per-hypothesis test "footprint meets C" in one
vectorised pass over every footprint entry (a grid-sized bool mask gathered at
``footprint_indices`` and OR-reduced over ``footprint_offsets``), then sums
probabilities; no dense matrix products.
"""

from __future__ import annotations

import collections
import collections.abc
import math
from collections.abc import Callable, Hashable, Sequence

import numpy as np

from drake_belief._jit import njit
from drake_belief._validation import check_object_index
from drake_belief.contact_sets import footprints_meet, stuff_probabilities
from drake_belief.dense_fusion import DenseObjectPosterior
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.posterior import GroupDistribution, Posterior
from drake_belief.voxel_grid import VoxelGrid, cell_indices, cell_mask

ArrayLike = np.typing.ArrayLike


# -- input checks ---------------------------------------------------------------------------------


def flat_cells(grid: VoxelGrid, cells: ArrayLike, name: str = "cells") -> np.ndarray:
    """Sorted unique flat indices of a cell set: :func:`drake_belief.voxel_grid.cell_indices`.

    A bool mask (of ``grid.shape``, or flat) or integer flat indices (1-D); an
    integer array of the grid's shape is refused, never read as indices.

    Raises:
        InvalidParameterError: a mask of the wrong shape, an integer array of
            more than one dimension, or an array that is neither bool nor
            integer (the message names the shape or dtype).
        CellOutOfGridError: a flat index outside the grid (named in the message).
    """
    return cell_indices(grid, cells, name)


def _cell_mask(grid: VoxelGrid, flat: np.ndarray) -> np.ndarray:
    mask = np.zeros(grid.num_cells, dtype=bool)
    mask[flat] = True
    return mask


cell_probabilities = stuff_probabilities  # the fusion probabilities p_j of given flat cells


# -- the queries ----------------------------------------------------------------------------------


def check_posterior(posterior: object) -> Posterior:
    """``posterior`` if it is a :class:`~drake_belief.posterior.Posterior` (what :func:`~drake_belief.fuse` returns).

    Raises:
        InvalidTypeError: anything else, named.
    """
    if not isinstance(posterior, Posterior):
        raise InvalidTypeError(
            f"posterior must be a fused Posterior, got {type(posterior).__name__} (fuse returns one)"
        )
    return posterior


class _Evaluation:
    """The pieces both queries share, for one posterior and one cell set.

    ``free[i][h]`` is the factor that object i in state h contributes to
    P(no contact | x): [footprint misses C], or, for an ignored object,
    1 / prod_{j in J(h) and C} (1 - p_j) (its cells hold it, not stuff).
    """

    def __init__(
        self,
        posterior: Posterior,
        flat: np.ndarray,
        ignore: frozenset = frozenset(),
        stuff_flat: np.ndarray | None = None,
    ):
        self.groups = posterior.group_distributions()
        grid = posterior.grid
        mask = _cell_mask(grid, flat)
        if stuff_flat is not None:
            stuff_flat = flat[_cell_mask(grid, stuff_flat)[flat]]  # stuff counts in these cells of C only
        else:
            stuff_flat = flat
        p = cell_probabilities(posterior.evidence_grid(), stuff_flat)
        if posterior.contact is not None:  # the sets' cells hold stuff with the p_j fusion gave them
            for component in posterior.contact.components:
                positions = np.minimum(np.searchsorted(component.cells, stuff_flat), component.cells.shape[0] - 1)
                inside = component.cells[positions] == stuff_flat
                p[inside] = component.p[positions[inside]]
        self.free = []
        for i, object_posterior in enumerate(posterior.objects):
            if isinstance(object_posterior, DenseObjectPosterior):
                belief = object_posterior.belief
                # Pose (k, a) meets C iff a lies in C dilated by -T_k: one exact pass per bin.
                support = belief.support()
                if i in ignore:
                    log_free = -np.log1p(-np.minimum(p, 1.0 - 1e-12))
                    sums = belief.poses_meeting(stuff_flat, log_free).reshape(-1)[support]
                    self.free.append(np.exp(sums))
                else:
                    self.free.append((~belief.poses_meeting(flat).reshape(-1)[support]).astype(np.float64))
                continue
            belief = object_posterior.belief
            if i in ignore:
                # p_j = 1 would make the factor infinite (and the cells' product 0); such a
                # cell is taken as 1 - 1e-12 here, so the answer stays finite.
                log_free = np.zeros(grid.num_cells)
                log_free[stuff_flat] = -np.log1p(-np.minimum(p, 1.0 - 1e-12))
                self.free.append(np.exp(_sum_over_footprints(belief, log_free)))
            else:
                self.free.append((~footprints_meet(belief, mask)).astype(np.float64))
        if ignore:
            p = np.minimum(p, 1.0 - 1e-12)
        self.cells_free = float(np.prod(1.0 - p)) if p.size else 1.0  # prod_{j in C} (1 - p_j)
        self.joint_factor: dict[int, np.ndarray] = {}  # group number -> contact factor over its joint
        if posterior.contact is not None:
            self._contact_factors(posterior, _cell_mask(grid, stuff_flat))
        self.group_free = [self._group_free(g) for g in self.groups]

    def _contact_factors(self, posterior: Posterior, stuff_mask: np.ndarray) -> None:
        """P(no stuff in C | x, E) / prod_{j in C} (1 - p_j) = f_{C free}(U(x)) / f(U(x)) per contact component.

        A group of one takes it into its object's factors, a larger group into
        ``joint_factor``, a component no object reaches into ``cells_free``.
        """
        contact = posterior.contact
        assert contact is not None  # called with contact sets only
        number_of = {g.members: n for n, g in enumerate(self.groups)}
        for c, component in enumerate(contact.components):
            free = stuff_mask[component.cells]
            if not free.any():
                continue
            ratio = component.free_ratio(free)
            members = contact.group_of[c]
            if members is None:
                self.cells_free *= float(ratio[component.full])
            elif len(members) == 1:
                i = members[0]
                self.free[i] = self.free[i] * ratio[component.full & ~contact.object_bits[(i, c)]]
            else:
                n = number_of[members]
                shape = tuple(self.free[i].shape[0] for i in members)
                factor = ratio[contact.unmet_pattern(c, shape)]
                self.joint_factor[n] = self.joint_factor[n] * factor if n in self.joint_factor else factor

    def _joint_free(self, group: GroupDistribution, keep: int | None = None) -> np.ndarray:
        """joint · prod over members (but ``keep``) of their factors (and the contact factor), on the states with
        non-zero factor."""
        joint = group.joint
        assert joint is not None  # called for groups fused exactly
        selection = [
            np.flatnonzero(self.free[i]) if a != keep else np.arange(joint.shape[a])
            for a, i in enumerate(group.members)
        ]
        values = joint[np.ix_(*selection)]
        contact = self.joint_factor.get(next(n for n, g in enumerate(self.groups) if g is group))
        if contact is not None:
            values = values * contact[np.ix_(*selection)]
        for a, i in enumerate(group.members):
            if a != keep:
                shape = [1] * joint.ndim
                shape[a] = selection[a].shape[0]
                factor = self.free[i][selection[a]]
                if not np.all(factor == 1.0):
                    values = values * factor.reshape(shape)
        return values

    def _sample_free(self, group: GroupDistribution, keep: int | None = None) -> np.ndarray:
        assert group.samples is not None  # called for sampled groups
        free = np.ones(group.samples.shape[0])
        for a, i in enumerate(group.members):
            if a != keep:
                free *= self.free[i][group.samples[:, a]]
        return free

    def _group_free(self, group: GroupDistribution) -> float:
        """sum_x P_g(x) prod over members of their no-contact factors."""
        if group.probabilities is not None:
            return float(np.dot(group.probabilities, self.free[group.members[0]]))
        if group.joint is not None:
            return float(self._joint_free(group).sum())
        assert group.weights is not None  # neither marginal nor joint: a sampled group
        return float(np.dot(group.weights, self._sample_free(group)))

    def probability_free(self) -> float:
        return self.cells_free * math.prod(self.group_free)

    def object_terms(self, index: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(P(x_k), sum over group-mates of P(x) · factors, the other groups' and cells' factor)."""
        g = next(n for n, group in enumerate(self.groups) if index in group.members)
        group = self.groups[g]
        others = self.cells_free * math.prod(f for n, f in enumerate(self.group_free) if n != g)
        if group.probabilities is not None:
            marginal = group.probabilities
            return marginal, marginal * self.free[index], others
        axis = group.members.index(index)
        if group.joint is not None:
            joint = group.joint
            other_axes = tuple(a for a in range(joint.ndim) if a != axis)
            marginal = joint.sum(axis=other_axes)
            free_marginal = self._joint_free(group, keep=axis).sum(axis=other_axes)
            return marginal, free_marginal * self.free[index], others
        count = self.free[index].shape[0]
        assert group.samples is not None  # neither marginal nor joint: a sampled group
        column = group.samples[:, axis]
        marginal = np.bincount(column, weights=group.weights, minlength=count)
        free_marginal = np.bincount(column, weights=group.weights * self._sample_free(group), minlength=count)
        return marginal, free_marginal, others


def _sum_over_footprints(belief, values: np.ndarray) -> np.ndarray:
    """(H,) sum over each hypothesis's footprint of ``values`` (flat, per cell)."""
    result = np.zeros(belief.num_hypotheses)
    if belief.footprint_indices.shape[0] == 0:
        return result
    starts = belief.footprint_offsets[:-1]
    nonempty = starts < belief.footprint_offsets[1:]
    result[nonempty] = np.add.reduceat(values[belief.footprint_indices], starts[nonempty])
    return result


def collision_probability(
    posterior: Posterior, cells: ArrayLike, *, ignore_objects: Sequence[int] = (), stuff_cells: ArrayLike | None = None
) -> float:
    """P(some cell of ``cells`` holds an object or stuff | z, w), exact under the model.

    P(no collision) = prod over fused groups of sum_x P(x | z, w) [no footprint
    of x meets C], times prod over the cells of (1 - p_j), with p_j the grid's
    fusion probability (swept cells at the swept value); see the module
    docstring. Sampled groups use their (weighted) joint samples.

    Args:
        posterior: a :class:`~drake_belief.posterior.Posterior` from ``fuse``.
        cells: a bool mask of ``grid.shape``, or integer flat cell indices (a
            motion's swept cells); duplicates count once. An integer array of
            the grid's shape is refused (:func:`~drake_belief.voxel_grid.cell_indices`).
        ignore_objects: indices of objects that do not count: the probability
            of meeting anything else (their cells then hold them, not stuff:
            each of their states h contributes 1 / prod_{j in J(h) and C} (1 - p_j)).
            Used to ask the risk of a sweep that means to find such an object.
        stuff_cells: if given (mask or flat indices), stuff counts only in
            these cells of ``cells`` (objects still count in all of ``cells``):
            P(an object meets ``cells`` or stuff is in ``cells`` and
            ``stuff_cells``). A planner's reading of the grid (for example only
            cells seen occupied), since hundreds of cells at OctoMap's clamped
            free value (0.12) make contact with stuff all but certain under the
            independent-cell model.

    Returns:
        The probability, in [0, 1]; 0 for an empty set.

    Raises:
        InvalidParameterError: a mask of the wrong shape or dtype, an integer
            array of more than one dimension, ``ignore_objects`` that is not a
            sequence of object indices, or an ignored object index out of range.
        CellOutOfGridError: a flat index outside the grid.
    """
    check_posterior(posterior)
    flat = flat_cells(posterior.grid, cells)
    if isinstance(ignore_objects, (str, bytes)) or not isinstance(ignore_objects, collections.abc.Iterable):
        raise InvalidParameterError(
            f"ignore_objects must be a sequence of object indices (such as [0]), got {ignore_objects!r}"
        )
    ignore = frozenset(check_object_index(len(posterior.objects), i) for i in ignore_objects)
    stuff = None if stuff_cells is None else flat_cells(posterior.grid, stuff_cells, "stuff_cells")
    if flat.size == 0:
        return 0.0
    return min(1.0, max(0.0, 1.0 - _Evaluation(posterior, flat, ignore, stuff).probability_free()))


_KEY_CACHE: collections.OrderedDict = collections.OrderedDict()
_KEY_CACHE_SIZE = 16


def hypothesis_key_classes(
    labels: tuple, key: Callable[[Hashable], Hashable] | None, name: str
) -> tuple[np.ndarray, int]:
    """(class index per hypothesis, number of classes) for ``key`` over ``labels``.

    ``name`` names the object in the error message. Cached per (labels
    tuple, key function) so a planner that asks many cell sets of one
    posterior (here and in :mod:`drake_belief.systems.sweep`) calls ``key``
    once per label. The cache holds the
    labels and the key, so their ids are not reused while cached.
    """
    if key is None:
        return np.arange(len(labels)), len(labels)
    cache_key = (id(labels), id(key))
    hit = _KEY_CACHE.get(cache_key)
    if hit is not None and hit[0] is labels and hit[1] is key:
        _KEY_CACHE.move_to_end(cache_key)
        return hit[2], hit[3]
    classes: dict = {}
    index = np.empty(len(labels), dtype=np.int64)
    for h, label in enumerate(labels):
        try:
            value = key(label)
            index[h] = classes.setdefault(value, len(classes))
        except Exception as error:  # a key that fails on a label is a bad argument
            raise InvalidParameterError(
                f"key failed on label {label!r} of hypothesis {h} of {name}: {type(error).__name__}: {error}"
            ) from error
    index.setflags(write=False)
    _KEY_CACHE[cache_key] = (labels, key, index, len(classes))
    if len(_KEY_CACHE) > _KEY_CACHE_SIZE:
        _KEY_CACHE.popitem(last=False)
    return index, len(classes)


def _entropy_bits(probabilities: np.ndarray) -> float:
    values = probabilities[probabilities > 0]
    return float(-(values * np.log2(values)).sum()) if values.size else 0.0


def expected_information_gain(
    posterior: Posterior,
    cells: ArrayLike,
    object: int = 0,
    key: Callable[[Hashable], Hashable] | None = None,
    *,
    stuff_cells: ArrayLike | None = None,
) -> float:
    """Expected decrease, in bits, of the entropy of one object's posterior after sweeping ``cells``.

    The sweep reports one bit, contact (some cell of ``cells`` occupied) or no
    contact. The gain is the mutual information between that bit and object
    ``object``'s hypothesis, or ``key(label)`` of it when ``key`` is given (for
    example ``key=lambda label: label[0]`` for its type)::

        P(x_k, no contact) = sum over group-mates of P(x | z, w) [no footprint meets C] · R
        P(x_k, contact)    = P(x_k | z, w) - P(x_k, no contact)
        gain = H(Y) - P(no contact) H(Y | no contact) - P(contact) H(Y | contact)

    with R the product of the other groups' no-contact sums and of
    prod_{j in C} (1 - p_j), and Y = x_k or key(x_k). Both outcomes come from
    the same joint as :func:`collision_probability`, so a group-mate pushed
    around by the outcome is accounted for.

    Args:
        posterior: a :class:`~drake_belief.posterior.Posterior`.
        cells: a bool mask of ``grid.shape`` or integer flat cell indices.
        object: index of the object (into the list given to ``fuse``).
        key: None (over hypotheses) or a function of a hypothesis label
            returning a hashable value; it is called once per label (and
            cached for the same labels and function). For a dense object the
            hypotheses are its poses with prior above 0 and ``key`` is called
            on its orientation bins' labels.
        stuff_cells: as for :func:`collision_probability`: stuff makes contact
            only in these cells of ``cells``.

    Returns:
        The gain in bits, >= 0; 0 for an empty set.

    Raises:
        InvalidParameterError: a bad mask, an object index out of range, or a
            ``key`` that raises on some label (the label is named).
        CellOutOfGridError: a flat index outside the grid.
    """
    check_posterior(posterior)
    flat = flat_cells(posterior.grid, cells)
    stuff = None if stuff_cells is None else flat_cells(posterior.grid, stuff_cells, "stuff_cells")
    index = check_object_index(len(posterior.objects), object)
    object_posterior = posterior.objects[index]
    if isinstance(object_posterior, DenseObjectPosterior):
        # A dense object's hypotheses are its poses (k, a); ``key`` sees the bin's label, None every pose.
        support = object_posterior.belief.support()
        if key is None:
            classes, count = np.arange(support.shape[0]), support.shape[0]
        else:
            bin_classes, count = hypothesis_key_classes(object_posterior.labels, key, f"object {index}")
            classes = bin_classes[support // int(np.prod(object_posterior.belief.grid_shape))]
    else:
        classes, count = hypothesis_key_classes(object_posterior.labels, key, f"object {index}")
    if flat.size == 0:
        return 0.0
    marginal, free_marginal, others = _Evaluation(posterior, flat, stuff_flat=stuff).object_terms(index)
    joint_free = np.bincount(classes, weights=free_marginal * others, minlength=count)
    prior = np.bincount(classes, weights=marginal, minlength=count)
    joint_contact = np.maximum(prior - joint_free, 0.0)
    p_free = float(joint_free.sum())
    p_contact = float(joint_contact.sum())
    # I(Y; O) = H(Y) + H(O) - H(Y, O), each from the joint table of (class, outcome).
    gain = (
        _entropy_bits(prior)
        + _entropy_bits(np.array([p_free, p_contact]))
        - _entropy_bits(np.concatenate([joint_free, joint_contact]))
    )
    return max(0.0, gain)


# -- boxes for planners ---------------------------------------------------------------------------


@njit
def _greedy_boxes(mask: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """(N, 2, 3) int index boxes [begin, end) covering ``mask`` exactly, disjoint (greedy, C order)."""
    nx, ny, nz = mask.shape
    left = mask.copy()
    boxes = np.empty((max(1, int(mask.sum())), 2, 3), dtype=np.int64)
    count = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not left[i, j, k]:
                    continue
                k2 = k + 1
                while k2 < nz and left[i, j, k2]:
                    k2 += 1
                j2 = j + 1
                while j2 < ny:
                    full = True
                    for kk in range(k, k2):
                        if not left[i, j2, kk]:
                            full = False
                            break
                    if not full:
                        break
                    j2 += 1
                i2 = i + 1
                while i2 < nx:
                    full = True
                    for jj in range(j, j2):
                        for kk in range(k, k2):
                            if not left[i2, jj, kk]:
                                full = False
                                break
                        if not full:
                            break
                    if not full:
                        break
                    i2 += 1
                for ii in range(i, i2):
                    for jj in range(j, j2):
                        for kk in range(k, k2):
                            left[ii, jj, kk] = False
                boxes[count, 0, 0], boxes[count, 0, 1], boxes[count, 0, 2] = i, j, k
                boxes[count, 1, 0], boxes[count, 1, 1], boxes[count, 1, 2] = i2, j2, k2
                count += 1
    return boxes[:count]


def cells_to_index_boxes(grid: VoxelGrid, mask: ArrayLike) -> np.ndarray:
    """(N, 2, 3) int64 cell-index boxes ``[begin, end)`` that :func:`cells_to_boxes` returns in metres."""
    array = cell_mask(grid, mask, "mask")
    if not array.any():
        return np.zeros((0, 2, 3), dtype=np.int64)
    return _greedy_boxes(array)


def cells_to_boxes(grid: VoxelGrid, mask: ArrayLike) -> np.ndarray:
    """Merge a cell mask into few axis-aligned boxes: disjoint, their union exactly the masked cells.

    Greedy maximal boxes: cells are visited in C order (x, then y, then z
    fastest); each cell not yet covered starts a box that grows as far as it
    can along z, then y, then x over uncovered masked cells. Linear in the
    number of cells (compiled).

    On the arm-sweep example's table-top posterior after its look (2 cm
    cells, 8,400 in the grid), the cells of fused occupancy >= 0.6 (the engine
    and the camera's hits on its face) are 140 cells in N = 3 boxes; with the
    unobserved cells too (the engine's shadow, a strip out of the camera's
    view) 604 cells in N = 7 boxes: 47 to 86 cells per box
    (``benchmarks/planning_queries.py``). Scattered cells merge less (random
    masks of half the cells: about 2.4 cells per box).

    Args:
        grid: the voxel grid.
        mask: the cells: a bool array of ``grid.shape`` (or flat indices,
            :func:`~drake_belief.voxel_grid.cell_indices`).

    Returns:
        (N, 2, 3) float array: ``boxes[n, 0]`` the lower and ``boxes[n, 1]`` the
        upper corner of box n in the world frame.

    Raises:
        InvalidParameterError: a mask of the wrong shape, an integer array of the
            grid's shape, or another dtype (the message names it).
        InvalidTypeError: ``grid`` is not a VoxelGrid.
    """
    index_boxes = cells_to_index_boxes(grid, mask)
    return grid.origin + index_boxes.astype(np.float64) * grid.resolution


__all__ = [
    "cell_probabilities",
    "check_posterior",
    "cells_to_boxes",
    "cells_to_index_boxes",
    "collision_probability",
    "expected_information_gain",
    "flat_cells",
    "footprints_meet",
    "hypothesis_key_classes",
]
