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
paper; the code and the numbers that run() returns (and ``--json`` writes) are
0-based.

Example:
    python examples/paper_1d.py --out demo_output          # fig2.png ... overview.png
    python examples/paper_1d.py --out demo_output --docs   # also docs/paper_1d.png
    python examples/paper_1d.py --out demo_output --json demo_output/numbers.json
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure  # no pyplot: nothing global, and the Agg canvas renders headless

from drake_belief import ObjectBelief, OccupancyGrid, SensorModel, VoxelGrid, fuse, logit, probability_from_log_odds
from drake_belief import segment_footprint as segment

C = 10  # "the world contains C = 10 cells" (Sec. IV-D); Figs. 4 and 5 show the same world
PSI = 0.3  # the 'stuff' prior of Sec. IV-D, kept for Secs. VI-A and VI-B, which do not restate it
DOCS_FIGURE = Path(__file__).resolve().parents[1] / "docs" / "paper_1d.png"
GRID = VoxelGrid(shape=(C, 1, 1), resolution=1.0, origin=(0.0, 0.0, 0.0))
CELLS = np.arange(1, C + 1)  # the paper's 1-based cell / location numbers
COLORS = {3: "tab:red", 5: "black"}  # the paper's bars: red for L = 3, black for L = 5, gold for obj 2

# Fig. 3: "Cells 5-7 have many observations indicating that they are free, and cell 4 had only one
# observation indicating that it is occupied." No counts are given: 10 misses and 1 hit of OctoMap's sensor
# model (hit 0.7, miss 0.4) give P = 0.0074 for cells 5-7 and exactly 0.5 for cell 4.
FIG3_MISSES, FIG3_HITS = 10, 1
# Fig. 5 (Sec. VI-A): L = 3 or 5, each 0.50; cell 7 at 0.01 and cell 8 at 0.99 (the paper's numbers). The
# locations (1-based) are drawn, not tabulated: we chose them so that every L = 5 location covers cell 7,
# location 3 goes from the most to the least likely L = 5 state, and P(L = 5) falls from 0.50 to 0.10.
FIG5_FILTER = {3: {1: 0.05, 2: 0.08, 3: 0.11, 4: 0.12, 5: 0.09, 6: 0.05}, 5: {3: 0.16, 4: 0.14, 5: 0.12, 6: 0.08}}
FIG5_CELLS = {7: 0.01, 8: 0.99}
# Fig. 4 (Sec. VI-B): obj 1 of length 3 or 5, obj 2 of length 3 (then cells 2 and 10 free allow exactly
# (x1, x2) in {(3, 6), (3, 7), (4, 7)}, as the text says). Marginals chosen so that obj 1 lies left of
# obj 2, the most likely joint state is (3, 6) at about 0.2, and with cells 2 and 10 at 0.02 ("likely to be
# empty") P(L1 = 3) = 0.98.
FIG4_OBJECT_1 = {3: {1: 0.05, 2: 0.10, 3: 0.25, 4: 0.15, 5: 0.10}, 5: {1: 0.05, 2: 0.10, 3: 0.10, 4: 0.05, 5: 0.05}}
FIG4_OBJECT_2 = {3: {4: 0.10, 5: 0.20, 6: 0.35, 7: 0.20, 8: 0.15}}
FIG4_FREE_CELLS = {2: 0.02, 10: 0.02}


# -- the worlds: object beliefs over (length, start) and an occupancy grid ------------------------
def segment_belief(weights: Mapping[int, Mapping[int, float]], name: str) -> ObjectBelief:
    """An object of uncertain length and location: ``{length: {1-based start: P}}``; every start a hypothesis."""
    footprints, probabilities, labels = [], [], []
    for length, by_start in weights.items():
        if not set(by_start) <= set(range(1, C - length + 2)):
            raise ValueError(f"starts {sorted(by_start)} put an object of length {length} outside the world")
        for start in range(C - length + 1):  # labels and starts are 0-based from here on
            footprints.append(segment(GRID, start, length))
            probabilities.append(by_start.get(start + 1, 0.0))
            labels.append((length, start))
    return ObjectBelief(footprints=footprints, probabilities=probabilities, labels=labels, name=name)


