"""Fusion at scale: dense pose beliefs by FFT against the direct sum, and sparse cell posteriors.

Dense pose beliefs (``fuse_dense``): a box of 10 x 6 x 6 cells (1 cm cells) at
K yaw bins, with a Gaussian prior over its centre on every anchor of the grid
where it fits. The grid holds a table-top-like scene: a table slab seen
occupied, a band of space seen free, a swept region, the rest unknown (at the
prior psi = 0.3); ``--zero-fraction`` also sets that fraction of cells to
p_j = 0 (certainly free, which a clamped sensor grid never produces), which
costs one more correlation per template.

* 64^3 cells, 16 yaw bins: the FFT path (``fuse_dense``, then ``overlap()``)
  against the direct sum over every hypothesis (``fuse`` of the same belief
  as an explicit ``ObjectBelief``, then ``overlap(0)``). Every hypothesis is
  millions of footprints, so the direct side is timed on a random subset of
  hypotheses and extrapolated linearly in their number (``fuse`` is linear in
  hypotheses x footprint cells); building the footprints is not timed. The
  answers are compared on that subset (log-likelihoods, and probabilities
  renormalised over the subset), and in full on a 20^3 grid.
* 128^3 cells, 32 yaw bins: ``fuse_dense`` alone, and with ``overlap()``.

The FFT side runs after one warm-up fusion, so the belief's template FFTs are
already kept (a belief's first fusion transforms its distinct templates once
more: 16 at 128^3). Each timed call releases the previous result first. The
"floors" lines time, in the same run, one inverse FFT of the grid and the
writing of one fresh array of the output's size: the output of the 128^3 case
alone is 537 MB, and on a virtual machine whose memory is not yet backed,
first writes to fresh memory cost from 0.2 s to several seconds for that size.

Cell posteriors of a 10^7-cell grid (250 x 200 x 200 at 1 cm) with one train
(2 types x 500 pose samples, one or two 8.6 x 10.6 x 8.5 cm cars):
today's ``Posterior.occupancy`` against the sparse form of
``drake_belief._cells`` (the covered cells and their s_j, then the grid's
probabilities with those cells overwritten), cold (first posterior of a grid
state: the grid's probabilities are computed) and warm (shared by every
posterior of that state), with the peak memory of each (tracemalloc); the
cold case's floor (numpy's exp of every cell: the grid's log-odds here are all
distinct), and cold on a scanned grid's few distinct log-odds in runs of cells
(the table of :func:`drake_belief.sensor_model.fusion_probabilities_of`).

Each figure is the range (min - max) and median over ``--repetitions`` runs.

Usage:
    .venv/bin/python benchmarks/fusion_scale.py [--repetitions N] [--workers W] [--subset M] [--zero-fraction F]
"""

from __future__ import annotations

import argparse
import os
import time
import tracemalloc

import numpy as np
import scipy

from drake_belief import (
    DensePoseBelief,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    box_templates,
    fuse,
    fuse_dense,
    gaussian_pose_prior,
)
from drake_belief._cells import grid_fusion_probabilities
from drake_belief._touching import footprint_overlaps_sparse
from drake_belief.footprints import boxes_footprints
from drake_belief.sensor_model import probability_from_log_odds

RESOLUTION = 0.01
BOX_SIZE = (0.10, 0.06, 0.06)  # 10 x 6 x 6 cells
PRIOR = 0.3


