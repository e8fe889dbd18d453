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

    python benchmarks/train_ess.py --strategies board,sweep --seeds 0-5 --cars 1,2
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drake_belief.systems.scenes import train_run

GOAL = 0.25  # the least ESS / num_samples of a type holding at least --min-mass, after the first detection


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
    records: list[tuple[float, np.ndarray, np.ndarray, bytes]] = []
    original = train_run.TrainScenario.fusion_result

    def recording(self):
        result = original(self)
        posterior = result.posterior.objects[0]
        masses = np.bincount(posterior.belief.types, weights=posterior.probabilities, minlength=2)
        sets = self.stack.fusion.get_sample_sets(self.stack.fusion.GetMyContextFromRoot(self.context))
        key = sets[0].draws.tobytes() if sets and sets[0] is not None else b""
        records.append((float(self.context.get_time()), masses, posterior.type_effective_sample_sizes, key))
        return result

    train_run.TrainScenario.fusion_result = recording
    overall = []
    late = []
    print(f"strategy cars seed  P(one)  min ESS/N one_car, two_cars (all fusions)  (after {args.after} s)  sets  wall")
    for strategy in args.strategies.split(","):
        for cars in (int(v) for v in args.cars.split(",")):
            for seed in _seeds(args.seeds):
                records.clear()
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
                minima, later = [], []
                for t in range(2):
                    values = [
                        (time_, ess[t] / args.num_samples)
                        for time_, mass, ess, _ in records
                        if mass[t] >= args.min_mass
                    ]
                    minima.append(min(v for _, v in values) if values else float("nan"))
                    after = [v for time_, v in values if time_ > args.after]
                    later.append(min(after) if after else float("nan"))
                overall.extend(v for v in minima if v == v)
                late.extend(v for v in later if v == v)
                sets = len({key for *_, key in records})
                print(
                    f"{strategy:8s} {cars:4d} {seed:4d}  {result.p_one_car_final:6.3f}  "
                    f"{minima[0]:6.3f} {minima[1]:6.3f}{'':30s}{later[0]:6.3f} {later[1]:6.3f}"
                    f"  {sets:4d}  {wall:4.0f}s",
                    flush=True,
                )
    if overall:
        print(f"minimum over every run and type: {min(overall):.4f}; after {args.after} s: {min(late):.4f}")
        print(f"median over runs and types of the minimum after {args.after} s: {np.median(late):.3f}")
        reached = sum(v >= GOAL for v in late)
        verdict = "met" if reached == len(late) else f"missed by {GOAL - min(late):.4f} in {len(late) - reached}"
        print(
            f"runs and types whose minimum after {args.after} s is at least {GOAL}: {reached} of {len(late)}: "
            f"goal {verdict}"
        )


if __name__ == "__main__":
    main()
