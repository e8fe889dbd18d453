"""Per-scan cost against grid size: one point into grids of 1M to 64M cells.

One scan of one point (a ray of a few cells) should cost what the scan costs,
not what the grid costs: the grid updates the touched cells in place (copying
its arrays only when a copy or snapshot shares them). It prints the warm
median, and the range, of ``integrate_points`` of one point over at least 20
runs per grid, in one process; and the same with a ``copy()`` of the grid kept
between scans (a snapshot, as ``fuse`` keeps one), which makes the next scan
copy the grid's arrays once.

Goal (Core v2): one point into an 8M-cell grid in at most 1 ms.

Usage:
    .venv/bin/python benchmarks/scan_cost.py [--runs N] [--sizes 100 200 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_belief import OccupancyGrid, VoxelGrid


def scan_times(side: int, runs: int, keep_snapshot: bool) -> np.ndarray:
    occupancy = OccupancyGrid(VoxelGrid((side, side, side), 0.01), prior=0.3)
    point = np.array([[0.5 * side * 0.01 + 0.021, 0.5 * side * 0.01, 0.5 * side * 0.01]])
    origin = np.array([0.5 * side * 0.01 - 0.02, 0.5 * side * 0.01, 0.5 * side * 0.01])
    occupancy.integrate_points(point, origin)  # compile and warm up
    snapshots = []
    times = []
    for _ in range(runs):
        if keep_snapshot:
            snapshots = [occupancy.copy()]
        start = time.perf_counter()
        occupancy.integrate_points(point, origin)
        times.append(time.perf_counter() - start)
    del snapshots
    return np.array(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400])
    args = parser.parse_args()
    runs = max(args.runs, 20)
    print(f"one point per scan, warm, {runs} runs per row (median [min, max], ms)")
    print(f"{'cells':>12} {'scan':>26} {'scan after a copy()':>28}")
    for side in args.sizes:
        plain = scan_times(side, runs, keep_snapshot=False) * 1e3
        shared = scan_times(side, runs, keep_snapshot=True) * 1e3
        print(
            f"{side**3:>12,} {np.median(plain):>9.3f} [{plain.min():.3f}, {plain.max():.3f}]"
            f" {np.median(shared):>11.3f} [{shared.min():.3f}, {shared.max():.3f}]"
        )
        if side == 200:
            verdict = "met" if np.median(plain) <= 1.0 else f"missed by {np.median(plain) - 1.0:.3f} ms"
            print(f"{'':>12} goal: 8M cells at most 1 ms: {verdict}")


if __name__ == "__main__":
    main()
