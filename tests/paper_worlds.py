"""The 1-D worlds of Wong, Kaelbling and Lozano-Perez, "Not Seeing Is Also Believing" (ICRA 2014), Figs. 2-5.

A 1-D world of 10 unit cells, 'stuff' prior psi = 0.3, built with the core API:
the tests' copy of the worlds that ``examples/paper_1d.py`` draws
(``tests/test_examples_paper_1d.py`` checks that the script's numbers are these
worlds' numbers, so the two cannot drift apart). Hypothesis labels are
``(length, start)`` with 0-based starts; the paper's numbers are 1-based.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from drake_belief import (
    ObjectBelief,
    OccupancyGrid,
    Posterior,
    SensorModel,
    VoxelGrid,
    fuse,
    logit,
    probability_from_log_odds,
    segment_footprint,
)

NUM_CELLS = 10  # "the world contains C = 10 cells" (Sec. IV-D); Figs. 4 and 5 show the same world
PSI = 0.3  # the 'stuff' prior of Sec. IV-D, kept for Secs. VI-A and VI-B, which do not restate it


# -- the worlds ------------------------------------------------------------------------


@dataclass(frozen=True)
class PaperWorld:
    """One of the paper's 1-D worlds: the object filters' beliefs and the metric filter.

    Hypothesis labels are ``(length, start)`` with a 0-based start cell.
    """

    beliefs: tuple[ObjectBelief, ...]
    occupancy: OccupancyGrid

    @property
    def grid(self) -> VoxelGrid:
        return self.occupancy.grid

    def posterior(self) -> Posterior:
        """Fuse the filters (Eqns 6, 10 and 14)."""
        return fuse(self.beliefs, self.occupancy)


def paper_grid() -> VoxelGrid:
    """The 1-D world of the paper: ``NUM_CELLS`` unit cells, shape (C, 1, 1)."""
    return VoxelGrid(shape=(NUM_CELLS, 1, 1), resolution=1.0, origin=(0.0, 0.0, 0.0))


def segment_belief(
    grid: VoxelGrid, weights: Mapping[int, Mapping[int, float]], name: str | None = None
) -> ObjectBelief:
    """An object of uncertain length and location, as the paper's 1-D object filter.

    Args:
        grid: the 1-D world.
        weights: ``{length: {start: P(x = start, L = length | z)}}`` with 0-based
            starts. Every location of the domain x in [0, C - L] gets a
            hypothesis (probability 0 where not given), so plots show the domain.
        name: the object's name.
    """
    footprints, probabilities, labels = [], [], []
    for length, by_start in weights.items():
        unknown = set(by_start) - set(range(grid.shape[0] - length + 1))
        if unknown:
            raise ValueError(f"starts {sorted(unknown)} put an object of length {length} outside the world")
        for start in range(grid.shape[0] - length + 1):
            footprints.append(segment_footprint(grid, start, length))
            probabilities.append(by_start.get(start, 0.0))
            labels.append((length, start))
    return ObjectBelief(footprints=footprints, probabilities=probabilities, labels=labels, name=name)


def occupancy_grid(grid: VoxelGrid, probabilities: Mapping[int, float] | None = None) -> OccupancyGrid:
    """An occupancy grid at prior psi, with P(m_j occupied | w_j) set for the given 0-based cells."""
    occupancy = OccupancyGrid(grid, prior=PSI)
    values = np.full(grid.num_cells, PSI)
    for cell, probability in (probabilities or {}).items():
        values[cell] = probability
    occupancy.set_probabilities(values.reshape(grid.shape))
    return occupancy


def probability_after_observations(hits: int = 0, misses: int = 0, sensor: SensorModel | None = None) -> float:
    """P(m_j occupied | w_j) of a cell at prior psi after ``hits`` and ``misses`` readings.

    The standard log-odds update with OctoMap's inverse sensor model (hit 0.7,
    miss 0.4), without clamping: the paper's 1-D cells are not an OctoMap.
    """
    sensor = sensor or SensorModel()
    log_odds = logit(PSI) + hits * logit(sensor.prob_hit) + misses * logit(sensor.prob_miss)
    return float(probability_from_log_odds(log_odds))


def fig2_world() -> PaperWorld:
    """Fig. 2: object observations only.

    L = 3, the filter puts the object uniformly at locations 5-7 (1-based), no
    cell has been observed. All of this is the paper's text (Sec. IV-D).
    """
    grid = paper_grid()
    belief = segment_belief(grid, {3: {4: 1 / 3, 5: 1 / 3, 6: 1 / 3}}, name="object")
    return PaperWorld((belief,), occupancy_grid(grid))


# Fig. 3: "Cells 5-7 have many observations indicating that they are free, and
# cell 4 had only one observation indicating that it is occupied." The paper
# gives no counts; we take 10 misses ("many") and 1 hit of OctoMap's sensor
# model, which give P = 0.0074 for cells 5-7 and exactly 0.5 for cell 4.
FIG3_FREE_MISSES = 10
FIG3_OCCUPIED_HITS = 1


def fig3_world() -> PaperWorld:
    """Fig. 3: cell observations only.

    L = 3, no object observation, so the filter is uniform over the feasible
    locations 1-8 (1-based). Cells 5-7 seen free many times, cell 4 seen
    occupied once (see ``FIG3_FREE_MISSES`` and ``FIG3_OCCUPIED_HITS``).
    """
    grid = paper_grid()
    length = 3
    starts = range(NUM_CELLS - length + 1)
    belief = segment_belief(grid, {length: {s: 1.0 / len(starts) for s in starts}}, name="object")
    free = probability_after_observations(misses=FIG3_FREE_MISSES)
    occupied = probability_after_observations(hits=FIG3_OCCUPIED_HITS)
    return PaperWorld((belief,), occupancy_grid(grid, {3: occupied, 4: free, 5: free, 6: free}))


# Fig. 5 (Sec. VI-A): the filter has two lengths, L = 3 and 5, each with marginal
# probability 0.50; cell 7 has P(occupied) = 0.01 and cell 8 has 0.99 (the
# paper's numbers). The paper draws but does not tabulate the location
# distribution; we chose these (1-based locations) so that what the text says
# holds: every L = 5 location (3-6) covers cell 7, location 3 is the most likely
# L = 5 location in the filter and the least likely in the posterior, L = 3
# locations 5 and 6 are the ones that cover cell 7, and P(L = 5) falls from 0.50
# to 0.10.
FIG5_FILTER = {
    3: {1: 0.05, 2: 0.08, 3: 0.11, 4: 0.12, 5: 0.09, 6: 0.05},
    5: {3: 0.16, 4: 0.14, 5: 0.12, 6: 0.08},
}
FIG5_CELLS = {7: 0.01, 8: 0.99}  # 1-based cell: P(m_j occupied | w_j)


def _zero_based(weights: Mapping[int, Mapping[int, float]]) -> dict[int, dict[int, float]]:
    return {length: {start - 1: p for start, p in by_start.items()} for length, by_start in weights.items()}


def fig5_world() -> PaperWorld:
    """Fig. 5: one object of uncertain length (3 or 5), cell 7 likely free, cell 8 likely occupied."""
    grid = paper_grid()
    belief = segment_belief(grid, _zero_based(FIG5_FILTER), name="object")
    return PaperWorld((belief,), occupancy_grid(grid, {cell - 1: p for cell, p in FIG5_CELLS.items()}))


# Fig. 4 (Sec. VI-B): obj 1 has length 3 or 5, obj 2 (the paper does not give its
# length) has length 3: with cells 2 and 10 free the text allows exactly
# (x1, x2) in {(3, 6), (3, 7), (4, 7)} for L1 = 3 and nothing for L1 = 5, which
# is what L2 = 3 gives (cells 3-9 hold 3 + 3 cells but not 5 + 3). The filter's
# marginals are drawn, not tabulated; we chose them (1-based locations) so that
# obj 1 lies left of obj 2, obj 1's two right-most locations (4, 5) cannot have
# L = 5 once obj 2 must fit (its right-most location is 8), the most likely
# joint state is (3, 6) with probability about 0.2, and, with cells 2 and 10 at
# P(occupied) = 0.02 ("likely to be empty"; no number given), P(L1 = 3) = 0.98.
FIG4_OBJECT_1 = {
    3: {1: 0.05, 2: 0.10, 3: 0.25, 4: 0.15, 5: 0.10},
    5: {1: 0.05, 2: 0.10, 3: 0.10, 4: 0.05, 5: 0.05},
}
FIG4_OBJECT_2 = {3: {4: 0.10, 5: 0.20, 6: 0.35, 7: 0.20, 8: 0.15}}
FIG4_FREE_CELLS = {2: 0.02, 10: 0.02}  # 1-based cell: P(m_j occupied | w_j), panel (d) only


def fig4_world(*, cells_2_and_10_free: bool = False) -> PaperWorld:
    """Fig. 4: two objects, filtered as a product of marginals.

    Args:
        cells_2_and_10_free: panel (d): cells 2 and 10 (1-based) observed likely
            free; otherwise (panels a-c) no cell has been observed.
    """
    grid = paper_grid()
    object_1 = segment_belief(grid, _zero_based(FIG4_OBJECT_1), name="obj 1")
    object_2 = segment_belief(grid, _zero_based(FIG4_OBJECT_2), name="obj 2")
    cells = {cell - 1: p for cell, p in FIG4_FREE_CELLS.items()} if cells_2_and_10_free else {}
    return PaperWorld((object_1, object_2), occupancy_grid(grid, cells))


# -- reading distributions ----------------------------------------------------------------


def location_distribution(belief: ObjectBelief, probabilities: np.ndarray, length: int | None = None) -> np.ndarray:
    """P(x = start [, L = length]) per 0-based start cell, array of ``NUM_CELLS``.

    Args:
        belief: a belief built by :func:`segment_belief` (labels ``(length, start)``).
        probabilities: one value per hypothesis (the filter's or a posterior's).
        length: only the hypotheses of this length; all lengths by default.
    """
    values = np.zeros(NUM_CELLS)
    for (label_length, start), probability in zip(belief.labels, probabilities):
        if length is None or label_length == length:
            values[start] += probability
    return values


def length_probabilities(belief: ObjectBelief, probabilities: np.ndarray) -> dict[int, float]:
    """P(L = length) for each length of the belief."""
    totals: dict[int, float] = {}
    for (length, _), probability in zip(belief.labels, probabilities):
        totals[length] = totals.get(length, 0.0) + float(probability)
    return totals


def joint_locations(world: PaperWorld, joint: np.ndarray) -> np.ndarray:
    """P(x1 = a, x2 = b) over 0-based starts (lengths summed out), ``NUM_CELLS x NUM_CELLS``."""
    result = np.zeros((NUM_CELLS, NUM_CELLS))
    starts_1 = [start for _, start in world.beliefs[0].labels]
    starts_2 = [start for _, start in world.beliefs[1].labels]
    np.add.at(result, (np.array(starts_1)[:, None], np.array(starts_2)[None, :]), joint)
    return result


def filter_cell_probabilities(world: PaperWorld) -> np.ndarray:
    """P(m_j occupied | w_j) as the metric filter holds it (1-D array)."""
    return world.occupancy.probabilities().reshape(-1)


def _floats(values: np.ndarray | Sequence[float]) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64)]


# -- the four examples: numbers ------------------------------------------------------------


def fig2_numbers() -> dict:
    """Key numbers of Fig. 2 (0-based cells)."""
    world = fig2_world()
    posterior = world.posterior()
    belief = world.beliefs[0]
    return {
        "filter_location": _floats(location_distribution(belief, belief.probabilities)),
        "posterior_location": _floats(location_distribution(belief, posterior.objects[0].probabilities)),
        "filter_occupancy": _floats(filter_cell_probabilities(world)),
        "cell_occupancy": _floats(posterior.occupancy.reshape(-1)),
    }


def fig3_numbers() -> dict:
    """Key numbers of Fig. 3 (0-based cells and locations)."""
    world = fig3_world()
    posterior = world.posterior()
    belief = world.beliefs[0]
    location = location_distribution(belief, posterior.objects[0].probabilities)
    return {
        "filter_location": _floats(location_distribution(belief, belief.probabilities)),
        "posterior_location": _floats(location),
        "filter_occupancy": _floats(filter_cell_probabilities(world)),
        "cell_occupancy": _floats(posterior.occupancy.reshape(-1)),
        "most_likely_start": int(np.argmax(location)),
    }


def fig5_numbers() -> dict:
    """Key numbers of Fig. 5 (0-based cells and locations)."""
    world = fig5_world()
    posterior = world.posterior()
    belief = world.beliefs[0]
    filter_p, posterior_p = belief.probabilities, posterior.objects[0].probabilities
    return {
        "filter_length": length_probabilities(belief, filter_p),
        "posterior_length": length_probabilities(belief, posterior_p),
        "filter_location_by_length": {
            length: _floats(location_distribution(belief, filter_p, length)) for length in FIG5_FILTER
        },
        "posterior_location_by_length": {
            length: _floats(location_distribution(belief, posterior_p, length)) for length in FIG5_FILTER
        },
        "filter_location": _floats(location_distribution(belief, filter_p)),
        "posterior_location": _floats(location_distribution(belief, posterior_p)),
        "filter_occupancy": _floats(filter_cell_probabilities(world)),
        "cell_occupancy": _floats(posterior.occupancy.reshape(-1)),
    }


def _overlapping_mass(world: PaperWorld, joint: np.ndarray) -> float:
    """Posterior mass on joint states whose footprints share a cell (must be 0)."""
    footprints_1, footprints_2 = world.beliefs[0].footprints, world.beliefs[1].footprints
    overlapping = np.array([[np.intersect1d(a, b).size > 0 for b in footprints_2] for a in footprints_1])
    return float(joint[overlapping].sum())


def fig4_numbers() -> dict:
    """Key numbers of Fig. 4 (0-based locations): panels (a)-(c), and (d) with cells 2, 10 free."""
    numbers: dict = {}
    for panel, free in (("c", False), ("d", True)):
        world = fig4_world(cells_2_and_10_free=free)
        posterior = world.posterior()
        object_1, object_2 = world.beliefs
        joint = posterior.joint(0, 1)
        locations = joint_locations(world, joint)
        best = np.unravel_index(int(np.argmax(locations)), locations.shape)
        order = np.argsort(-locations, axis=None)
        numbers[panel] = {
            "joint": [_floats(row) for row in locations],
            "most_likely_joint": (int(best[0]), int(best[1])),
            "most_likely_joint_probability": float(locations[best]),
            "top_joint_states": [tuple(int(v) for v in np.unravel_index(k, locations.shape)) for k in order[:3]],
            "top_joint_mass": float(locations.reshape(-1)[order[:3]].sum()),
            "overlapping_mass": _overlapping_mass(world, joint),
            "object_1_length": length_probabilities(object_1, posterior.objects[0].probabilities),
            "object_1_location_by_length": {
                length: _floats(location_distribution(object_1, posterior.objects[0].probabilities, length))
                for length in FIG4_OBJECT_1
            },
            "object_1_location": _floats(location_distribution(object_1, posterior.objects[0].probabilities)),
            "object_2_location": _floats(location_distribution(object_2, posterior.objects[1].probabilities)),
        }
        if not free:
            filter_joint = np.outer(object_1.probabilities, object_2.probabilities)
            numbers["a"] = {
                "object_1_length": length_probabilities(object_1, object_1.probabilities),
                "object_1_location_by_length": {
                    length: _floats(location_distribution(object_1, object_1.probabilities, length))
                    for length in FIG4_OBJECT_1
                },
                "object_1_location": _floats(location_distribution(object_1, object_1.probabilities)),
                "object_2_location": _floats(location_distribution(object_2, object_2.probabilities)),
                "overlapping_mass": _overlapping_mass(world, filter_joint),
            }
    return numbers


def all_numbers() -> dict:
    """Every figure's numbers, as ``examples/paper_1d.py --json`` writes them (before JSON)."""
    return {"fig2": fig2_numbers(), "fig3": fig3_numbers(), "fig5": fig5_numbers(), "fig4": fig4_numbers()}