def occupancy_grid(cells: Mapping[int, float] | None = None) -> OccupancyGrid:
    """The grid at prior psi, with P(m_j occupied | w_j) set for the given 1-based cells."""
    occupancy, values = OccupancyGrid(GRID, prior=PSI), np.full(C, PSI)
    for cell, probability in (cells or {}).items():
        values[cell - 1] = probability
    occupancy.set_probabilities(values.reshape(GRID.shape))
    return occupancy


def after_observations(hits: int = 0, misses: int = 0) -> float:
    """P(occupied) of a cell at prior psi after readings (OctoMap's sensor model, unclamped)."""
    sensor = SensorModel()
    log_odds = logit(PSI) + hits * logit(sensor.prob_hit) + misses * logit(sensor.prob_miss)
    return float(probability_from_log_odds(log_odds))


def worlds() -> dict[str, tuple[list[ObjectBelief], OccupancyGrid]]:
    """The paper's worlds: each a list of object beliefs and the occupancy grid."""
    free, hit = after_observations(misses=FIG3_MISSES), after_observations(hits=FIG3_HITS)
    fig4 = [segment_belief(FIG4_OBJECT_1, "obj 1"), segment_belief(FIG4_OBJECT_2, "obj 2")]
    unseen = segment_belief({3: dict.fromkeys(range(1, 9), 1 / 8)}, "object")  # never observed: uniform on 1-8
    return {
        "fig2": ([segment_belief({3: {5: 1 / 3, 6: 1 / 3, 7: 1 / 3}}, "object")], occupancy_grid()),
        "fig3": ([unseen], occupancy_grid({4: hit, 5: free, 6: free, 7: free})),
        "fig5": ([segment_belief(FIG5_FILTER, "object")], occupancy_grid(FIG5_CELLS)),
        "fig4c": (fig4, occupancy_grid()),
        "fig4d": (fig4, occupancy_grid(FIG4_FREE_CELLS)),
    }


# -- the numbers -----------------------------------------------------------------------------------
def locations(belief: ObjectBelief, probabilities, length: int | None = None) -> list[float]:
    """P(x = start [, L = length]) per 0-based start."""
    values = np.zeros(C)
    for (label_length, start), p in zip(belief.labels, probabilities):
        values[start] += p if length in (None, label_length) else 0.0
    return [float(v) for v in values]


def lengths(belief: ObjectBelief, probabilities) -> dict[int, float]:
    """P(L = length) per length."""
    totals: dict[int, float] = {}
    for (length, _), p in zip(belief.labels, probabilities):
        totals[length] = totals.get(length, 0.0) + float(p)
    return totals


def by_length(belief: ObjectBelief, probabilities) -> dict[int, list[float]]:
    return {length: locations(belief, probabilities, length) for length in sorted({lab[0] for lab in belief.labels})}


def one_object(beliefs: list[ObjectBelief], occupancy: OccupancyGrid) -> dict:
    """Figs. 2, 3, 5: the filter's and the posterior's location, length and cell distributions."""
    (belief,), posterior = beliefs, fuse(beliefs, occupancy)
    before, after = belief.probabilities, posterior.objects[0].probabilities
    return {
        "filter_length": lengths(belief, before),
        "posterior_length": lengths(belief, after),
        "filter_location_by_length": by_length(belief, before),
        "posterior_location_by_length": by_length(belief, after),
        "filter_location": locations(belief, before),
        "posterior_location": locations(belief, after),
        "most_likely_start": int(np.argmax(locations(belief, after))),
        "filter_occupancy": [float(v) for v in occupancy.probabilities().reshape(-1)],
        "cell_occupancy": [float(v) for v in posterior.occupancy.reshape(-1)],
    }


