"""The 1-D examples of Wong, Kaelbling and Lozano-Perez, "Not Seeing Is Also Believing" (ICRA 2014).

Rebuilds the worlds of the paper's Figs. 2-5 (a 1-D world of 10 unit cells,
'stuff' prior psi = 0.3), fuses the object filter with the occupancy grid at
query time, draws each figure as the paper does (filter distributions beside
the posteriors) and prints the numbers the paper quotes:

  Fig. 2  object observations only: cells the object must cover become occupied.
  Fig. 3  cell observations only: free cells carve the object's location belief.
  Fig. 5  uncertain length: a free cell that every long object covers rules it out.
  Fig. 4  two objects: non-interpenetration couples them; two free cells pin them down.

Cells and locations are 1-based in the printed text and the figures, as in the
paper; the code and the numbers that run() returns are 0-based.

Example:
    python examples/paper_1d.py --out demo_output          # fig2.png ... overview.png
    python examples/paper_1d.py --out demo_output --docs   # also docs/paper_1d.png
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure  # no pyplot: nothing global, and the Agg canvas renders headless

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
DOCS_FIGURE = Path(__file__).resolve().parents[1] / "docs" / "paper_1d.png"

# Colours of the paper's bars: red for L = 3, black for L = 5, yellow for the second object.
LENGTH_COLORS = {3: "tab:red", 5: "black"}
OBJECT_2_COLOR = "gold"
CELL_COLOR = "tab:blue"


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


# -- drawing ------------------------------------------------------------------------------

CELL_NUMBERS = np.arange(1, NUM_CELLS + 1)  # the paper's 1-based cell / location numbers


def _style_axis(ax, xlabel: str, ylabel: str, ylim: float | None = 1.0) -> None:
    ax.set_xticks(CELL_NUMBERS)
    ax.set_xlim(0.4, NUM_CELLS + 0.6)
    if ylim is not None:
        ax.set_ylim(0.0, ylim)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)


def _draw_locations(ax, by_length: Mapping[int, Sequence[float]], title: str, ylim: float = 1.0) -> None:
    """Stacked bars of P(x, L) over 1-based locations, one colour per length (Fig. 5 style)."""
    bottom = np.zeros(NUM_CELLS)
    for length, values in sorted(by_length.items()):
        values = np.asarray(values)
        ax.bar(
            CELL_NUMBERS,
            values,
            bottom=bottom,
            color=LENGTH_COLORS.get(length, "tab:red"),
            edgecolor="white",
            linewidth=0.5,
            label=f"L = {length}",
        )
        bottom = bottom + values
    if len(by_length) > 1:
        ax.legend(loc="upper right", fontsize="small")
    ax.set_title(title, fontsize="medium")
    _style_axis(ax, "object location x (left-most cell)", "probability", ylim)


def _draw_cells(ax, values: Sequence[float], title: str) -> None:
    """Bars of P(m_j occupied) over 1-based cells, with the prior psi dashed."""
    ax.bar(CELL_NUMBERS, values, color=CELL_COLOR, edgecolor="white", linewidth=0.5)
    ax.axhline(PSI, color="grey", linestyle="--", linewidth=1.0, label=f"prior ψ = {PSI}")
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(title, fontsize="medium")
    _style_axis(ax, "cell j", "P(cell occupied)")


def _single_object_figure(
    title: str, filter_locations, posterior_locations, filter_cells, posterior_cells, location_ylim: float = 1.0
) -> Figure:
    """The layout of Figs. 2, 3 and 5: (a) filters on the left, (b) posteriors on the right."""
    figure = Figure(figsize=(10, 6.5), layout="constrained")
    axes = figure.subplots(2, 2)
    _draw_locations(axes[0, 0], filter_locations, "(a) object filter  P(x | z)", location_ylim)
    _draw_locations(axes[0, 1], posterior_locations, "(b) object posterior  P(x | z, w)", location_ylim)
    _draw_cells(axes[1, 0], filter_cells, "(a) metric filter  P(m_j | w_j)")
    _draw_cells(axes[1, 1], posterior_cells, "(b) cell posterior  P(m_j | z, w)")
    figure.suptitle(title)
    return figure


def _draw_two_objects(ax, panel: Mapping, title: str) -> None:
    """obj 1 as stacked red / black bars (L = 3 / 5), obj 2 as yellow bars beside them (Fig. 4 style)."""
    width = 0.4
    bottom = np.zeros(NUM_CELLS)
    for length, values in sorted(panel["object_1_location_by_length"].items()):
        values = np.asarray(values)
        ax.bar(
            CELL_NUMBERS - width / 2,
            values,
            width=width,
            bottom=bottom,
            color=LENGTH_COLORS[length],
            label=f"obj 1, L = {length}",
        )
        bottom = bottom + values
    ax.bar(
        CELL_NUMBERS + width / 2,
        panel["object_2_location"],
        width=width,
        color=OBJECT_2_COLOR,
        edgecolor="darkgoldenrod",
        linewidth=0.5,
        label="obj 2, L = 3",
    )
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(title, fontsize="medium")
    _style_axis(ax, "object location x (left-most cell)", "probability", 1.0)


def _draw_joint(ax, joint: Sequence[Sequence[float]], title: str) -> None:
    """Heat map of P(x1, x2 | z, w); white where the probability is exactly zero."""
    values = np.ma.masked_equal(np.asarray(joint), 0.0)
    cmap = colormaps["viridis"].with_extremes(bad="white")
    image = ax.imshow(values, cmap=cmap, origin="upper", vmin=0.0, extent=(0.5, NUM_CELLS + 0.5, NUM_CELLS + 0.5, 0.5))
    ax.plot([0.5, NUM_CELLS + 0.5], [0.5, NUM_CELLS + 0.5], color="grey", linewidth=0.8, linestyle=":")
    ax.set_xticks(CELL_NUMBERS)
    ax.set_yticks(CELL_NUMBERS)
    ax.set_xlabel("obj 2 location x2")
    ax.set_ylabel("obj 1 location x1")
    ax.set_title(title, fontsize="medium")
    ax.figure.colorbar(image, ax=ax, shrink=0.85, label="probability")


def draw_fig2(numbers: Mapping) -> Figure:
    return _single_object_figure(
        "Fig. 2: object observed (x uniform on 5-7, L = 3), no cell observed",
        {3: numbers["filter_location"]},
        {3: numbers["posterior_location"]},
        numbers["filter_occupancy"],
        numbers["cell_occupancy"],
        location_ylim=0.5,
    )


def draw_fig3(numbers: Mapping) -> Figure:
    return _single_object_figure(
        "Fig. 3: cells 5-7 seen free, cell 4 seen occupied once, object never observed (L = 3)",
        {3: numbers["filter_location"]},
        {3: numbers["posterior_location"]},
        numbers["filter_occupancy"],
        numbers["cell_occupancy"],
        location_ylim=0.5,
    )


def draw_fig5(numbers: Mapping) -> Figure:
    return _single_object_figure(
        "Fig. 5: length L = 3 or 5; cell 7 likely free (0.01), cell 8 likely occupied (0.99)",
        numbers["filter_location_by_length"],
        numbers["posterior_location_by_length"],
        numbers["filter_occupancy"],
        numbers["cell_occupancy"],
        location_ylim=0.5,
    )


def draw_fig4(numbers: Mapping) -> Figure:
    figure = Figure(figsize=(11, 8.5), layout="constrained")
    axes = figure.subplots(2, 2)
    _draw_two_objects(axes[0, 0], numbers["a"], "(a) filter: obj 1, obj 2 marginals")
    _draw_joint(axes[0, 1], numbers["c"]["joint"], "(b) posterior (obj 1, obj 2) joint")
    _draw_two_objects(axes[1, 0], numbers["c"], "(c) posterior obj 1, obj 2 marginals")
    _draw_two_objects(axes[1, 1], numbers["d"], "(d) marginals with cells 2 and 10 seen free")
    figure.suptitle("Fig. 4: two objects; non-interpenetration enforced at query time")
    return figure


def _grouped(ax, before: Sequence[float], after: Sequence[float], labels: tuple[str, str], color: str) -> None:
    width = 0.4
    ax.bar(CELL_NUMBERS - width / 2, before, width=width, color="lightgrey", edgecolor="grey", label=labels[0])
    ax.bar(CELL_NUMBERS + width / 2, after, width=width, color=color, label=labels[1])
    ax.legend(loc="upper right", fontsize="small")


def draw_overview(numbers: Mapping) -> Figure:
    """A 2x2 summary of the four examples (filter beside posterior), for the README."""
    figure = Figure(figsize=(12, 8.5), layout="constrained")
    axes = figure.subplots(2, 2)

    ax = axes[0, 0]
    fig2 = numbers["fig2"]
    _grouped(ax, fig2["filter_occupancy"], fig2["cell_occupancy"], ("metric filter", "posterior"), CELL_COLOR)
    ax.set_title("Fig. 2: an object seen at 5-7 (L = 3) makes cells occupied", fontsize="medium")
    _style_axis(ax, "cell j", "P(cell occupied)")

    ax = axes[0, 1]
    fig3 = numbers["fig3"]
    _grouped(ax, fig3["filter_occupancy"], fig3["cell_occupancy"], ("metric filter", "posterior"), CELL_COLOR)
    ax.set_title("Fig. 3: cells 5-7 seen free, 4 occupied once; an unseen object fills 2-3", fontsize="medium")
    _style_axis(ax, "cell j", "P(cell occupied)")

    ax = axes[1, 0]
    fig5 = numbers["fig5"]
    width = 0.4
    for offset, key, alpha, name in (
        (-width / 2, "filter_location_by_length", 0.35, "filter"),
        (width / 2, "posterior_location_by_length", 1.0, "posterior"),
    ):
        bottom = np.zeros(NUM_CELLS)
        for length, values in sorted(fig5[key].items()):
            ax.bar(
                CELL_NUMBERS + offset,
                values,
                width=width,
                bottom=bottom,
                color=LENGTH_COLORS[length],
                alpha=alpha,
                label=f"{name}, L = {length}",
            )
            bottom = bottom + np.asarray(values)
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(
        f"Fig. 5: cell 7 seen free, P(L = 5): {fig5['filter_length'][5]:.2f} → {fig5['posterior_length'][5]:.2f}",
        fontsize="medium",
    )
    _style_axis(ax, "object location x (left-most cell)", "probability", 0.6)

    _draw_joint(axes[1, 1], numbers["fig4"]["c"]["joint"], "Fig. 4(b): two objects may not overlap: P(x1, x2 | z, w)")
    figure.suptitle("Not Seeing Is Also Believing: the paper's 1-D examples, fused by drake-belief")
    return figure


# -- report -------------------------------------------------------------------------------


def _cells_text(values: Sequence[float]) -> str:
    return "  ".join(f"{j + 1}:{v:.4f}" for j, v in enumerate(values))


def _locations_text(values: Sequence[float], count: int) -> str:
    return "  ".join(f"{x + 1}:{v:.3f}" for x, v in enumerate(values[:count]))


def report(numbers: Mapping) -> str:
    """The key numbers as text, 1-based like the paper."""
    fig2, fig3, fig5, fig4 = numbers["fig2"], numbers["fig3"], numbers["fig5"], numbers["fig4"]
    occ2, occ3 = fig2["cell_occupancy"], fig3["cell_occupancy"]
    lines = [
        f"Fig. 2 (C = {NUM_CELLS}, psi = {PSI}, L = 3, x uniform on 5-7, no cell observed)",
        f"  posterior occupancy  {_cells_text(occ2)}",
        f"  cell 7 -> {occ2[6]:.4f}; cells 6, 8 -> {occ2[5]:.4f}, {occ2[7]:.4f}; "
        f"cells 5, 9 -> {occ2[4]:.4f}, {occ2[8]:.4f}; others -> {occ2[0]:.4f} (paper: 1 / 0.7667 / 0.5333 / 0.3)",
        f"Fig. 3 (L = 3, x uniform on 1-8; cells 5-7 seen free {FIG3_FREE_MISSES}x -> "
        f"{fig3['filter_occupancy'][4]:.4f}, cell 4 seen occupied {FIG3_OCCUPIED_HITS}x -> "
        f"{fig3['filter_occupancy'][3]:.4f})",
        f"  P(x | z, w)          {_locations_text(fig3['posterior_location'], NUM_CELLS - 2)}",
        f"  most likely x = {fig3['most_likely_start'] + 1}; P(x in 3-7) = {sum(fig3['posterior_location'][2:7]):.4f}",
        f"  posterior occupancy  {_cells_text(occ3)}",
        f"  unobserved cells 2, 3 -> {occ3[1]:.4f}, {occ3[2]:.4f} > observed-occupied cell 4 -> {occ3[3]:.4f}",
        "Fig. 5 (L = 3 or 5; cell 7 -> 0.01, cell 8 -> 0.99)",
        f"  P(L = 5): filter {fig5['filter_length'][5]:.2f} -> posterior {fig5['posterior_length'][5]:.2f}"
        " (paper: 0.50 -> 0.10)",
        f"  L = 5 locations, filter     {_locations_text(fig5['filter_location_by_length'][5], 6)}",
        f"  L = 5 locations, posterior  {_locations_text(fig5['posterior_location_by_length'][5], 6)}",
        f"  P(x | z, w)          {_locations_text(fig5['posterior_location'], 8)}",
    ]
    c, d = fig4["c"], fig4["d"]
    best = c["most_likely_joint"]
    lines += [
        "Fig. 4 (obj 1: L = 3 or 5, obj 2: L = 3; filter = product of marginals)",
        f"  filter mass on overlapping joint states: {fig4['a']['overlapping_mass']:.4f}; "
        f"posterior: {c['overlapping_mass']:.4f}",
        f"  most likely joint (x1, x2) = ({best[0] + 1}, {best[1] + 1}), P = {c['most_likely_joint_probability']:.3f}"
        " (paper: (3, 6), 0.2)",
        f"  obj 1 at 4, 5 with L = 5: P = "
        f"{c['object_1_location_by_length'][5][3]:.4f}, {c['object_1_location_by_length'][5][4]:.4f}",
        "  with cells 2 and 10 seen free (0.02):",
        f"    P(L1 = 3) = {d['object_1_length'][3]:.3f} (paper: 0.98); "
        f"obj 1 at {_locations_text(d['object_1_location'], 6)}",
        "    joint states "
        + ", ".join(f"({a + 1}, {b + 1})" for a, b in d["top_joint_states"])
        + f" hold P = {d['top_joint_mass']:.3f} (paper: the only possibilities)",
    ]
    return "\n".join(lines)


def run(*, out: Path, docs_figure: Path | None = None, verbose: bool = True) -> dict:
    """Rebuild the four examples, write their figures, return the key numbers.

    Args:
        out: folder for fig2.png, fig3.png, fig4.png, fig5.png and overview.png
            (created if missing).
        docs_figure: if given, the overview is also written there (``--docs``
            passes ``docs/paper_1d.png``).
        verbose: print the key numbers.

    Returns:
        ``{"fig2": ..., "fig3": ..., "fig5": ..., "fig4": {"a", "c", "d"},
        "files": [written paths], "report": text}``. Cells and locations in it
        are 0-based.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    numbers: dict = {
        "fig2": fig2_numbers(),
        "fig3": fig3_numbers(),
        "fig5": fig5_numbers(),
        "fig4": fig4_numbers(),
    }
    figures = {
        "fig2.png": draw_fig2(numbers["fig2"]),
        "fig3.png": draw_fig3(numbers["fig3"]),
        "fig4.png": draw_fig4(numbers["fig4"]),
        "fig5.png": draw_fig5(numbers["fig5"]),
        "overview.png": draw_overview(numbers),
    }
    files = []
    for name, figure in figures.items():
        path = out / name
        figure.savefig(path, dpi=110)
        files.append(path)
    if docs_figure is not None:
        docs_figure = Path(docs_figure)
        docs_figure.parent.mkdir(parents=True, exist_ok=True)
        figures["overview.png"].savefig(docs_figure, dpi=90)
        files.append(docs_figure)
    numbers["files"] = files
    numbers["report"] = report(numbers)
    if verbose:
        print(numbers["report"])
        print("wrote " + ", ".join(str(path) for path in files))
    return numbers


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="folder for the PNG figures (created if missing)")
    parser.add_argument("--docs", action="store_true", help=f"also write the overview to {DOCS_FIGURE}")
    parser.add_argument("--quiet", action="store_true", help="do not print the key numbers")
    args = parser.parse_args(argv)
    return run(out=args.out, docs_figure=DOCS_FIGURE if args.docs else None, verbose=not args.quiet)


if __name__ == "__main__":
    main()
