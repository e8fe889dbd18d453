"""The sampler's per-footprint scores are the whole-grid log ratios' sums, bit for bit, and so are its draws.

The reference is the sampler's former path, kept here: the grid copied, the robot's cells marked swept on the
copy (``cell_mask``), every cell's log ratio (``cell_log_ratios_kernel``), then one gather per footprint entry
(``footprint_sums_kernel``).
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import OccupancyGrid, VoxelGrid
from drake_belief import sampling as sampling_module
from drake_belief._fusion_kernels import FootprintScorer, cell_log_ratios_kernel, footprint_sums_kernel
from drake_belief._log_odds import swept_log_odds
from drake_belief.footprints import box_footprint
from drake_belief.objects import BoxPart, ObjectSpec, ObjectType
from drake_belief.poses import pose_to_matrix
from drake_belief.sampling import SamplingOptions, draw_sample_set, sample_set_seed
from drake_belief.voxel_grid import cell_mask, cell_set


class WholeGridRatios:
    """The former ``sampling._log_ratios``: every cell's log ratio, the robot's cells swept on a copy."""

    def __init__(self, occupancy: OccupancyGrid, robot_cells):
        evidence = occupancy.copy()
        if robot_cells is not None:
            mask = cell_mask(occupancy.grid, robot_cells, "robot_cells")
            if mask.any():
                evidence.mark_swept(mask)
        self.ratios = cell_log_ratios_kernel(
            evidence.log_odds.reshape(-1),
            evidence.swept.reshape(-1),
            swept_log_odds(evidence),
            float(np.float64(evidence.prior_log_odds)),
        )

    def sums(self, indices, offsets):
        return footprint_sums_kernel(indices, offsets, self.ratios)


def random_grid(rng: np.random.Generator, grid: VoxelGrid) -> OccupancyGrid:
    """Unobserved cells (at the prior), runs of a few repeated values, distinct values, swept cells."""
    occupancy = OccupancyGrid(grid, prior=0.5, swept_occupancy=0.002)
    p = rng.choice([0.12, 0.4, 0.7, 0.97], size=grid.num_cells)
    distinct = rng.random(grid.num_cells) < 0.3
    p[distinct] = rng.uniform(0.01, 0.99, int(distinct.sum()))
    runs = grid.num_cells // 30
    p[: 10 * runs] = np.repeat(p[:runs], 10)  # runs of equal values
    observed = rng.random(grid.num_cells) < 0.7
    occupancy.set_probabilities(p.reshape(grid.shape), observed.reshape(grid.shape))
    occupancy.mark_swept((rng.random(grid.num_cells) < 0.1).reshape(grid.shape))
    return occupancy


def random_footprints(rng: np.random.Generator, grid: VoxelGrid, count: int, low: int, high: int):
    """``count`` footprints of cells in [low, high), some empty, cells shared and repeated."""
    sizes = rng.integers(0, 40, count)
    sizes[rng.random(count) < 0.1] = 0
    offsets = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    indices = rng.integers(low, high, int(offsets[-1])).astype(np.int64)
    return indices, offsets


def robot_cell_sets(rng: np.random.Generator, grid: VoxelGrid):
    mask = rng.random(grid.num_cells) < 0.05
    flat = np.flatnonzero(mask)
    repeated = np.concatenate([flat[::-1], flat[: flat.shape[0] // 2]])  # unsorted, with repeats
    return [None, mask.reshape(grid.shape), mask, repeated, np.zeros(0, dtype=np.int64), [], int(flat[0])]


def scorer(occupancy: OccupancyGrid, robot_cells) -> FootprintScorer:
    mask = flat = None
    if robot_cells is not None:
        mask, flat = cell_set(occupancy.grid, robot_cells, "robot_cells")
    return FootprintScorer(
        occupancy.log_odds.reshape(-1),
        occupancy.swept.reshape(-1),
        swept_log_odds(occupancy),
        float(np.float64(occupancy.prior_log_odds)),
        robot_mask=mask,
        robot_indices=flat,
    )


@pytest.mark.parametrize("seed", range(4))
def test_per_footprint_scores_equal_the_whole_grid_sums_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((23, 17, 11), 0.02, (0.0, 0.0, 0.0))
    occupancy = random_grid(rng, grid)
    n = grid.num_cells
    for robot_cells in robot_cell_sets(rng, grid):
        reference = WholeGridRatios(occupancy, robot_cells)
        ours = scorer(occupancy, robot_cells)
        # Calls whose spans grow to either side, overlap the cached span, and lie inside it.
        for low, high in ((n // 2, n // 2 + 300), (n // 3, n // 2 + 10), (0, 50), (n - 400, n), (100, 900), (0, n)):
            indices, offsets = random_footprints(rng, grid, 60, low, high)
            expected = reference.sums(indices, offsets)
            got = ours.sums(indices, offsets)
            assert got.dtype == np.float64 and got.shape == expected.shape
            assert got.tobytes() == expected.tobytes()
        empty = ours.sums(np.zeros(0, dtype=np.int64), np.zeros(4, dtype=np.int64))
        assert empty.tobytes() == np.zeros(3).tobytes()


def test_the_sampler_scores_with_the_per_footprint_scorer():
    rng = np.random.default_rng(7)
    grid = VoxelGrid((23, 17, 11), 0.02, (0.0, 0.0, 0.0))
    occupancy = random_grid(rng, grid)
    robot = rng.random(grid.shape) < 0.05
    indices, offsets = random_footprints(rng, grid, 50, 0, grid.num_cells)
    got = sampling_module._log_ratios(occupancy, robot).sums(indices, offsets)
    assert got.tobytes() == WholeGridRatios(occupancy, robot).sums(indices, offsets).tobytes()


GRID = VoxelGrid((16, 12, 8), 0.02, (0.0, 0.0, 0.0))
CAR = (0.06, 0.04, 0.04)
MEAN = np.array([0.15, 0.12, 0.026, 0.0])
STD = np.array([0.003, 0.003, 0.002, 0.02])


def train():
    one = ObjectType("one", (BoxPart(CAR),))
    two = ObjectType("two", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.08, 0.0, 0.0, 0.0]))))
    return ObjectSpec("train", (one, two), (0.5, 0.5))


def evidence(rng: np.random.Generator) -> OccupancyGrid:
    """Hits in a layer only samples 2 sigma high cover (the proposal adapts), noise, swept and unobserved cells."""
    occupancy = OccupancyGrid(GRID, prior=0.5)
    p = np.where(rng.random(GRID.shape) < 0.5, 0.5, rng.uniform(0.3, 0.7, GRID.shape))
    top = box_footprint(GRID, (CAR[0], CAR[1], 0.004), pose_to_matrix([*MEAN[:2], 0.05, 0.0]))
    p.reshape(-1)[top] = 0.97
    occupancy.set_probabilities(p, rng.random(GRID.shape) < 0.8)
    swept = np.zeros(GRID.shape, dtype=bool)
    swept[12:, :, 5:] = True  # far from the car's footprints: swept cells elsewhere
    swept[9, 6, 0] = True
    occupancy.mark_swept(swept)
    return occupancy


@pytest.mark.parametrize("seed", range(3))
def test_draws_weights_and_the_redraw_test_equal_the_whole_grid_path(seed, monkeypatch):
    rng = np.random.default_rng(100 + seed)
    occupancy = evidence(rng)
    robot = np.zeros(GRID.shape, dtype=bool)
    robot[7:9, 5:7, 0:2] = True  # robot cells among the car's lower cells
    probabilities = np.array([0.3, 0.7])
    means = np.tile(MEAN, (2, 1))
    covariances = np.tile(np.diag(STD**2), (2, 1, 1))
    options = SamplingOptions(redraw_ess_fraction=0.9)
    results = {}
    for path in ("per footprint", "whole grid"):
        if path == "whole grid":
            monkeypatch.setattr(sampling_module, "_log_ratios", WholeGridRatios)
        drawn = [
            draw_sample_set(
                train(),
                probabilities,
                means,
                covariances,
                GRID,
                48,
                sample_set_seed(seed, 0, probabilities, means, covariances),
                occupancy=occupancy,
                robot_cells=cells,
                options=options,
            )
            for cells in (None, robot, np.flatnonzero(robot))
        ]
        cell_sets = (None, robot, np.flatnonzero(robot))
        redraw = [options.unrepresentative(d.sampled, occupancy, cells) for d, cells in zip(drawn, cell_sets)]
        results[path] = drawn, redraw
    (ours, our_redraw), (theirs, their_redraw) = results["per footprint"], results["whole grid"]
    assert our_redraw == their_redraw
    assert any(d.adapted.any() for d in ours)  # the adaptation ran, and scored through the scorer
    for a, b in zip(ours, theirs):
        assert a.draws.tobytes() == b.draws.tobytes()
        assert a.log_proposal.tobytes() == b.log_proposal.tobytes()
        assert np.array_equal(a.adapted, b.adapted)
        assert a.sampled.belief.probabilities.tobytes() == b.sampled.belief.probabilities.tobytes()
        assert np.array_equal(a.sampled.belief.footprint_indices, b.sampled.belief.footprint_indices)
        assert np.array_equal(a.sampled.belief.footprint_offsets, b.sampled.belief.footprint_offsets)
