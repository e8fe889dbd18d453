"""The effective sample size of the train scenario's fused posteriors: the minimum over a run, per type.

Runs :func:`drake_belief.systems.scenes.train_run.run_train_scenario` for each
strategy, number of cars and seed, records every fusion the run reads (its
``TrainScenario.fusion_result``), and prints per run the minimum over the run of
ESS / num_samples of each type (Kish's ESS of the type's posterior weights,
:attr:`drake_belief.posterior.ObjectPosterior.type_effective_sample_sizes`),
over the fusions where the type holds at least ``--min-mass`` of the posterior
(a type the evidence ruled out has no posterior to represent), the same after
``--after`` seconds (the first fusion, before the filter has a detection, has
the prior's 5 cm Gaussian against a first camera frame), and the number of
distinct sample sets the run used (BeliefFusion's kept sets, ``SamplingOptions``).
Also per run: the minimum of each type's ESS / num_samples at the fusions
that drew a fresh set ("fresh"; kept sets are redrawn once their ESS falls
below ``SamplingOptions.redraw_ess_fraction``, so the all-fusion minimum sits
at or above that fraction by construction), the minimum pool ESS / num_samples
of the resampled sets (``PoseSampleSet.pool_effective_sample_sizes``: what the
estimate rests on), and the median and largest wall time of a redraw
(``draw_sample_set`` as BeliefFusion calls it; the first call of a process
includes compiling the kernels).

    python benchmarks/train_ess.py --strategies board,sweep --seeds 0-5 --cars 1,2
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_belief.systems import fusion_system
from drake_belief.systems.scenes import train_run


def _seeds(text: str) -> list[int]:
    if "-" in text:
        low, high = text.split("-")
        return list(range(int(low), int(high) + 1))
    return [int(v) for v in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strategies", default="board,sweep")
    parser.add_argument("--seeds", default="0-5")
    parser.add_argument("--cars", default="1,2")
    parser.add_argument("--camera", default="80x60")
    parser.add_argument("--num-samples", type=int, default=64)
    parser.add_argument("--min-mass", type=float, default=0.05)
    parser.add_argument(
        "--after",
        type=float,
        default=0.15,
        help="also the minimum over fusions after this time (s), once the filter has a detection",
    )
    args = parser.parse_args()
    width, height = (int(v) for v in args.camera.split("x"))
    records: list[tuple[float, np.ndarray, np.ndarray, bytes, np.ndarray]] = []
    redraws: list[float] = []
    original = train_run.TrainScenario.fusion_result
    original_draw = fusion_system.draw_sample_set

    def timed_draw(*args_, **kwargs):
        start_ = time.perf_counter()
        drawn = original_draw(*args_, **kwargs)
        redraws.append(time.perf_counter() - start_)
        return drawn

    def recording(self):
        result = original(self)
        posterior = result.posterior.objects[0]
        masses = np.bincount(posterior.belief.types, weights=posterior.probabilities, minlength=2)
        sets = self.stack.fusion.get_sample_sets(self.stack.fusion.GetMyContextFromRoot(self.context))
        key = sets[0].draws.tobytes() if sets and sets[0] is not None else b""
        pool = getattr(sets[0], "pool_effective_sample_sizes", np.full(2, np.nan)) if sets and sets[0] else None
        records.append((float(self.context.get_time()), masses, posterior.type_effective_sample_sizes, key, pool))
        return result

    train_run.TrainScenario.fusion_result = recording
    fusion_system.draw_sample_set = timed_draw
    overall, late, fresh_all, pool_all, redraw_all = [], [], [], [], []
    print(
        f"strategy cars seed  P(one)  min ESS/N one_car two_cars: all fusions | after {args.after} s | fresh sets"
        " | pool   sets  redraw ms (median, max)  wall"
    )
    for strategy in args.strategies.split(","):
        for cars in (int(v) for v in args.cars.split(",")):
            for seed in _seeds(args.seeds):
                records.clear()
                redraws.clear()
                start = time.perf_counter()
                result = train_run.run_train_scenario(
                    cars=cars,
                    strategy=strategy,
                    seed=seed,
                    camera_size=(width, height),
                    num_samples=args.num_samples,
                    verbose=False,
                )
                wall = time.perf_counter() - start
                minima, later, fresh, pools = [], [], [], []
                for t in range(2):
                    values = []
                    for r, (time_, mass, ess, key, pool) in enumerate(records):
                        if mass[t] >= args.min_mass:
                            new = r == 0 or key != records[r - 1][3]
                            values.append((time_, ess[t] / args.num_samples, new, pool[t] / args.num_samples))
                    minima.append(min((v[1] for v in values), default=float("nan")))
                    later.append(min((v[1] for v in values if v[0] > args.after), default=float("nan")))
                    fresh.append(min((v[1] for v in values if v[2]), default=float("nan")))
                    pooled = [v[3] for v in values if v[2] and v[3] == v[3]]
                    pools.append(min(pooled, default=float("nan")))
                for sink, found in ((overall, minima), (late, later), (fresh_all, fresh), (pool_all, pools)):
                    sink.extend(v for v in found if v == v)
                redraw_all.extend(redraws)
                sets = len({record[3] for record in records})
                times_ms = 1000 * np.array(redraws or [np.nan])
                print(
                    f"{strategy:8s} {cars:4d} {seed:4d}  {result.p_one_car_final:6.3f}  "
                    f"{minima[0]:6.3f} {minima[1]:6.3f} | {later[0]:6.3f} {later[1]:6.3f} | "
                    f"{fresh[0]:6.3f} {fresh[1]:6.3f} | {pools[0]:6.1f} {pools[1]:6.1f}  {sets:4d}  "
                    f"{np.median(times_ms):6.0f} {times_ms.max():6.0f}  {wall:4.0f}s",
                    flush=True,
                )
    if overall:
        print(f"minimum over every run and type: {min(overall):.3f}; after {args.after} s: {min(late):.3f} (goal 0.25)")
        print(f"median over runs and types of the minimum after {args.after} s: {np.median(late):.3f}")
        print(
            f"minimum over fresh sets: {min(fresh_all):.3f}; "
            f"minimum pool ESS / N: {min(pool_all, default=float('nan')):.1f}"
        )
        times = 1000 * np.array(redraw_all)
        print(
            f"redraws: {times.shape[0]}, median {np.median(times):.0f} ms, "
            f"90th percentile {np.percentile(times, 90):.0f} ms"
        )


if __name__ == "__main__":
    main()