def two_objects(beliefs: list[ObjectBelief], probabilities: Sequence, joint: np.ndarray) -> dict:
    """Fig. 4: marginals of both objects and the joint over (x1, x2) (lengths summed out)."""
    starts = [np.array([start for _, start in belief.labels]) for belief in beliefs]
    table = np.zeros((C, C))
    np.add.at(table, (starts[0][:, None], starts[1][None, :]), joint)
    order = np.argsort(-table, axis=None)
    best = np.unravel_index(int(np.argmax(table)), table.shape)
    footprints_1, footprints_2 = beliefs[0].footprints, beliefs[1].footprints
    overlapping = np.array([[np.intersect1d(a, b).size > 0 for b in footprints_2] for a in footprints_1])
    return {
        "joint": [[float(v) for v in row] for row in table],
        "most_likely_joint": (int(best[0]), int(best[1])),
        "most_likely_joint_probability": float(table[best]),
        "top_joint_states": [tuple(int(v) for v in np.unravel_index(k, table.shape)) for k in order[:3]],
        "top_joint_mass": float(table.reshape(-1)[order[:3]].sum()),
        "overlapping_mass": float(joint[overlapping].sum()),
        "object_1_length": lengths(beliefs[0], probabilities[0]),
        "object_1_location_by_length": by_length(beliefs[0], probabilities[0]),
        "object_1_location": locations(beliefs[0], probabilities[0]),
        "object_2_location": locations(beliefs[1], probabilities[1]),
    }


def numbers() -> dict:
    """Every figure's numbers (0-based); Fig. 4 has panels a (filter), c (posterior), d (cells 2, 10 free)."""
    world = worlds()
    result = {name: one_object(*world[name]) for name in ("fig2", "fig3", "fig5")}
    beliefs = world["fig4c"][0]
    filters = [belief.probabilities for belief in beliefs]
    fig4 = {"a": two_objects(beliefs, filters, np.outer(*filters))}  # the filter: a product of marginals
    for panel in "cd":
        posterior = fuse(*world[f"fig4{panel}"])
        fig4[panel] = two_objects(beliefs, [o.probabilities for o in posterior.objects], posterior.joint(0, 1))
    result["fig4"] = fig4
    return result


# -- drawing -------------------------------------------------------------------------------------
def style(ax, xlabel: str, ylabel: str, ylim: float | None = 1.0, title: str | None = None) -> None:
    ax.set_xticks(CELLS)
    ax.set_xlim(0.4, C + 0.6)
    if ylim is not None:
        ax.set_ylim(0.0, ylim)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    if title:
        ax.set_title(title, fontsize="medium")


def stacked(ax, by_len: Mapping, offset: float = 0.0, width: float = 0.8, label: str = "L = {}", **bar) -> None:
    """Stacked bars of P(x, L) over 1-based locations, one colour per length."""
    bottom = np.zeros(C)
    for length, values in sorted(by_len.items(), key=lambda item: int(item[0])):
        color = COLORS.get(int(length), "tab:red")
        ax.bar(CELLS + offset, values, width=width, bottom=bottom, color=color, label=label.format(length), **bar)
        bottom = bottom + np.asarray(values)


def draw_locations(ax, by_len: Mapping, title: str, ylim: float) -> None:
    stacked(ax, by_len, edgecolor="white", linewidth=0.5)
    if len(by_len) > 1:
        ax.legend(loc="upper right", fontsize="small")
    style(ax, "object location x (left-most cell)", "probability", ylim, title)


