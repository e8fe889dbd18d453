"""A cheap, deterministic stand-in for the train scenario, for the evaluation harness's tests.

The harness imports it by its ``module:attr`` name (``evaluation_scenes:fake_scene``):
in the test process this directory is on ``sys.path``; Ray workers get the file
through the runtime environment's ``py_modules`` (the harness's
``ray_runtime_env``), as a user ships a scenario module that is not installed.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

SPEC = "evaluation_scenes:fake_scene"
STRATEGIES = (
    "board",
    "sweep",
    "auto",
    "none",
    "explode",
    "die-once",
    "die",
    "slow",
    "noisy",
)  # the harness checks these
DIE_SEED_ENV = "DRAKE_BELIEF_TEST_DIE_SEED"
MARKS_ENV = "DRAKE_BELIEF_TEST_MARKS"


def fake_scene(*, cars, strategy, seed, camera_size, num_samples, verbose, robot_evidence=True):
    """P(one car) moves towards the truth at a rate drawn from the seed ("none" never moves).

    Test-only strategies: "explode" raises; "die-once" kills its own process the first time it runs the seed
    in $DRAKE_BELIEF_TEST_DIE_SEED (a mark file in $DRAKE_BELIEF_TEST_MARKS remembers it), "die" every time;
    "slow" sleeps 0.4 s; "noisy" logs an INFO line to pydrake's logger and three warnings of one kind to
    drake-belief's.
    """
    if strategy == "explode":
        raise RuntimeError(f"forced failure at seed {seed}")
    if strategy in ("die-once", "die") and str(seed) == os.environ.get(DIE_SEED_ENV):
        mark = Path(os.environ[MARKS_ENV]) / f"{strategy}-{seed}"
        if strategy == "die" or not mark.exists():
            mark.touch()
            os.kill(os.getpid(), signal.SIGKILL)
    if strategy == "slow":
        time.sleep(0.4)
    if strategy == "noisy":  # what the train scenario's libraries log: pydrake's INFO, drake-belief's warnings
        logging.getLogger("drake").info("Allocating contexts to support implicit context parallelism 16")
        for k in range(3):
            logging.getLogger("drake_belief.systems.object_filter").warning("rejected detection %d: gate", k)
    rng = np.random.default_rng([seed, len(strategy), num_samples, camera_size[0]])
    rate = 0.0 if strategy == "none" else rng.uniform(0.5, 3.0)
    if not robot_evidence and strategy == "sweep":  # the ablation: the sweep's evidence is ignored
        rate = 0.0
    times = [0.1 * k for k in range(1, 41)]
    p_truth = [0.5 + 0.5 * (1.0 - math.exp(-rate * max(0.0, t - 1.0))) for t in times]
    p_one = [p if cars == 1 else 1.0 - p for p in p_truth]
    return SimpleNamespace(
        times=times,
        p_one_car=p_one,
        p_one_car_final=p_one[-1],
        contact=bool(cars == 2 and strategy == "sweep"),
        chosen_action=None,
        simulated_seconds=times[-1],
        action_time=2.5,
        planning_seconds=0.25 if strategy == "sweep" else 0.0,
    )
