"""Time a fusion query at the paper's scale and print each goal with what was reached.

The case: 2 cm cells over 1 m x 0.4 m x 0.2 m (10^4 cells), one toy train with
two candidate types (one car, two cars), 2,000 pose samples per type (4,000
hypotheses, about 150k footprint entries), an occupancy grid with evidence on
part of the table. Timed, as medians over ``--runs`` runs in this process:

- ``BeliefFusion`` output Eval after an object-belief change (new samples are
  drawn and voxelised, then fused): goal at most 2 ms;
- after an occupancy change only (the sample set the state keeps, as the belief stack's per-step update
  stores it, is re-fused; without a kept set every evaluation would draw one): at most 1 ms;
- the core ``fuse`` of the 4,000-hypothesis belief: at most 1 ms.

Run::

    .venv/bin/python benchmarks/fusion_query.py [--runs 50]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # serial, as the goals are stated

import numpy as np  # noqa: E402

from drake_belief import BoxPart, ObjectSpec, ObjectType, OccupancyGrid, VoxelGrid, fuse  # noqa: E402
from drake_belief.hypotheses import sample_objects  # noqa: E402
from drake_belief.poses import pose_to_matrix  # noqa: E402
from drake_belief.systems.fusion_system import BeliefFusion  # noqa: E402
from drake_belief.systems.messages import ObjectBeliefMessage, OccupancyMessage  # noqa: E402

GRID = VoxelGrid((50, 20, 10), 0.02, (0.0, 0.0, 0.0))
CAR = (0.08, 0.05, 0.06)
SAMPLES = 2000


def train() -> ObjectSpec:
    one = ObjectType("one car", (BoxPart(CAR),))
    two = ObjectType("two cars", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.10, 0.0, 0.0, 0.0]))))
    return ObjectSpec("train", (one, two), (0.5, 0.5), initial_pose=(0.5, 0.2, 0.05, 0.0))


def belief(spec: ObjectSpec, x: float) -> ObjectBeliefMessage:
    covariance = np.diag([0.01, 0.01, 0.002, 0.1]) ** 2
    return ObjectBeliefMessage(
        specs=(spec,),
        type_probabilities=[np.array([0.4, 0.6])],
        means=[np.tile([x, 0.2, 0.05, 0.1], (2, 1))],
        covariances=[np.tile(covariance, (2, 1, 1))],
        num_detections=np.ones(1, dtype=np.int64),
    )


def occupancy(free_until: float) -> OccupancyGrid:
    """Evidence: observed free behind the engine up to x = free_until, occupied cells under the engine."""
    grid = OccupancyGrid(GRID, prior=0.3)
    centres = GRID.cell_centers()
    probabilities = np.full(GRID.shape, 0.3)
    observed = np.zeros(GRID.shape, dtype=bool)
    free = (centres[..., 0] < free_until) & (centres[..., 2] > 0.02)
    probabilities[free], observed[free] = 0.15, True
    hit = (np.abs(centres[..., 0] - 0.5) < 0.03) & (np.abs(centres[..., 1] - 0.2) < 0.02)
    probabilities[hit], observed[hit] = 0.9, True
    grid.set_probabilities(probabilities, observed)
    return grid


def median_ms(function, runs: int) -> tuple[float, float, float]:
    times = []
    for k in range(runs):
        start = time.perf_counter()
        function(k)
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times), min(times), max(times)


def report(what: str, measured: tuple[float, float, float], goal_ms: float, before: str = "") -> None:
    median, low, high = measured
    verdict = "met" if median <= goal_ms else f"missed by {median - goal_ms:.2f} ms ({median / goal_ms:.1f}x)"
    extra = f"; before Core v2: {before}" if before else ""
    print(
        f"{what:<58s} median {median:7.3f} ms (min {low:.3f}, max {high:.3f})  goal <= {goal_ms:g} ms: {verdict}{extra}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=50, help="timed runs of each case (at least 20; default 50)")
    args = parser.parse_args()
    runs = max(20, args.runs)
    spec = train()
    beliefs = [belief(spec, 0.5 + 0.001 * (k % 7)) for k in range(7)]
    grids = [occupancy(0.35 + 0.02 * (k % 2)) for k in range(2)]
    messages = [OccupancyMessage(g, np.zeros(GRID.shape, dtype=bool)) for g in grids]

    fusion = BeliefFusion([spec], GRID, num_samples=SAMPLES, seed=0)
    context = fusion.CreateDefaultContext()
    belief_port, occupancy_port = fusion.get_object_belief_input_port(), fusion.get_occupancy_input_port()
    outputs = (fusion.get_object_posterior_output_port(), fusion.get_occupancy_posterior_output_port())
    belief_port.FixValue(context, beliefs[0])
    occupancy_port.FixValue(context, messages[0])
    for port in outputs:  # warm-up: numba compiles (or loads its cache)
        port.Eval(context)
    sampled = fusion.EvalFusion(context).posterior.objects[0].belief
    print(
        f"grid {GRID.shape} = {GRID.num_cells} cells of {GRID.resolution} m; {sampled.num_hypotheses} hypotheses, "
        f"{sampled.footprint_indices.shape[0]} footprint entries; medians over {runs} runs"
    )

    fixed = {"belief": 0, "occupancy": 0}

    def object_belief_change(k: int) -> None:
        for port in outputs:
            port.Eval(context)

    def prepare_belief(k: int) -> None:
        fixed["belief"] = (fixed["belief"] + 1) % len(beliefs)
        belief_port.FixValue(context, beliefs[fixed["belief"]])

    def prepare_occupancy(k: int) -> None:
        fixed["occupancy"] = (fixed["occupancy"] + 1) % len(messages)
        occupancy_port.FixValue(context, messages[fixed["occupancy"]])

    def timed_after(prepare):
        times = []
        for k in range(runs):
            prepare(k)
            start = time.perf_counter()
            object_belief_change(k)
            times.append((time.perf_counter() - start) * 1e3)
        return statistics.median(times), min(times), max(times)

    report("BeliefFusion Eval after an object-belief change", timed_after(prepare_belief), 2.0, "87 ms")
    # As the belief stack's per-step update does: the state keeps the sample set the outputs used, so an
    # occupancy change re-fuses that set (re-weighed, checked still representative) instead of drawing one.
    scratch = context.Clone()
    fusion.CalcForcedUnrestrictedUpdate(context, scratch.get_mutable_state())
    context.get_mutable_abstract_state(0).set_value(scratch.get_abstract_state(0).get_value())
    report("BeliefFusion Eval after an occupancy change only", timed_after(prepare_occupancy), 1.0)

    hypotheses = sample_objects(
        [spec], beliefs[0].type_probabilities, beliefs[0].means, beliefs[0].covariances, GRID, SAMPLES, 0
    )
    lone = [hypotheses[0].belief]
    fuse(lone, grids[0])
    report("core fuse of the 4,000-hypothesis belief", median_ms(lambda k: fuse(lone, grids[k % 2]), runs), 1.0, "6 ms")
    # For scale (no goal): the pieces of an object-belief change.
    rng_seed = [0]

    def sample(k: int) -> None:
        rng_seed[0] += 1
        sample_objects(
            [spec], beliefs[0].type_probabilities, beliefs[0].means, beliefs[0].covariances, GRID, SAMPLES, rng_seed[0]
        )

    def fuse_and_cells(k: int) -> None:
        posterior = fuse(lone, grids[k % 2])
        assert posterior.occupancy.shape == GRID.shape
        posterior.type_overlap(0, 2)

    for what, function in (
        ("  of which: sampling + voxelising 4,000 poses", sample),
        ("  of which: fuse + cell maps (occupancy, per type)", fuse_and_cells),
    ):
        median, low, high = median_ms(function, runs)
        print(f"{what:<58s} median {median:7.3f} ms (min {low:.3f}, max {high:.3f})")


if __name__ == "__main__":
    main()