def draw_cells(ax, values: Sequence[float], title: str) -> None:
    """Bars of P(m_j occupied) over 1-based cells, with the prior psi dashed."""
    ax.bar(CELLS, values, color="tab:blue", edgecolor="white", linewidth=0.5)
    ax.axhline(PSI, color="grey", linestyle="--", linewidth=1.0, label=f"prior ψ = {PSI}")
    ax.legend(loc="upper right", fontsize="small")
    style(ax, "cell j", "P(cell occupied)", title=title)


def one_object_figure(title: str, n: Mapping) -> Figure:
    """Figs. 2, 3 and 5: (a) the filters on the left, (b) the posteriors on the right."""
    figure = Figure(figsize=(10, 6.5), layout="constrained")
    axes = figure.subplots(2, 2)
    draw_locations(axes[0, 0], n["filter_location_by_length"], "(a) object filter  P(x | z)", 0.5)
    draw_locations(axes[0, 1], n["posterior_location_by_length"], "(b) object posterior  P(x | z, w)", 0.5)
    draw_cells(axes[1, 0], n["filter_occupancy"], "(a) metric filter  P(m_j | w_j)")
    draw_cells(axes[1, 1], n["cell_occupancy"], "(b) cell posterior  P(m_j | z, w)")
    figure.suptitle(title)
    return figure


def draw_two_objects(ax, panel: Mapping, title: str) -> None:
    """obj 1 as stacked red / black bars (L = 3 / 5), obj 2 as gold bars beside them."""
    stacked(ax, panel["object_1_location_by_length"], -0.2, 0.4, "obj 1, L = {}")
    bar = {"width": 0.4, "color": "gold", "edgecolor": "darkgoldenrod", "linewidth": 0.5, "label": "obj 2, L = 3"}
    ax.bar(CELLS + 0.2, panel["object_2_location"], **bar)
    ax.legend(loc="upper right", fontsize="small")
    style(ax, "object location x (left-most cell)", "probability", 1.0, title)


def draw_joint(ax, joint: Sequence[Sequence[float]], title: str) -> None:
    """Heat map of P(x1, x2 | z, w); white where the probability is exactly zero."""
    cmap = colormaps["viridis"].with_extremes(bad="white")
    extent = (0.5, C + 0.5, C + 0.5, 0.5)
    image = ax.imshow(np.ma.masked_equal(np.asarray(joint), 0.0), cmap=cmap, origin="upper", vmin=0.0, extent=extent)
    ax.plot([0.5, C + 0.5], [0.5, C + 0.5], color="grey", linewidth=0.8, linestyle=":")
    ax.set(xticks=CELLS, yticks=CELLS, xlabel="obj 2 location x2", ylabel="obj 1 location x1")
    ax.set_title(title, fontsize="medium")
    ax.figure.colorbar(image, ax=ax, shrink=0.85, label="probability")


def draw_fig4(fig4: Mapping) -> Figure:
    figure = Figure(figsize=(11, 8.5), layout="constrained")
    axes = figure.subplots(2, 2)
    draw_two_objects(axes[0, 0], fig4["a"], "(a) filter: obj 1, obj 2 marginals")
    draw_joint(axes[0, 1], fig4["c"]["joint"], "(b) posterior (obj 1, obj 2) joint")
    draw_two_objects(axes[1, 0], fig4["c"], "(c) posterior obj 1, obj 2 marginals")
    draw_two_objects(axes[1, 1], fig4["d"], "(d) marginals with cells 2 and 10 seen free")
    figure.suptitle("Fig. 4: two objects; non-interpenetration enforced at query time")
    return figure


