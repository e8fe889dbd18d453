"""Query-time fusion of object beliefs with an occupancy grid (Sec. V-VI of the paper): :func:`fuse`.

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

Cost and where it goes (no dense matrix product anywhere, so the speed does not
depend on BLAS threading):

* the "may touch" graph: one sort of every object's cell list;
* which hypothesis pairs of two touching objects share a cell: bitsets over
  the sorted cell lists (:mod:`drake_belief._touching`);
* a pair's marginals: one compiled pass over that (H_a, H_b) bool matrix
  (:func:`~drake_belief._fusion_kernels.pair_marginals_kernel`); the joint
  array is built only when read;
* a larger group: importance sampling with each object's lone posterior as
  the proposal, so the weight of a joint sample is the non-interpenetration
  indicator; :meth:`~drake_belief.posterior.Posterior.effective_sample_size` reports Kish's ESS;
* cell posteriors: only at the cells some footprint covers
  (:mod:`drake_belief._cells`); elsewhere the posterior is the grid's p_j.

Dense pose beliefs (:class:`~drake_belief.DensePoseBelief`) take part as
described in :func:`fuse`. Contact sets (evidence that some cell of a set is
occupied) multiply each joint state by P(E | x, w) (:mod:`drake_belief.contact_sets`).
The result types (:class:`~drake_belief.posterior.Posterior` and the object and
group posteriors it holds) live in :mod:`drake_belief.posterior`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import cast

import numpy as np

from drake_belief._fusion_kernels import (
    FootprintScorer,
    hypothesis_scores_kernel,
    pair_marginals_kernel,
)
from drake_belief._jit import njit
from drake_belief._log_odds import swept_log_odds
from drake_belief._touching import footprint_overlaps_sparse
from drake_belief._validation import is_real
from drake_belief.belief import ObjectBelief
from drake_belief.contact_sets import ContactState, contact_components, contact_set_indices, merge_groups
from drake_belief.dense import DensePoseBelief
from drake_belief.dense_fusion import DenseObjectPosterior, fuse_dense
from drake_belief.errors import InconsistentEvidenceError, InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid
from drake_belief.posterior import JointGroup, ObjectPosterior, Posterior
from drake_belief.voxel_grid import cell_mask

__all__ = [
    "DEFAULT_MAX_JOINT_HYPOTHESES",
    "DEFAULT_NUM_JOINT_SAMPLES",
    "ON_INCONSISTENT",
    "footprint_overlaps",
    "fuse",
    "hypothesis_log_scores",
]

ON_INCONSISTENT = ("raise", "filter")

DEFAULT_MAX_JOINT_HYPOTHESES = 4_000_000  # 32 MB of float64: two objects of 2000 samples each
DEFAULT_NUM_JOINT_SAMPLES = 20_000


def hypothesis_log_scores(belief: ObjectBelief, occupancy: OccupancyGrid) -> np.ndarray:
    """sum_{j in J(h)} log(p_j / psi) for every hypothesis h (0 for an empty footprint).

    Each cell's log ratio is computed once however many footprints hold it
    (a numba kernel; :func:`drake_belief._log_odds.cell_log_ratios` is the per-entry reference).

    Raises:
        InvalidTypeError: ``belief`` not an ObjectBelief or ``occupancy`` not an OccupancyGrid.
        FootprintOutOfGridError: a footprint index outside the grid.
    """
    if not isinstance(belief, ObjectBelief):
        raise InvalidTypeError(f"belief must be an ObjectBelief, got {type(belief).__name__}")
    if not isinstance(occupancy, OccupancyGrid):
        raise InvalidTypeError(f"occupancy must be an OccupancyGrid, got {type(occupancy).__name__}")
    belief.check_grid(occupancy.grid)
    return hypothesis_scores_kernel(
        belief.footprint_indices,
        belief.footprint_offsets,
        occupancy.log_odds.reshape(-1),
        occupancy.swept.reshape(-1),
        swept_log_odds(occupancy),
        float(np.float64(occupancy.prior_log_odds)),
        occupancy.grid.num_cells,
    )


def _log_normalise(log_weights: np.ndarray) -> tuple[np.ndarray, float]:
    peak = float(np.max(log_weights))
    if peak == -np.inf:
        return np.zeros_like(log_weights), -np.inf
    shifted = np.exp(log_weights - peak)
    total = float(shifted.sum())
    return shifted / total, peak + float(np.log(total))


def _object_cells(belief) -> np.ndarray:
    """Sorted cells that some hypothesis of the belief can cover (a dense belief: its support dilated)."""
    return belief.covered_cells() if isinstance(belief, DensePoseBelief) else belief.cells()


def _groups_of_touching_objects(beliefs: Sequence) -> list[tuple[int, ...]]:
    """Connected components of the graph "object i and k have a cell in common"."""
    count = len(beliefs)
    parent = list(range(count))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if count > 1:
        # (A lone object needs no cell union: ObjectBelief.cells() is a sort of every entry.)
        cells = [_object_cells(belief) for belief in beliefs]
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
    """Bool (H_a, H_b): do hypothesis h_a of one object and h_b of the other share a cell.

    From the sorted cell lists of both objects and bitsets of the hypotheses
    covering each shared cell (:func:`drake_belief._touching.footprint_overlaps_sparse`):
    single-threaded compiled code, no incidence matrices and no BLAS product.

    Raises:
        InvalidTypeError: an argument that is not an ObjectBelief.
    """
    for name, belief in (("belief_a", belief_a), ("belief_b", belief_b)):
        if not isinstance(belief, ObjectBelief):
            raise InvalidTypeError(f"{name} must be an ObjectBelief, got {type(belief).__name__}")
    return footprint_overlaps_sparse(belief_a, belief_b)


def fuse(
    beliefs: Sequence[ObjectBelief | DensePoseBelief],
    occupancy: OccupancyGrid,
    *,
    robot_cells: np.ndarray | None = None,
    contact_sets: Sequence | None = None,
    contact_stuff_prior: float | None = None,
    on_inconsistent: str = "raise",
    max_joint_hypotheses: int = DEFAULT_MAX_JOINT_HYPOTHESES,
    num_joint_samples: int = DEFAULT_NUM_JOINT_SAMPLES,
    rng: np.random.Generator | int | None = None,
) -> Posterior:
    """Fuse object beliefs with an occupancy grid (the paper's combine-on-demand).

    Args:
        beliefs: the objects' filter beliefs: :class:`~drake_belief.ObjectBelief`
            (explicit hypotheses, their footprints index ``occupancy.grid``) or
            :class:`~drake_belief.DensePoseBelief` (every anchor cell of the grid
            for each orientation bin). Names, where given, must be unique.
        occupancy: the metric filter; swept cells count as observed empty.
        robot_cells: optional cell set (a bool mask of ``grid.shape`` or flat
            indices, :func:`~drake_belief.voxel_grid.cell_indices`): the cells the robot
            occupies now, which cannot hold an object (Sec. VI-C); fusion counts
            them as swept.
        contact_sets: optional list of cell sets (each a bool mask or flat
            indices, the rule of ``robot_cells``), each saying that at least
            one of its cells is occupied, by an object or by stuff (a contact
            of unknown location). Conditioned on exactly
            (:mod:`drake_belief.contact_sets`): each joint object state is
            weighed by P(every set holds an occupied cell | x, w); objects whose
            hypotheses reach sets that share cells are fused as one group
            (enumerated exactly, never sampled); the cell posteriors,
            :meth:`Posterior.sample_worlds` and the planning queries condition
            on the sets too. The p_j of the sets' cells are those fusion uses
            (the robot's cells counted as swept).
        contact_stuff_prior: the probability that a cell with no evidence
            (never observed, not swept) holds stuff, for the contact sets'
            cells: a number in (0, 1), or None (default) for the grid's prior
            (the literal model). A cell without evidence has p_j / psi = 1 in
            every object's likelihood whatever its stuff prior, so this
            changes only how well stuff explains a contact set (and the
            cell posteriors, samples and planning queries in the sets' cells);
            docs/design.md, "Contact sets", says why the grid's prior (0.5, an
            uninformed log-odds origin) is no frequency of matter.
        on_inconsistent: ``"raise"`` (default) raises InconsistentEvidenceError
            when the evidence rules out every joint state of some group;
            ``"filter"`` returns the filter-only belief instead, with
            ``Posterior.consistent`` False and the error's text as its ``message``.
        max_joint_hypotheses: a group of touching objects is enumerated exactly
            while the product of its hypothesis counts is at most this.
        num_joint_samples: joint samples drawn for a larger group. Each object's
            sample comes from its own fused posterior (the filter weighted by its
            footprint's cells, Eqn 14 for one object), so only the
            non-interpenetration indicator remains to weigh them by.
        rng: numpy Generator or seed for that sampling (never used otherwise).

    Dense beliefs: alone in their group (no other object's footprints can
    reach the cells their support covers) they are fused exactly by
    :func:`~drake_belief.fuse_dense` (FFT correlation, one worker thread), and
    ``objects[i]`` is a :class:`~drake_belief.DenseObjectPosterior`. In a group
    with other objects, a dense object's hypotheses are its poses with prior
    above 0 (:meth:`~drake_belief.DensePoseBelief.support`): while the product
    of the group's hypothesis counts is at most ``max_joint_hypotheses`` the
    group is enumerated exactly, the dense object as its explicit hypothesis
    list; otherwise joint states are sampled from each object's lone
    posterior (the dense one from ``fuse_dense``) and weighed by
    non-interpenetration, tested sample by sample on the sorted footprints.
    Either way ``objects[i]`` is a ``DenseObjectPosterior`` holding the
    group's marginal (its ``log_evidence`` is the object's alone).

    Returns:
        A :class:`Posterior`.

    Raises:
        InvalidTypeError: ``beliefs`` not a sequence of beliefs (one belief
            alone included), ``occupancy`` not an OccupancyGrid, or ``rng`` not a
            Generator, an integer seed or None; ``contact_sets`` not a list or tuple.
        FootprintOutOfGridError: a footprint index outside the grid.
        InvalidParameterError: two beliefs with the same name (named), a bad
            ``robot_cells`` mask or ``on_inconsistent`` value, a bad or empty
            contact set (named ``contact_sets[k]``), a ``contact_stuff_prior``
            that is not a number in (0, 1).
        ContactSetsTooLargeError: overlapping contact sets past the size
            :mod:`drake_belief.contact_sets` states, or a group coupled by
            contact sets whose joint has more than ``max_joint_hypotheses`` states.
        InconsistentEvidenceError: (with ``on_inconsistent="raise"``) the
            evidence rules out every joint state of some group of objects (the
            error names them), contact sets included (a set whose every cell
            is known free, p_j = 0, and that no hypothesis reaches).
    """
    if isinstance(beliefs, (ObjectBelief, DensePoseBelief)):
        raise InvalidTypeError("beliefs must be a sequence of beliefs; pass one belief as [belief]")
    if isinstance(beliefs, (str, bytes)) or not isinstance(beliefs, Iterable):
        raise InvalidTypeError(f"beliefs must be a sequence of ObjectBelief or DensePoseBelief, got {beliefs!r}")
    if not isinstance(occupancy, OccupancyGrid):
        raise InvalidTypeError(f"occupancy must be an OccupancyGrid, got {type(occupancy).__name__}")
    belief_list = list(beliefs)
    seen: dict[str, int] = {}
    for i, belief in enumerate(belief_list):
        if not isinstance(belief, (ObjectBelief, DensePoseBelief)):
            raise InvalidTypeError(
                f"beliefs[{i}] must be an ObjectBelief or a DensePoseBelief, got {type(belief).__name__}"
            )
        belief.check_grid(occupancy.grid)
        if belief.name is not None:
            if belief.name in seen:
                raise InvalidParameterError(
                    f"two beliefs are named {belief.name!r} (beliefs[{seen[belief.name]}] and beliefs[{i}]); "
                    "object names must be unique"
                )
            seen[belief.name] = i
    if not isinstance(on_inconsistent, str) or on_inconsistent not in ON_INCONSISTENT:
        raise InvalidParameterError(f"on_inconsistent must be one of {ON_INCONSISTENT}, got {on_inconsistent!r}")
    if contact_stuff_prior is not None and not (
        is_real(contact_stuff_prior) and 0.0 < float(contact_stuff_prior) < 1.0
    ):
        raise InvalidParameterError(
            f"contact_stuff_prior must be a number in (0, 1) or None, got {contact_stuff_prior!r}"
        )
    max_joint = _positive_count(max_joint_hypotheses, "max_joint_hypotheses")
    sample_count = _positive_count(num_joint_samples, "num_joint_samples")
    robot_mask = None
    occupancy = occupancy.copy()  # one state for the whole fusion, whatever another thread does to the grid
    if robot_cells is not None:
        robot_mask = cell_mask(occupancy.grid, robot_cells, "robot_cells")
        robot_mask.setflags(write=False)
    flats = None if contact_sets is None else contact_set_indices(occupancy.grid, contact_sets)
    generator = _generator(rng)  # one stream for every sampled group
    stuff_prior = None if contact_stuff_prior is None else float(contact_stuff_prior)
    explicit_entries = sum(b.footprint_indices.shape[0] for b in belief_list if isinstance(b, ObjectBelief))
    shared = len(belief_list) > 1 and explicit_entries >= occupancy.grid.num_cells
    evidence = None  # explicit beliefs alone: the robot's cells folded in where footprints reach them
    if flats or any(isinstance(b, DensePoseBelief) for b in belief_list):
        # Dense fusion and contact sets read the whole grid: the robot's cells marked swept on a copy.
        evidence = occupancy.copy()
        if robot_mask is not None and robot_mask.any():
            evidence.mark_swept(robot_mask)
    components = contact_components(flats, evidence, stuff_prior) if flats else None

    # Each cell's ratio computed once, where a footprint first reaches it, the robot's cells counted as swept
    # there (or already marked on the evidence grid); one scorer for every object when they hold many entries
    # per cell. The per-cell formula and summation order of hypothesis_log_scores, so the same numbers.
    grid_scored, robot_flat = (occupancy, robot_mask) if evidence is None else (evidence, None)
    robot_flat = None if robot_flat is None else robot_flat.reshape(-1)
    shared_scorer = FootprintScorer.of_grid(grid_scored, robot_flat) if shared else None
    scores = [
        None
        if isinstance(b, DensePoseBelief)
        else (shared_scorer or FootprintScorer.of_grid(grid_scored, robot_flat)).sums(
            b.footprint_indices, b.footprint_offsets
        )
        for b in belief_list
    ]
    try:
        objects, groups, contact = _fuse_groups(
            belief_list, scores, evidence, max_joint, sample_count, generator, flats, components
        )
    except InconsistentEvidenceError as error:
        if on_inconsistent == "raise":
            raise
        objects = [
            DenseObjectPosterior(b, np.array(b.prior), cast(OccupancyGrid, evidence).copy(), float("nan"), 1)
            if isinstance(b, DensePoseBelief)
            else ObjectPosterior(b, np.array(b.probabilities), cast(np.ndarray, scores[i]))  # explicit: scored
            for i, b in enumerate(belief_list)
        ]
        groups = [JointGroup((i,)) for i in range(len(belief_list))]
        return Posterior(
            occupancy, objects, groups, evidence=evidence, robot_cells=robot_mask, consistent=False, message=str(error)
        )
    return Posterior(occupancy, objects, groups, evidence=evidence, robot_cells=robot_mask, contact=contact)


def _fuse_groups(belief_list, scores, evidence, max_joint, sample_count, generator, flats=None, components=None):
    """The object posteriors and groups of :func:`fuse` (raises InconsistentEvidenceError)."""
    names = [b.display_name(i) for i, b in enumerate(belief_list)]
    # Each object fused alone (Eqn 14 for one object): the answer for a group of one,
    # and the proposal from which a large group is sampled.
    log_weights: list[np.ndarray | None] = []
    alone: list = []  # explicit: (H,) probabilities; dense: its DenseObjectPosterior
    for i, belief in enumerate(belief_list):
        if isinstance(belief, DensePoseBelief):
            try:
                alone.append(fuse_dense(belief, evidence, workers=1))
            except InconsistentEvidenceError:
                raise InconsistentEvidenceError([i], [names[i]], "every pose covers a cell known to be free") from None
            log_weights.append(None)
            continue
        with np.errstate(divide="ignore"):
            weights = np.log(belief.probabilities) + scores[i]
        probabilities, log_total = _log_normalise(weights)
        if log_total == -np.inf:
            raise InconsistentEvidenceError([i], [names[i]], "every hypothesis covers a cell known to be free")
        log_weights.append(weights)
        alone.append(probabilities)

    marginals: list[np.ndarray | None] = [None] * len(belief_list)
    groups = []
    touching = _groups_of_touching_objects(belief_list)
    reach: list[set[int]] = [set() for _ in belief_list]
    if components:
        for i, belief in enumerate(belief_list):
            cells = _object_cells(belief)
            reach[i] = {c for c, component in enumerate(components) if np.isin(component.cells, cells).any()}
        touching = merge_groups(touching, reach)
    contact = None if not components else ContactState(flats, components, [None] * len(components), {}, {})
    for members in touching:
        group = JointGroup(members)
        groups.append(group)
        reached = sorted(set().union(*(reach[i] for i in members)))
        if reached:
            assert contact is not None and components is not None  # reach is empty without contact sets
            _fuse_contact_group(
                group, members, reached, belief_list, log_weights, evidence, names, marginals, contact, max_joint
            )
            continue
        if len(members) == 1:
            marginals[members[0]] = alone[members[0]]
            continue
        dense = [isinstance(belief_list[i], DensePoseBelief) for i in members]
        sizes = [
            belief_list[i].support().shape[0] if d else belief_list[i].num_hypotheses for i, d in zip(members, dense)
        ]
        enumerable = float(np.prod(np.array(sizes, dtype=np.float64))) <= max_joint
        if any(dense) and not enumerable:
            _sample_group_with_dense(group, members, belief_list, alone, names, marginals, sample_count, generator)
            continue
        # Explicit stand-ins: a dense member as its explicit hypothesis list over its support.
        stand_ins, member_weights, member_alone = {}, {}, {}
        for i, d in zip(members, dense):
            if d:
                stand_in = belief_list[i].to_object_belief(hypotheses=np.arange(sizes[members.index(i)]))
                with np.errstate(divide="ignore"):
                    weights = np.log(stand_in.probabilities) + hypothesis_log_scores(stand_in, evidence)
                stand_ins[i], member_weights[i], member_alone[i] = stand_in, weights, _log_normalise(weights)[0]
            else:
                stand_ins[i], member_weights[i], member_alone[i] = belief_list[i], log_weights[i], alone[i]
        pair_overlaps = {
            (a, b): footprint_overlaps(stand_ins[members[a]], stand_ins[members[b]])
            for a in range(len(members))
            for b in range(a + 1, len(members))
        }
        if (
            enumerable
            and len(members) == 2
            and _fuse_pair(group, members, member_alone, pair_overlaps[0, 1], marginals)
        ):
            pass
        elif enumerable:
            _enumerate_group(group, members, sizes, member_weights, pair_overlaps, names, marginals)
        else:
            _sample_group(
                group, members, [alone[i] for i in members], pair_overlaps, names, marginals, sample_count, generator
            )
    if contact is not None:
        for c, component in enumerate(contact.components):
            if contact.group_of[c] is None and not component.satisfied[component.full] > 0.0:
                numbers = list(component.set_numbers)
                raise InconsistentEvidenceError(
                    [], [], f"contact_sets {numbers}: every cell is known to be free and no object reaches them"
                )
    objects = []
    for i, belief in enumerate(belief_list):
        if isinstance(belief, DensePoseBelief):
            posterior = alone[i]
            if marginals[i] is not posterior:  # a member of a larger group: its marginal there
                probabilities = np.zeros(belief.num_hypotheses)
                probabilities[belief.support()] = marginals[i]
                posterior = DenseObjectPosterior(
                    belief, probabilities.reshape(belief.prior.shape), evidence.copy(), posterior.log_evidence, 1
                )
            objects.append(posterior)
        else:
            marginal, log_scores = marginals[i], scores[i]
            assert marginal is not None and log_scores is not None  # every object is fused; explicit ones scored
            objects.append(ObjectPosterior(belief, marginal, log_scores))
    return objects, groups, contact


def _fuse_contact_group(
    group, members, reached, belief_list, log_weights, evidence, names, marginals, contact, max_joint
):
    """Enumerate a group that reaches contact sets: joint weights times P(E | x) (:mod:`.contact_sets`)."""
    stand_ins, member_weights = {}, {}
    for i in members:
        belief = belief_list[i]
        if isinstance(belief, DensePoseBelief):
            belief = belief.to_object_belief(hypotheses=np.arange(belief.support().shape[0]))
            with np.errstate(divide="ignore"):
                member_weights[i] = np.log(belief.probabilities) + hypothesis_log_scores(belief, evidence)
        else:
            member_weights[i] = log_weights[i]
        stand_ins[i] = belief
    sizes = contact.add_group(members, reached, stand_ins, max_joint, names)
    pair_overlaps = {
        (a, b): footprint_overlaps(stand_ins[members[a]], stand_ins[members[b]])
        for a in range(len(members))
        for b in range(a + 1, len(members))
    }
    extra = contact.log_likelihood(members, tuple(sizes), reached)
    _enumerate_group(group, members, sizes, member_weights, pair_overlaps, names, marginals, extra)
    if len(members) == 1:
        group.joint = None  # a group of one holds its marginal only


@njit
def _footprints_share_a_cell(indices_a, offsets_a, rows_a, indices_b, offsets_b, rows_b):  # pragma: no cover
    """For each sample n: do footprint rows_a[n] of A and rows_b[n] of B share a cell (sorted merge)."""
    count = rows_a.shape[0]
    result = np.zeros(count, dtype=np.bool_)
    for n in range(count):
        e, e_end = offsets_a[rows_a[n]], offsets_a[rows_a[n] + 1]
        f, f_end = offsets_b[rows_b[n]], offsets_b[rows_b[n] + 1]
        while e < e_end and f < f_end:
            if indices_a[e] == indices_b[f]:
                result[n] = True
                break
            if indices_a[e] < indices_b[f]:
                e += 1
            else:
                f += 1
    return result


def _draw(rng, probabilities: np.ndarray, count: int) -> np.ndarray:
    """``count`` indices drawn from ``probabilities`` (inverse CDF of one uniform each)."""
    cumulative = np.cumsum(probabilities)
    return np.minimum(
        np.searchsorted(cumulative, rng.random(count) * cumulative[-1], side="right"), probabilities.shape[0] - 1
    )


def _sample_group_with_dense(group, members, belief_list, alone, names, marginals, count, rng):
    """Sample a group with a dense member: proposals from each lone posterior, pairs tested per sample.

    A dense member's samples index its support; only the poses drawn become
    explicit footprints (:meth:`DensePoseBelief.to_object_belief` of those), so
    nothing is built per pose of the whole grid.
    """
    proposals = [
        alone[i].support_probabilities() if isinstance(belief_list[i], DensePoseBelief) else alone[i] for i in members
    ]
    samples = np.stack([_draw(rng, p, count) for p in proposals], axis=1)
    footprints = []  # per member: (belief whose footprints are tested, row of each sample)
    for a, i in enumerate(members):
        if isinstance(belief_list[i], DensePoseBelief):
            drawn, rows = np.unique(samples[:, a], return_inverse=True)
            footprints.append((belief_list[i].to_object_belief(hypotheses=drawn), rows.astype(np.int64)))
        else:
            footprints.append((belief_list[i], samples[:, a].astype(np.int64)))
    valid = np.ones(count, dtype=bool)
    for a in range(len(members)):
        for b in range(a + 1, len(members)):
            (belief_a, rows_a), (belief_b, rows_b) = footprints[a], footprints[b]
            valid &= ~_footprints_share_a_cell(
                belief_a.footprint_indices,
                belief_a.footprint_offsets,
                rows_a,
                belief_b.footprint_indices,
                belief_b.footprint_offsets,
                rows_b,
            )
    _keep_samples(group, members, samples, valid, [p.shape[0] for p in proposals], names, marginals, count)


def _generator(rng: object) -> np.random.Generator:
    """``np.random.default_rng(rng)`` of a Generator, BitGenerator, SeedSequence, non-negative int seed or None."""
    if isinstance(rng, np.random.Generator):
        return rng
    if not (
        rng is None
        or isinstance(rng, (np.random.BitGenerator, np.random.SeedSequence))
        or (isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)))
    ):
        raise InvalidTypeError(f"rng must be a numpy Generator, an integer seed or None, got {rng!r}")
    if isinstance(rng, (int, np.integer)) and rng < 0:
        raise InvalidParameterError(f"rng seed must be non-negative, got {rng!r}")
    return np.random.default_rng(rng)


def _positive_count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidParameterError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _fuse_pair(group, members, alone, overlaps, marginals) -> bool:
    """Exact fusion of two touching objects from their lone posteriors (False: fall back to log space).

    P(h_a, h_b | z, w) ∝ P_a(h_a) P_b(h_b) [J(h_a) ∩ J(h_b) empty], with P_a, P_b
    each object fused alone (Eqn 14: the cell factors of the two footprints
    multiply once the footprints are disjoint). The marginals come from one
    pass over the overlap matrix; the joint is built only if read.
    """
    p_a, p_b = alone[members[0]], alone[members[1]]
    m_a, m_b, total = pair_marginals_kernel(overlaps, p_a, p_b)
    if not total > 1e-200:  # (almost) every state ruled out: the log-space path decides, without underflow
        return False
    marginals[members[0]] = m_a / total
    marginals[members[1]] = m_b / total
    group.set_pair_joint(p_a, p_b, overlaps, total)
    return True


def _enumerate_group(group, members, sizes, log_weights, pair_overlaps, names, marginals, extra_log=None):
    dims = len(members)
    joint_log = np.zeros(sizes, dtype=np.float64) if extra_log is None else np.array(extra_log, dtype=np.float64)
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
            list(members),
            [names[i] for i in members],
            "every joint state either overlaps two objects or covers a cell known to be free"
            + ("" if extra_log is None else ", or leaves a contact set that it does not meet with no possible stuff"),
        )
    joint = joint.reshape(sizes)
    group.joint = joint
    for a, i in enumerate(members):
        marginals[i] = joint.sum(axis=tuple(ax for ax in range(dims) if ax != a))


def _sample_group(group, members, proposals, pair_overlaps, names, marginals, count, rng):
    samples = np.stack([_draw(rng, p, count) for p in proposals], axis=1)
    valid = np.ones(count, dtype=bool)
    for (a, b), overlaps in pair_overlaps.items():
        valid &= ~overlaps[samples[:, a], samples[:, b]]
    _keep_samples(group, members, samples, valid, [p.shape[0] for p in proposals], names, marginals, count)


def _keep_samples(group, members, samples, valid, sizes, names, marginals, count):
    if not valid.any():
        raise InconsistentEvidenceError(
            list(members),
            [names[i] for i in members],
            f"none of {count} sampled joint states is free of overlapping objects",
        )
    # Importance weights: target / proposal ∝ [no two footprints share a cell], so the accepted
    # samples weigh the same and the rejected ones nothing (kept out of ``samples``).
    group.samples = samples[valid]
    accepted = group.samples.shape[0]
    group.sample_weights = np.full(accepted, 1.0 / accepted)
    group.num_proposed = count
    for a, i in enumerate(members):
        marginals[i] = np.bincount(group.samples[:, a], weights=group.sample_weights, minlength=sizes[a])