def scene(n: int, zero_fraction: float, rng: np.random.Generator) -> OccupancyGrid:
    """A table-top-like grid of n^3 cells: table slab, seen-free band, swept block, unknown elsewhere."""
    grid = VoxelGrid((n, n, n), RESOLUTION)
    occupancy = OccupancyGrid(grid, prior=PRIOR)
    probabilities = np.full(grid.shape, occupancy.effective_prior)
    table = n // 8
    probabilities[:, :, :table] = 0.97  # seen occupied (OctoMap's clamping maximum)
    probabilities[:, : n // 3, table:] = 0.12  # seen free (the clamping minimum)
    probabilities[:, :, table] = rng.uniform(0.3, 0.9, (n, n))  # a noisy table surface
    if zero_fraction > 0:
        probabilities[rng.random(grid.shape) < zero_fraction] = 0.0
    occupancy.set_probabilities(probabilities)
    swept = np.zeros(grid.shape, dtype=bool)
    swept[n // 2 :, n // 3 : n // 2, table + 2 :] = True
    occupancy.set_swept(swept)
    return occupancy


def dense_belief(occupancy: OccupancyGrid, bins: int) -> DensePoseBelief:
    templates, centers = box_templates(BOX_SIZE, RESOLUTION, bins)
    grid = occupancy.grid
    mean = grid.origin + np.array(grid.shape) * RESOLUTION * np.array([0.5, 0.6, 0.0])
    mean[2] = (grid.shape[2] // 8 + 3.5) * RESOLUTION  # resting on the table
    prior = gaussian_pose_prior(templates, grid, mean, [0.15, 0.15, 0.05], centers=centers)
    return DensePoseBelief(templates, prior, name="box")


def timed(function, repetitions: int) -> tuple[np.ndarray, object]:
    times, result = [], None
    for _ in range(repetitions):
        result = None  # the previous result is released first, as a filter loop replacing its posterior would
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return np.array(times), result


def describe(times: np.ndarray, unit: str = "ms") -> str:
    scale = 1e3 if unit == "ms" else 1.0
    return f"{scale * times.min():.1f}-{scale * times.max():.1f} {unit} (median {scale * np.median(times):.1f})"


def goal(name: str, met: bool, detail: str) -> None:
    print(f"  GOAL {name}: {'met' if met else 'MISSED'} ({detail})")


def floors(n: int, bins: int, repetitions: int) -> str:
    """What the machine gives now: one inverse FFT of the grid, and writing one fresh (K, n^3) float64 array."""
    spectrum = scipy.fft.rfftn(np.random.default_rng(1).random((n, n, n)), workers=1)
    fft_times, _ = timed(lambda: scipy.fft.irfftn(spectrum, s=(n, n, n), workers=1), repetitions)

    def fresh_array():
        values = np.empty((bins, n, n, n))
        values.fill(0.5)  # the first touch of each page
        return None

    fill_times, _ = timed(fresh_array, repetitions)
    return (
        f"  floors now: one {n}^3 irfftn (1 worker) {describe(fft_times)}; writing a fresh "
        f"({bins}, {n}^3) float64 array ({bins * n**3 * 8 / 1e6:.0f} MB) {describe(fill_times)}"
    )


def subset_belief(belief: DensePoseBelief, keys: np.ndarray) -> ObjectBelief:
    """The hypotheses (k, a) at rows of ``keys`` as an explicit ObjectBelief (footprints sorted)."""
    chunks, sizes = [], []
    for k in range(belief.num_orientations):
        rows = keys[keys[:, 0] == k]
        offsets = belief.template_cells(k)
        cells = rows[:, None, 1:] + offsets[None]
        flat = np.ravel_multi_index(cells.reshape(-1, 3).T, belief.grid_shape).reshape(rows.shape[0], -1)
        chunks.append(np.sort(flat, axis=1).reshape(-1))
        sizes.append(np.full(rows.shape[0], offsets.shape[0]))
    order = np.concatenate([np.flatnonzero(keys[:, 0] == k) for k in range(belief.num_orientations)])
    offsets = np.zeros(keys.shape[0] + 1, dtype=np.int64)
    np.cumsum(np.concatenate(sizes), out=offsets[1:])
    probabilities = belief.prior[tuple(keys[order].T)]
    return ObjectBelief.from_flat(np.concatenate(chunks), offsets, probabilities), keys[order]


def dense_vs_direct(args, rng) -> None:
    n, bins = 64, 16
    occupancy = scene(n, args.zero_fraction, rng)
    belief = dense_belief(occupancy, bins)
    belief.log_prior()  # computed once per belief
    fuse_dense(belief, occupancy, workers=args.workers)  # warm-up (first touch of the memory)
    fuse_times, posterior = timed(lambda: fuse_dense(belief, occupancy, workers=args.workers), args.repetitions)
    overlap_times = []
    for _ in range(args.repetitions):
        fresh = fuse_dense(belief, occupancy, workers=args.workers)
        start = time.perf_counter()
        fresh.overlap()
        overlap_times.append(time.perf_counter() - start)
    overlap_times = np.array(overlap_times)
    dense_total = np.median(fuse_times) + np.median(overlap_times)
    fuse([belief], occupancy)  # the belief's covered cells (for grouping) are computed once and kept
    through_fuse, _ = timed(lambda: fuse([belief], occupancy).overlap(0), args.repetitions)

    keys_all = np.argwhere(belief.prior > 0)
    cells_per = int(belief.templates[0].sum())
    count = min(args.subset, keys_all.shape[0])
    keys = keys_all[np.sort(rng.choice(keys_all.shape[0], size=count, replace=False))]
    explicit, keys = subset_belief(belief, keys)
    fuse([explicit], occupancy).overlap(0)  # warm-up, as for the FFT side
    direct_fuse, direct = timed(lambda: fuse([explicit], occupancy), args.repetitions)
    direct_overlap = []
    for _ in range(args.repetitions):
        fresh = fuse([explicit], occupancy)
        start = time.perf_counter()
        fresh.overlap(0)
        direct_overlap.append(time.perf_counter() - start)
    direct_overlap = np.array(direct_overlap)
    scale = keys_all.shape[0] / count
    direct_total = (np.median(direct_fuse) + np.median(direct_overlap)) * scale

    at = tuple(keys.T)
    scores_direct = direct.objects[0].log_scores
    finite = np.isfinite(scores_direct)
    score_error = float(np.max(np.abs(posterior.log_scores[at][finite] - scores_direct[finite]), initial=0.0))
    same_pattern = bool(np.array_equal(np.isfinite(posterior.log_scores[at]), finite))
    renormalised = posterior.probabilities[at] / posterior.probabilities[at].sum()
    reference = direct.objects[0].probabilities
    positive = reference > 1e-300
    probability_error = float(np.max(np.abs(renormalised[positive] / reference[positive] - 1.0), initial=0.0))

    print(
        f"Dense, {n}^3 grid, 10x6x6-cell box ({cells_per} cells), {bins} yaw bins, "
        f"{keys_all.shape[0]:,} hypotheses with prior > 0:"
    )
    print(f"  fuse_dense            {describe(fuse_times)}")
    print(f"  overlap() (FFT)       {describe(overlap_times)}")
    print(f"  fuse([belief]).overlap(0) (the same through fuse) {describe(through_fuse)}")
    print(
        f"  direct fuse           {describe(direct_fuse)} on {count:,} hypotheses "
        f"({count * cells_per:,} footprint cells); x {scale:.1f} extrapolated linearly to all: "
        f"{np.median(direct_fuse) * scale:.2f} s"
    )
    print(
        f"  direct overlap(0)     {describe(direct_overlap)} on the subset; extrapolated: "
        f"{np.median(direct_overlap) * scale:.2f} s"
    )
    print(
        f"  same answer on the subset: log-likelihood max |diff| {score_error:.2e}, same -inf pattern "
        f"{same_pattern}; renormalised probabilities max relative diff {probability_error:.2e}"
    )
    ratio = direct_total / dense_total
    print(
        f"  ratio (direct / FFT, fuse + overlap, medians): {ratio:.0f}x; fuse alone: "
        f"{np.median(direct_fuse) * scale / np.median(fuse_times):.0f}x"
    )
    print(floors(n, bins, args.repetitions))
    goal(">= 100x faster", ratio >= 100, f"{ratio:.0f}x" + ("" if ratio >= 100 else f", short by {100 / ratio:.1f}x"))
    full_check(args, rng)


def full_check(args, rng) -> None:
    """Every hypothesis on a 20^3 grid: the dense answer against the direct one, in full."""
    occupancy = scene(20, args.zero_fraction, rng)
    belief = dense_belief(occupancy, 16)
    dense = fuse_dense(belief, occupancy, workers=args.workers)
    keys = np.argwhere(belief.prior > 0)
    explicit, keys = subset_belief(belief, keys)
    direct = fuse([explicit], occupancy)
    reference = direct.objects[0].probabilities
    positive = reference > 1e-300
    error = np.max(np.abs(dense.probabilities[tuple(keys.T)][positive] / reference[positive] - 1.0))
    overlap_error = np.max(np.abs(dense.overlap() - direct.overlap(0)))
    print(
        f"  full check, 20^3 grid, {keys.shape[0]:,} hypotheses: probabilities max relative diff {error:.2e}, "
        f"overlap max |diff| {overlap_error:.2e}"
    )


def dense_large(args, rng) -> None:
    n, bins = 128, 32
    occupancy = scene(n, args.zero_fraction, rng)
    belief = dense_belief(occupancy, bins)
    belief.log_prior()
    fuse_dense(belief, occupancy, workers=args.workers).overlap()  # warm-up
    fuse_times, _ = timed(lambda: fuse_dense(belief, occupancy, workers=args.workers), args.repetitions)
    both, _ = timed(lambda: fuse_dense(belief, occupancy, workers=args.workers).overlap(), args.repetitions)
    unique = len({t.tobytes() for t in belief.templates})
    print(f"Dense, {n}^3 grid ({n**3:,} cells), {bins} yaw bins ({unique} distinct templates):")
    print(f"  fuse_dense            {describe(fuse_times, 's')}")
    print(f"  fuse_dense + overlap  {describe(both, 's')}")
    print(floors(n, bins, args.repetitions))
    median = float(np.median(fuse_times))
    over = "" if median < 1.0 else f", over by {median - 1:.2f} s"
    goal("fuse under 1 s", median < 1.0, f"median {median:.2f} s{over}")


def train_posterior_occupancy(args, rng) -> None:
    grid = VoxelGrid((250, 200, 200), RESOLUTION)
    occupancy = OccupancyGrid(grid, prior=PRIOR)
    log_odds = rng.normal(0.0, 2.0, grid.shape).astype(np.float32)
    occupancy.set_log_odds(log_odds)
    car = (0.086, 0.106, 0.085)
    second = np.eye(4)
    second[1, 3] = 0.126
    samples = 500
    poses = np.tile(np.eye(4), (samples, 1, 1))
    yaw = rng.normal(0.0, 0.1, samples)
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw)
    poses[:, :3, 3] = np.array([1.2, 0.9, 0.5]) + rng.normal(0.0, [0.03, 0.03, 0.005], (samples, 3))
    one = boxes_footprints(grid, [car], [np.eye(4)], poses)
    two = boxes_footprints(grid, [car, car], [np.eye(4), second], poses)
    indices = np.concatenate([one[0], two[0]])
    offsets = np.concatenate([one[1], two[1][1:] + one[1][-1]])
    train = ObjectBelief.from_flat(indices, offsets, np.full(2 * samples, 1.0 / (2 * samples)), name="train")
    train.cells()  # cached on the belief

    def measure(function):
        tracemalloc.start()
        start = time.perf_counter()
        result = function()
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return result, elapsed, peak

    def before(posterior):
        """Posterior.occupancy as it was computed before: per-object type sums over every cell, dense arithmetic."""
        total = np.zeros(grid.num_cells)
        for i in range(len(posterior.objects)):
            total += posterior.type_cell_sums(i).sum(axis=0)
        s = np.minimum(total, 1.0).reshape(grid.shape)
        return s + occupancy.fusion_probabilities() * (1.0 - s)

    old, peak_old, cold, warm, near, peak_cold, peak_warm, peak_near = ([] for _ in range(8))
    for _ in range(args.repetitions):
        occupancy.set_log_odds(log_odds)  # a new grid state (the same values): nothing cached for it
        posterior = fuse([train], occupancy)
        reference, elapsed, peak = measure(lambda: before(posterior))  # noqa: B023
        old.append(elapsed)
        peak_old.append(peak)
        values, elapsed, peak = measure(lambda: posterior.occupancy)  # noqa: B023
        cold.append(elapsed)
        peak_cold.append(peak)
        posterior = fuse([train], occupancy)  # a second posterior of the same grid state
        values, elapsed, peak = measure(lambda: posterior.occupancy)  # noqa: B023
        warm.append(elapsed)
        peak_warm.append(peak)
        posterior = fuse([train], occupancy)
        (near_cells, near_values), elapsed, peak = measure(posterior.occupancy_near_objects)
        near.append(elapsed)
        peak_near.append(peak)
    same = bool(np.allclose(values, reference, rtol=1e-12, atol=0))
    cached = grid_fusion_probabilities(occupancy)
    copy_times, _ = timed(lambda: np.array(cached), args.repetitions)
    print(
        f"Posterior.occupancy, {grid.num_cells:,}-cell grid, one train ({train.num_hypotheses} hypotheses, "
        f"{train.footprint_indices.shape[0]:,} footprint cells, {near_cells.shape[0]:,} distinct cells):"
    )
    print(
        f"  before (dense type sums)        {describe(np.array(old))}, peak {max(peak_old) / 1e6:.0f} MB "
        f"({max(peak_old) / grid.num_cells:.1f} B/cell)"
    )
    print(
        f"  Posterior.occupancy, cold       {describe(np.array(cold))}, peak {max(peak_cold) / 1e6:.0f} MB "
        "(first posterior of a grid state: computes the grid's probabilities)"
    )
    print(
        f"  Posterior.occupancy, warm       {describe(np.array(warm))}, peak {max(peak_warm) / 1e6:.0f} MB "
        "(the grid's probabilities shared; one copy + the covered cells)"
    )
    print(
        f"  Posterior.occupancy_near_objects() {describe(np.array(near))}, peak {max(peak_near) / 1e3:.0f} kB "
        "(the covered cells and the posterior there: nothing per grid cell)"
    )
    same_near = bool(np.allclose(near_values, reference.reshape(-1)[near_cells], rtol=1e-12, atol=0))
    print(f"  same values as before (1e-12 relative): dense {same}, near objects {same_near}")
    print(f"  floor now: one copy of the grid's {cached.nbytes / 1e6:.0f} MB of probabilities {describe(copy_times)}")
    print(
        f"  memory per cell: grid {7} B (float32 log-odds, observed, swept, a scan's work byte); a posterior "
        "shares the grid's arrays (copy-on-write, 0 B), the grid's fusion probabilities 8 B (float64, shared "
        "by every posterior of one grid state), 8 B for Posterior.occupancy once asked for, 8 B for "
        "object_cell_probability() once asked for; near objects 16 B per covered cell"
    )
    median = float(np.median(warm))
    goal("under 20 ms (warm, dense array)", median < 0.020, f"median {1e3 * median:.1f} ms")
    median = float(np.median(near))
    goal("under 20 ms (near objects only)", median < 0.020, f"median {1e3 * median:.1f} ms")
    median = float(np.median(cold))
    goal("under 20 ms (cold, dense array)", median < 0.020, f"median {1e3 * median:.1f} ms")
    # The floor of that cold case: one exp per cell, every cell's log-odds distinct.
    exps, _ = timed(lambda: np.exp(log_odds.astype(np.float64)), args.repetitions)
    print(f"  floor of the cold case: numpy's exp of {grid.num_cells:,} distinct values {describe(exps)}")
    # A scanned grid's log-odds are few clamped sums of the hit and miss updates, in runs of neighbouring
    # cells (free space, unobserved space): their probabilities come from a table of the distinct values.
    miss = -0.4055
    levels = np.clip(np.round(rng.normal(-1.0, 2.0, grid.num_cells // 16) / miss) * miss, -2.0, 3.5)
    scanned = np.repeat(levels.astype(np.float32), 16).reshape(grid.shape)
    scanned_cold = []
    for _ in range(args.repetitions):
        occupancy.set_log_odds(scanned)  # a new grid state
        posterior = fuse([train], occupancy)
        values, elapsed, _ = measure(lambda: posterior.occupancy)  # noqa: B023
        scanned_cold.append(elapsed)
    total = np.zeros(grid.num_cells)
    for i in range(len(posterior.objects)):
        total += posterior.type_cell_sums(i).sum(axis=0)
    s = np.minimum(total, 1.0).reshape(grid.shape)
    reference = s + probability_from_log_odds(scanned) * (1.0 - s)  # every cell's exp, by numpy
    same = bool(np.array_equal(values, reference))
    print(
        f"  Posterior.occupancy, cold, a scanned grid ({np.unique(scanned).shape[0]} distinct log-odds in runs of "
        f"16 cells) {describe(np.array(scanned_cold))}; bit for bit numpy's: {same}"
    )
    median = float(np.median(scanned_cold))
    goal("under 20 ms (cold, dense array, a scanned grid)", median < 0.020, f"median {1e3 * median:.1f} ms")


def touching_pair(args, rng) -> None:
    """Two touching boxes on a 60,000-cell table grid, 500 pose samples each: which pairs share a cell."""
    grid = VoxelGrid((50, 40, 30), RESOLUTION)
    beliefs = []
    for centre in ((0.2, 0.2, 0.05), (0.26, 0.2, 0.05)):
        poses = np.tile(np.eye(4), (500, 1, 1))
        poses[:, :3, 3] = np.array(centre) + rng.normal(0.0, [0.01, 0.01, 0.002], (500, 3))
        indices, offsets = boxes_footprints(grid, [(0.06, 0.06, 0.06)], [np.eye(4)], poses)
        beliefs.append(ObjectBelief.from_flat(indices, offsets, np.ones(500)))
    for belief in beliefs:
        belief.cells()
    footprint_overlaps_sparse(*beliefs)  # compiles (cached on disk) once
    sparse_times, sparse = timed(lambda: footprint_overlaps_sparse(*beliefs), args.repetitions)
    print(f"Touching pair, 60,000-cell grid, 2 boxes x 500 samples ({sparse.mean():.0%} of pairs overlap):")
    print(f"  bitsets over sorted cell lists (_touching)  {describe(sparse_times)}")
    dense_times, dense = timed(lambda: incidence_product(*beliefs), args.repetitions)
    print(
        f"  incidence product (the former fusion.footprint_overlaps, OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')})  {describe(dense_times)}; "
        f"same answer: {bool(np.array_equal(dense, sparse))}"
    )


TYPES = ((0.04, 0.04, 0.06), (0.06, 0.03, 0.04))  # two box types, 500 pose samples each


def table_objects(rng: np.random.Generator, samples: int = 500) -> tuple[OccupancyGrid, list[ObjectBelief]]:
    """Twenty objects on a 50 x 40 x 30-cell table grid (60,000 cells at 1 cm), some close enough to touch.

    Five columns and four rows; in rows 0 and 2 two pairs stand 6 cm apart
    (their pose samples overlap), elsewhere objects are 10 cm apart. Each
    object has 2 types x ``samples`` poses (centre std 0.7 cm, yaw std 0.15
    rad, resting on the table). The grid: the table slab seen occupied, noisy
    evidence above it.
    """
    grid = VoxelGrid((50, 40, 30), RESOLUTION)
    occupancy = OccupancyGrid(grid, prior=PRIOR)
    probabilities = rng.uniform(0.15, 0.85, grid.shape)
    probabilities[:, :, :5] = 0.97
    probabilities[:, :, 15:] = 0.12
    occupancy.set_probabilities(probabilities)
    beliefs = []
    for row in range(4):
        xs = (0.05, 0.11, 0.25, 0.39, 0.45) if row % 2 == 0 else (0.05, 0.15, 0.25, 0.35, 0.45)
        for x in xs:
            parts, types = [], []
            for t, size in enumerate(TYPES):
                poses = np.tile(np.eye(4), (samples, 1, 1))
                yaw = rng.normal(0.0, 0.15, samples)
                c, s_ = np.cos(yaw), np.sin(yaw)
                poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s_, s_, c
                centre = np.array([x, 0.05 + 0.1 * row, 0.05 + size[2] / 2])
                poses[:, :3, 3] = centre + rng.normal(0.0, [0.007, 0.007, 0.001], (samples, 3))
                parts.append(boxes_footprints(grid, [size], [np.eye(4)], poses))
                types.append(np.full(samples, t))
            indices = np.concatenate([parts[0][0], parts[1][0]])
            offsets = np.concatenate([parts[0][1], parts[1][1][1:] + parts[0][1][-1]])
            beliefs.append(
                ObjectBelief.from_flat(
                    indices,
                    offsets,
                    np.full(2 * samples, 0.5 / samples),
                    name=f"object{len(beliefs)}",
                    types=np.concatenate(types),
                )
            )
    return occupancy, beliefs


def incidence_product(belief_a: ObjectBelief, belief_b: ObjectBelief) -> np.ndarray:
    """The overlap test fusion used before: dense float32 incidence matrices multiplied (BLAS), for comparison."""
    shared = np.intersect1d(belief_a.cells(), belief_b.cells(), assume_unique=True)
    if shared.size == 0:
        return np.zeros((belief_a.num_hypotheses, belief_b.num_hypotheses), dtype=bool)

    def incidence(belief: ObjectBelief) -> np.ndarray:
        position = np.minimum(np.searchsorted(shared, belief.footprint_indices), shared.shape[0] - 1)
        in_shared = shared[position] == belief.footprint_indices
        matrix = np.zeros((belief.num_hypotheses, shared.shape[0]), dtype=np.float32)
        matrix[belief.hypothesis_of_entry()[in_shared], position[in_shared]] = 1.0
        return matrix

    return (incidence(belief_a) @ incidence(belief_b).T) > 0.5


def twenty_objects(args, _rng) -> None:
    """One fusion query of twenty table-top objects (2 types x 500 samples each), cell posterior included."""
    occupancy, beliefs = table_objects(np.random.default_rng(1))  # the same scene however the run began
    entries = sum(b.footprint_indices.shape[0] for b in beliefs)

    def query():
        posterior = fuse(beliefs, occupancy, rng=0)
        posterior.occupancy  # noqa: B018 (the property computes it)
        return posterior

    query()  # compiles the kernels (cached on disk) and each belief's cell list (cached on the belief)
    times, posterior = timed(query, max(args.repetitions, 5))
    cpu = []
    for _ in range(max(args.repetitions, 5)):
        start = time.process_time()
        query()
        cpu.append(time.process_time() - start)
    fuse_times, _ = timed(lambda: fuse(beliefs, occupancy, rng=0), max(args.repetitions, 5))
    sizes = sorted((len(g) for g in posterior.groups), reverse=True)
    pairs = [(g[a], g[b]) for g in posterior.groups for a in range(len(g)) for b in range(a + 1, len(g))]
    blas_times, _ = timed(
        lambda: [incidence_product(beliefs[a], beliefs[b]) for a, b in pairs], max(args.repetitions, 5)
    )
    same = all(
        np.array_equal(incidence_product(beliefs[a], beliefs[b]), footprint_overlaps_sparse(beliefs[a], beliefs[b]))
        for a, b in pairs
    )
    print(
        f"Twenty objects, {occupancy.grid.num_cells:,}-cell table grid, 2 types x 500 samples each "
        f"({entries:,} footprint entries); groups by size {sizes}, sampled {posterior.sampled_groups}, "
        f"ESS { ({k: round(v) for k, v in posterior.effective_sample_size().items()}) }:"
    )
    print(f"  fuse                       {describe(fuse_times)}")
    print(f"  fuse + Posterior.occupancy {describe(times)}")
    print(
        f"  fuse + Posterior.occupancy, CPU time of this process {describe(np.array(cpu))} "
        "(what the query costs without the other processes' share of the cores)"
    )
    print(
        f"  before: the incidence-matrix product alone for the same {len(pairs)} pairs (BLAS threads: "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}) {describe(blas_times)}; "
        f"same overlaps as the bitsets: {same}"
    )
    median = float(np.median(times))
    goal(
        "twenty objects under 50 ms",
        median < 0.050,
        f"median {1e3 * median:.1f} ms; was 125 ms (BLAS, 1 thread) / 340 ms (2 threads) on this machine",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=3)
    parser.add_argument("--workers", type=int, default=1, help="scipy.fft worker threads")
    parser.add_argument("--subset", type=int, default=20_000, help="hypotheses the direct side is timed on")
    parser.add_argument("--zero-fraction", type=float, default=0.0, help="fraction of cells at p_j = 0")
    parser.add_argument("--only", choices=["dense", "large", "cells", "touching", "twenty"], default=None)
    args = parser.parse_args()
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(
        f"cores: {os.cpu_count()} ({affinity} usable), load average {os.getloadavg()[0]:.1f}; "
        f"numpy {np.__version__}, scipy {scipy.__version__}; scipy.fft workers={args.workers}; "
        f"repetitions {args.repetitions}; cells at p_j = 0: {args.zero_fraction}"
    )
    rng = np.random.default_rng(0)
    if args.only in (None, "dense"):
        dense_vs_direct(args, rng)
    if args.only in (None, "large"):
        dense_large(args, rng)
    if args.only in (None, "cells"):
        train_posterior_occupancy(args, rng)
    if args.only in (None, "touching"):
        touching_pair(args, rng)
    if args.only in (None, "twenty"):
        twenty_objects(args, rng)


if __name__ == "__main__":
    main()