def draw_overview(n: Mapping) -> Figure:
    """A 2x2 summary of the four examples (filter beside posterior), for the README."""
    figure = Figure(figsize=(12, 8.5), layout="constrained")
    axes = figure.subplots(2, 2)
    titles = {
        "fig2": "Fig. 2: an object seen at 5-7 (L = 3) makes cells occupied",
        "fig3": "Fig. 3: cells 5-7 seen free, 4 occupied once; an unseen object fills 2-3",
    }
    for ax, (name, title) in zip(axes[0], titles.items()):
        ax.bar(
            CELLS - 0.2,
            n[name]["filter_occupancy"],
            width=0.4,
            color="lightgrey",
            edgecolor="grey",
            label="metric filter",
        )
        ax.bar(CELLS + 0.2, n[name]["cell_occupancy"], width=0.4, color="tab:blue", label="posterior")
        ax.legend(loc="upper right", fontsize="small")
        style(ax, "cell j", "P(cell occupied)", title=title)
    ax, fig5 = axes[1, 0], n["fig5"]
    stacked(ax, fig5["filter_location_by_length"], -0.2, 0.4, "filter, L = {}", alpha=0.35)
    stacked(ax, fig5["posterior_location_by_length"], 0.2, 0.4, "posterior, L = {}", alpha=1.0)
    ax.legend(loc="upper right", fontsize="small")
    change = f"{fig5['filter_length'][5]:.2f} → {fig5['posterior_length'][5]:.2f}"
    style(ax, "object location x (left-most cell)", "probability", 0.6, f"Fig. 5: cell 7 seen free, P(L = 5): {change}")
    draw_joint(axes[1, 1], n["fig4"]["c"]["joint"], "Fig. 4(b): two objects may not overlap: P(x1, x2 | z, w)")
    figure.suptitle("Not Seeing Is Also Believing: the paper's 1-D examples, fused by drake-belief")
    return figure


def figures(n: Mapping) -> dict[str, Figure]:
    one = {
        "fig2": "Fig. 2: object observed (x uniform on 5-7, L = 3), no cell observed",
        "fig3": "Fig. 3: cells 5-7 seen free, cell 4 seen occupied once, object never observed (L = 3)",
        "fig5": "Fig. 5: length L = 3 or 5; cell 7 likely free (0.01), cell 8 likely occupied (0.99)",
    }
    drawn = {f"{name}.png": one_object_figure(title, n[name]) for name, title in one.items()}
    drawn["fig4.png"] = draw_fig4(n["fig4"])
    names = ("fig2.png", "fig3.png", "fig4.png", "fig5.png")
    return {**{name: drawn[name] for name in names}, "overview.png": draw_overview(n)}


# -- the report ----------------------------------------------------------------------------------
def cells_text(values: Sequence[float]) -> str:
    return "  ".join(f"{j + 1}:{v:.4f}" for j, v in enumerate(values))


def locations_text(values: Sequence[float], count: int) -> str:
    return "  ".join(f"{x + 1}:{v:.3f}" for x, v in enumerate(values[:count]))


