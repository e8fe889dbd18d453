"""Exact contact-set posteriors beside gpu_voxel_planning's one-voxel-per-set approximation.

UM-ARM-Lab's gpu_voxel_planning turns a contact into a collision hypothesis
set c (voxels that may hold the obstacle) and treats each set as holding
exactly one occupied voxel, uniformly placed::

    P(V free) = prod_c (1 - |c ∩ V| / |c|),   so   P(voxel j occupied) = 1 - prod_{c ∋ j} (1 - 1 / |c|)

drake-belief conditions the paper's generative model on "at least one cell
of c is occupied" (``fuse(..., contact_sets=...)``, exact: stuff in every cell
independently with the grid's p_j, objects with their hypotheses). On small
1-D worlds this prints both, per cell of the sets, and the collision
probability of a probe set V. They agree where the approximation's
assumptions hold (every cell of a set equally and rarely occupied a priori,
no object), and differ where the grid's priors differ across a set's cells,
where an object's hypotheses reach the set, and where two sets share cells.

Run::

    .venv/bin/python benchmarks/contact_sets_vs_peer.py
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, collision_probability, fuse

PSI = 0.3


@dataclass(frozen=True)
class World:
    """A small 1-D world: cell probabilities, objects (footprints and priors), contact sets, a probe set."""

    name: str
    probabilities: tuple[float, ...]
    objects: tuple[tuple[tuple[tuple[int, ...], ...], tuple[float, ...]], ...]
    sets: tuple[tuple[int, ...], ...]
    probe: tuple[int, ...]


WORLDS = (
    World("rare, equal priors", (0.01,) * 6, (), ((1, 2, 3, 4),), (1, 2)),
    World("unobserved cells (p = psi)", (PSI,) * 6, (), ((1, 2, 3, 4),), (1, 2)),
    World("one cell seen occupied", (PSI, PSI, 0.9, PSI, PSI, PSI), (), ((1, 2, 3, 4),), (1,)),
    World("two sets sharing a cell", (PSI,) * 6, (), ((0, 1, 2), (2, 3, 4)), (2,)),
    World(
        "a set an object's hypotheses reach",
        (PSI,) * 6,
        ((((0, 1), (2, 3), (4, 5)), (0.6, 0.3, 0.1)),),
        ((3, 4),),
        (3,),
    ),
)


def peer_free_probability(sets, cells) -> float:
    """gpu_voxel_planning's P(V free) = prod_c (1 - |c ∩ V| / |c|) over the collision hypothesis sets."""
    chosen = set(cells)
    return float(np.prod([1.0 - len(chosen & set(c)) / len(c) for c in sets])) if sets else 1.0


def exact_posterior(world: World):
    """``fuse`` of the world's objects and grid given its contact sets."""
    grid = VoxelGrid((len(world.probabilities), 1, 1), 1.0)
    occupancy = OccupancyGrid(grid, prior=PSI)
    occupancy.set_probabilities(np.array(world.probabilities).reshape(grid.shape))
    beliefs = [ObjectBelief([list(f) for f in footprints], list(priors)) for footprints, priors in world.objects]
    return fuse(beliefs, occupancy, contact_sets=[list(c) for c in world.sets])


def comparison(world: World) -> dict:
    """Per contact cell the exact P(occupied | evidence) and the peer's; both collision probabilities of the probe."""
    posterior = exact_posterior(world)
    cells = sorted({j for c in world.sets for j in c})
    exact = posterior.occupancy.reshape(-1)
    return {
        "cells": cells,
        "exact": [float(exact[j]) for j in cells],
        "peer": [1.0 - peer_free_probability(world.sets, [j]) for j in cells],
        "probe_exact": collision_probability(posterior, list(world.probe)),
        "probe_peer": 1.0 - peer_free_probability(world.sets, world.probe),
        "objects": [p.probabilities.tolist() for p in posterior.objects],
    }


def main() -> None:
    print(f"{'world':38s} {'cell':>4s} {'exact':>7s} {'peer':>7s} {'diff':>7s}")
    for world in WORLDS:
        row = comparison(world)
        for j, exact, peer in zip(row["cells"], row["exact"], row["peer"]):
            print(f"{world.name:38s} {j:4d} {exact:7.3f} {peer:7.3f} {exact - peer:+7.3f}")
        probe = ",".join(str(j) for j in world.probe)
        exact, peer = row["probe_exact"], row["probe_peer"]
        print(f"{world.name:38s} {'V=' + probe:>4s} {exact:7.3f} {peer:7.3f} {exact - peer:+7.3f}  P(collision with V)")
        for i, probabilities in enumerate(row["objects"]):
            print(f"{'':38s} object {i} posterior {np.round(probabilities, 3).tolist()} (the peer keeps it apart)")


if __name__ == "__main__":
    main()