def report(n: Mapping) -> str:
    """The key numbers as text, 1-based like the paper."""
    fig2, fig3, fig5, (a, c, d) = n["fig2"], n["fig3"], n["fig5"], (n["fig4"][k] for k in "acd")
    occ2, occ3, occ3_filter = fig2["cell_occupancy"], fig3["cell_occupancy"], fig3["filter_occupancy"]
    location3 = fig3["posterior_location"]
    best, long_1 = c["most_likely_joint"], c["object_1_location_by_length"][5]
    return "\n".join(
        [
            f"Fig. 2 (C = {C}, psi = {PSI}, L = 3, x uniform on 5-7, no cell observed)",
            f"  posterior occupancy  {cells_text(occ2)}",
            f"  cell 7 -> {occ2[6]:.4f}; cells 6, 8 -> {occ2[5]:.4f}, {occ2[7]:.4f}; cells 5, 9 -> {occ2[4]:.4f}, "
            f"{occ2[8]:.4f}; others -> {occ2[0]:.4f} (paper: 1 / 0.7667 / 0.5333 / 0.3)",
            f"Fig. 3 (L = 3, x uniform on 1-8; cells 5-7 seen free {FIG3_MISSES}x -> {occ3_filter[4]:.4f}, "
            f"cell 4 seen occupied {FIG3_HITS}x -> {occ3_filter[3]:.4f})",
            f"  P(x | z, w)          {locations_text(location3, C - 2)}",
            f"  most likely x = {fig3['most_likely_start'] + 1}; P(x in 3-7) = {sum(location3[2:7]):.4f}",
            f"  posterior occupancy  {cells_text(occ3)}",
            f"  unobserved cells 2, 3 -> {occ3[1]:.4f}, {occ3[2]:.4f} > observed-occupied cell 4 -> {occ3[3]:.4f}",
            "Fig. 5 (L = 3 or 5; cell 7 -> 0.01, cell 8 -> 0.99)",
            f"  P(L = 5): filter {fig5['filter_length'][5]:.2f} -> posterior {fig5['posterior_length'][5]:.2f}"
            " (paper: 0.50 -> 0.10)",
            f"  L = 5 locations, filter     {locations_text(fig5['filter_location_by_length'][5], 6)}",
            f"  L = 5 locations, posterior  {locations_text(fig5['posterior_location_by_length'][5], 6)}",
            f"  P(x | z, w)          {locations_text(fig5['posterior_location'], 8)}",
            "Fig. 4 (obj 1: L = 3 or 5, obj 2: L = 3; filter = product of marginals)",
            f"  filter mass on overlapping joint states: {a['overlapping_mass']:.4f}; "
            f"posterior: {c['overlapping_mass']:.4f}",
            f"  most likely joint (x1, x2) = ({best[0] + 1}, {best[1] + 1}), P = "
            f"{c['most_likely_joint_probability']:.3f} (paper: (3, 6), 0.2)",
            f"  obj 1 at 4, 5 with L = 5: P = {long_1[3]:.4f}, {long_1[4]:.4f}",
            "  with cells 2 and 10 seen free (0.02):",
            f"    P(L1 = 3) = {d['object_1_length'][3]:.3f} (paper: 0.98); "
            f"obj 1 at {locations_text(d['object_1_location'], 6)}",
            "    joint states "
            + ", ".join(f"({x1 + 1}, {x2 + 1})" for x1, x2 in d["top_joint_states"])
            + f" hold P = {d['top_joint_mass']:.3f} (paper: the only possibilities)",
        ]
    )


def run(*, out: Path, docs_figure: Path | None = None, json_out: Path | None = None, verbose: bool = True) -> dict:
    """Rebuild the four examples, write their figures (and the docs figure, the JSON), return the numbers.

    Returns:
        ``{"fig2", "fig3", "fig5", "fig4": {"a", "c", "d"}, "files": [written paths], "report": text}``,
        0-based; ``json_out`` gets the same (paths as strings).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = numbers()
    drawn, files = figures(result), []
    for name, figure in drawn.items():
        figure.savefig(out / name, dpi=110)
        files.append(out / name)
    if docs_figure is not None:
        Path(docs_figure).parent.mkdir(parents=True, exist_ok=True)
        drawn["overview.png"].savefig(docs_figure, dpi=90)
        files.append(Path(docs_figure))
    result["files"], result["report"] = files, report(result)
    if json_out is not None:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps({**result, "files": [str(f) for f in files]}, indent=1) + "\n")
    if verbose:
        print(result["report"])
        print("wrote " + ", ".join(str(path) for path in files + ([json_out] if json_out else [])))
    return result


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="folder for the PNG figures (created if missing)")
    parser.add_argument(
        "--docs",
        type=Path,
        nargs="?",
        const=DOCS_FIGURE,
        metavar="PNG",
        help=f"also write the overview to {DOCS_FIGURE} (or PNG)",
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the numbers (0-based) as JSON")
    parser.add_argument("--quiet", action="store_true", help="do not print the key numbers")
    args = parser.parse_args(argv)
    return run(out=args.out, docs_figure=args.docs, json_out=args.json, verbose=not args.quiet)


if __name__ == "__main__":
    main()
