"""Evaluate information-gathering strategies over many random toy-train scenes, in-process or on Ray.

Each scene is the toy-train scenario of ``train_demo.py``: the train's pose
(and with it where the board stands: its edge is on the camera's line of sight
through the engine), the camera's noise and the fusion's samples are drawn from
the scene's seed, and its truth (one car or two) from the run's seed and the
scene's index. Every scene runs once per strategy, so the strategies are
compared on the same scenes. Scene ``i``'s seed is derived from ``--seed S`` and
``i`` (:func:`scene_seed`); the summary gives the command that reruns any scene
alone with the same numbers::

    python examples/train_demo.py --seed SEED --cars CARS --strategy STRATEGY --camera-size W H

The scenes run as Ray tasks (``pip install 'drake-belief[cluster]'``): on a
local cluster of ``--workers`` CPUs by default, or on an existing cluster with
``--address`` (every node needs drake-belief installed and this repository at
the same path). ``--workers 1`` without ``--address`` runs them in this process,
without Ray, and gives the same rows.

The rows stream into ``--out``/``results.jsonl`` (JSON lines, one row per scene
and strategy, flushed as each arrives), so an interrupted run keeps what it
finished and ``--resume`` runs only what is missing. At the end the table per
strategy is printed and ``summary.md``, ``summary.json`` and ``summary.png``
are written into ``--out``. A row's columns:

- ``seed``, ``truth_cars``, ``strategy``, ``index`` (the scene's index);
- ``correct``: the final P(truth) >= ``--threshold`` (0.95): the question was
  settled, and settled right;
- ``final_p_truth``: P(truth) at the end;
- ``time_to_decision``: simulated seconds from the start until P(truth) reached
  the threshold for good (it stays there to the end), or null;
- ``action_time``: simulated seconds the action took (the board's slide, the
  sweep with its withdrawal, or the look), from its start to its end;
- ``contacts``: the robot's contacts with the scene (0 or 1);
- ``chosen_action``: what ``auto`` chose (null for the others);
- ``wall_time``: wall-clock seconds of the scene on its worker;
- ``error``: null, or the exception (type and message) for a scene that
  failed; a scene whose worker died is retried once, then recorded with its
  error too.

The scene settings are flags: ``--camera-size`` (default 160 120, as the demo)
and ``--num-samples`` (default 64, as the demo, whose command line has no flag
for it: the rerun command gives the same numbers only at 64). A cheaper camera
is a poorer one: at 80 60 the board and the look cost half as much (about 1 s
instead of 2 s a scene here; the sweep's and auto's 20-40 s are planning and do
not change), but 2 of 200 two-car scenes stayed unsettled after the board
(P(truth) 0.92 and 0.71) that 160 120 settles (0.99).

Example:
    python examples/evaluate_strategies.py --scenes 200 --strategies board,sweep,auto,none --workers 2 --out eval
    python examples/evaluate_strategies.py --scenes 200 --out eval --resume      # finish an interrupted run
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import signal
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parent
sys.path.insert(0, str(EXAMPLES))  # train_demo and its siblings, when imported from elsewhere

from drake_belief.errors import InvalidParameterError  # noqa: E402

DEFAULT_SCENE_FUNCTION = "train_demo:run"
DEFAULT_STRATEGIES = ("board", "sweep", "auto", "none")
RESULTS_FILE = "results.jsonl"
SETTINGS_FILE = "run.json"
COLUMNS = (
    "seed",
    "truth_cars",
    "strategy",
    "index",
    "correct",
    "final_p_truth",
    "time_to_decision",
    "action_time",
    "contacts",
    "chosen_action",
    "wall_time",
    "error",
)
SEED_SALT = 0x65766131  # scene seeds differ from other uses of the same base seed
MAX_SEED = 2**31 - 1
Z_95 = 1.959963984540054  # the standard normal's 97.5% quantile
# One thread per scene: a worker is one CPU, and the numbers must not depend on the machine's thread count.
SINGLE_THREADED = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "DRAKE_NUM_THREADS": "1",
}


# -- scenes ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scene:
    """One random scene: its index in the run, its seed and the true number of cars."""

    index: int
    seed: int
    truth_cars: int


@dataclass(frozen=True)
class Task:
    """One scene under one strategy, with the scene settings (what a worker needs)."""

    scene: Scene
    strategy: str
    scene_function: str
    camera_size: tuple[int, int]
    num_samples: int
    threshold: float


def scene_seed(base_seed: int, index: int) -> int:
    """The seed of scene ``index`` of a run with ``--seed base_seed``: in [1, 2^31 - 1], never 0 (the nominal pose)."""
    state = np.random.SeedSequence([SEED_SALT, int(base_seed), int(index)]).generate_state(1)
    return int(state[0]) % MAX_SEED + 1


def make_scenes(count: int, base_seed: int, cars: Sequence[int]) -> list[Scene]:
    """Scenes 0..count-1: seeds from :func:`scene_seed`, truths drawn uniformly from ``cars`` (by the same seeds)."""
    scenes = []
    for index in range(count):
        seed = scene_seed(base_seed, index)
        truth = cars[int(np.random.default_rng([SEED_SALT, seed]).integers(len(cars)))]
        scenes.append(Scene(index, seed, int(truth)))
    return scenes


def resolve_scene_function(spec: str) -> Callable:
    """``module:attr`` -> the callable (the module importable from ``sys.path``, which has ``examples/``)."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise InvalidParameterError(f"scene_function must be 'module:attr', got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise InvalidParameterError(f"scene_function {spec!r}: cannot import {module_name!r} ({error})") from error
    function = getattr(module, attr, None)
    if not callable(function):
        raise InvalidParameterError(f"scene_function {spec!r}: {module_name} has no callable {attr!r}")
    return function


def p_truth_series(result, truth_cars: int) -> list[float]:
    """P(the true number of cars) at every filter step of a scene's result."""
    return [float(p) if truth_cars == 1 else 1.0 - float(p) for p in result.p_one_car]


def time_to_decision(times: Sequence[float], p_truth: Sequence[float], threshold: float) -> float | None:
    """The first time from which P(truth) stays >= threshold to the end (None if it ends below)."""
    decided = None
    for t, p in zip(times, p_truth):
        if p >= threshold:
            if decided is None:
                decided = float(t)
        else:
            decided = None
    return decided


def action_time(result, module) -> float | None:
    """Simulated seconds of the action: the result's ``action_time``, else from the scenario's timeline."""
    if getattr(result, "action_time", None) is not None:
        return float(result.action_time)
    look_until, settle = getattr(module, "LOOK_UNTIL", None), getattr(module, "SETTLE", None)
    if look_until is None or settle is None:
        return None
    return float(result.simulated_seconds) - float(look_until) - float(settle)


def error_row(task: Task, error: str, wall_time: float | None = None) -> dict:
    """The row of a scene that failed."""
    return {
        "seed": task.scene.seed,
        "truth_cars": task.scene.truth_cars,
        "strategy": task.strategy,
        "index": task.scene.index,
        "correct": None,
        "final_p_truth": None,
        "time_to_decision": None,
        "action_time": None,
        "contacts": None,
        "chosen_action": None,
        "wall_time": wall_time,
        "error": error,
    }


def run_task(task: Task) -> dict:
    """Runs one scene under one strategy and gives its row; an exception becomes the row's ``error``."""
    start = time.perf_counter()
    try:
        function = resolve_scene_function(task.scene_function)
        module = sys.modules[function.__module__]
        result = function(
            cars=task.scene.truth_cars,
            strategy=task.strategy,
            seed=task.scene.seed,
            camera_size=tuple(task.camera_size),
            num_samples=task.num_samples,
            verbose=False,
        )
        p_truth = p_truth_series(result, task.scene.truth_cars)
        final = float(result.p_one_car_final) if task.scene.truth_cars == 1 else 1.0 - float(result.p_one_car_final)
        row = {
            "seed": task.scene.seed,
            "truth_cars": task.scene.truth_cars,
            "strategy": task.strategy,
            "index": task.scene.index,
            "correct": bool(final >= task.threshold),
            "final_p_truth": final,
            "time_to_decision": time_to_decision(result.times, p_truth, task.threshold),
            "action_time": action_time(result, module),
            "contacts": int(bool(result.contact)),
            "chosen_action": result.chosen_action,
            "wall_time": None,
            "error": None,
        }
    except Exception as error:  # a scene that fails is a row, and the run goes on
        row = error_row(task, f"{type(error).__name__}: {error}")
    row["wall_time"] = time.perf_counter() - start
    return row


# -- the results file --------------------------------------------------------------------------------------
def read_rows(path: Path) -> list[dict]:
    """The rows of a results file; a last line cut short (the run was killed while writing it) is dropped."""
    if not path.exists():
        return []
    rows = []
    lines = path.read_text().splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as error:
            if number == len(lines):
                break
            raise InvalidParameterError(f"{path}: line {number} is not a JSON row ({error})") from error
    return rows


def rewrite_complete_rows(path: Path, rows: list[dict]) -> None:
    """Rewrites the file with complete rows only (drops a line cut short), before appending to it."""
    text = "".join(json.dumps(row) + "\n" for row in rows)
    if path.read_text() != text:
        path.write_text(text)


def dedupe(rows: Iterable[dict]) -> list[dict]:
    """One row per (seed, strategy): a successful row over a failed one, else the last; in first-seen order."""
    chosen: dict[tuple[int, str], dict] = {}
    for row in rows:
        key = (row["seed"], row["strategy"])
        if key not in chosen or chosen[key]["error"] is not None or row["error"] is None:
            chosen[key] = row
    return list(chosen.values())


# -- the statistics ----------------------------------------------------------------------------------------
def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ((nan, nan) for no trials)."""
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low, high = max(0.0, centre - half), min(1.0, centre + half)
    return min(low, p), max(high, p)  # rounding must not put the proportion outside


@dataclass
class StrategySummary:
    """The table's row for one strategy (failed scenes are counted in ``failures``, not in the rates)."""

    strategy: str
    rows: int
    failures: int
    scenes: int  # rows that ran to the end
    correct: int
    success_rate: float | None
    success_low: float | None
    success_high: float | None
    decided: int
    median_time_to_decision: float | None
    median_action_time: float | None
    contacts: int
    contact_rate: float | None
    median_wall_time: float | None


def summarize(rows: Sequence[dict], strategies: Sequence[str]) -> list[StrategySummary]:
    """The table per strategy, from deduplicated rows (see :func:`dedupe`)."""
    table = []
    for strategy in strategies:
        mine = [row for row in rows if row["strategy"] == strategy]
        good = [row for row in mine if row["error"] is None]
        correct = sum(1 for row in good if row["correct"])
        low, high = wilson_interval(correct, len(good))
        decisions = [row["time_to_decision"] for row in good if row["time_to_decision"] is not None]
        actions = [row["action_time"] for row in good if row["action_time"] is not None]
        contacts = sum(1 for row in good if row["contacts"])
        walls = [row["wall_time"] for row in mine if row["wall_time"] is not None]
        table.append(
            StrategySummary(
                strategy=strategy,
                rows=len(mine),
                failures=len(mine) - len(good),
                scenes=len(good),
                correct=correct,
                success_rate=correct / len(good) if good else None,
                success_low=None if math.isnan(low) else low,
                success_high=None if math.isnan(high) else high,
                decided=len(decisions),
                median_time_to_decision=statistics.median(decisions) if decisions else None,
                median_action_time=statistics.median(actions) if actions else None,
                contacts=contacts,
                contact_rate=contacts / len(good) if good else None,
                median_wall_time=statistics.median(walls) if walls else None,
            )
        )
    return table


def _number(value: float | None, spec: str = ".2f", suffix: str = "") -> str:
    return "-" if value is None else f"{value:{spec}}{suffix}"


def format_table(table: Sequence[StrategySummary]) -> str:
    """The table as Markdown (also readable as plain text)."""
    lines = [
        "| strategy | scenes | correct | success rate (95% CI) | median time to decision | "
        "median action time | contact rate | failures | median wall time |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for s in table:
        rate = (
            "-"
            if s.success_rate is None
            else f"{100 * s.success_rate:.1f}% ({100 * s.success_low:.1f}-{100 * s.success_high:.1f}%)"
        )
        decided = f"{_number(s.median_time_to_decision, '.1f', ' s')} ({s.decided} decided)"
        contact = "-" if s.contact_rate is None else f"{100 * s.contact_rate:.1f}% ({s.contacts})"
        lines.append(
            f"| {s.strategy} | {s.scenes} | {s.correct} | {rate} | {decided} | "
            f"{_number(s.median_action_time, '.1f', ' s')} | {contact} | {s.failures} | "
            f"{_number(s.median_wall_time, '.2f', ' s')} |"
        )
    return "\n".join(lines)


def write_plot(path: Path, table: Sequence[StrategySummary], rows: Sequence[dict]) -> Path:
    """Success rate (with its 95% interval) and time to decision per strategy, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [s.strategy for s in table]
    labels = [f"{s.strategy}\n({s.scenes} scenes)" for s in table]
    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6), dpi=110)
    rates = [100 * (s.success_rate or 0.0) for s in table]
    lows = [max(0.0, 100 * ((s.success_rate or 0.0) - (s.success_low or 0.0))) for s in table]
    highs = [max(0.0, 100 * ((s.success_high or 0.0) - (s.success_rate or 0.0))) for s in table]
    left.bar(range(len(names)), rates, yerr=[lows, highs], capsize=4, color="#4c72b0")
    left.set_xticks(range(len(names)), labels)
    left.set_ylim(0, 105)
    left.set_ylabel("success rate (%), 95% interval")
    left.set_title("settled correctly")
    times = [
        [
            row["time_to_decision"]
            for row in rows
            if row["strategy"] == name and row["error"] is None and row["time_to_decision"] is not None
        ]
        for name in names
    ]
    positions = [i for i, values in enumerate(times) if values]
    if positions:
        right.boxplot([times[i] for i in positions], positions=positions, widths=0.5)
    right.set_xticks(range(len(names)), labels)
    right.set_xlim(-0.5, len(names) - 0.5)
    right.set_ylabel("simulated seconds")
    right.set_title("time to decision (decided scenes)")
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path


# -- progress ----------------------------------------------------------------------------------------------
def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    """A progress bar on a stream: rows done, failed, elapsed, estimated remaining.

    On a terminal it redraws one line; otherwise it writes a line at most every
    ``every`` seconds and at the end.
    """

    def __init__(self, total: int, stream=None, *, every: float = 10.0, width: int = 30):
        self.total, self.done, self.failed = total, 0, 0
        self.stream = sys.stderr if stream is None else stream
        self.every, self.width = every, width
        self.start = time.perf_counter()
        self.last = -math.inf
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        eta = "?" if self.done == 0 else _clock(elapsed / self.done * (self.total - self.done))
        filled = self.width if self.total == 0 else int(self.width * self.done / self.total)
        return (
            f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} done, "
            f"{self.failed} failed, elapsed {_clock(elapsed)}, remaining {eta}"
        )

    def update(self, row: dict | None = None) -> None:
        if row is not None:
            self.done += 1
            self.failed += row["error"] is not None
        now = time.perf_counter()
        if self.tty:
            self.stream.write("\r" + self.line())
        elif now - self.last >= self.every or self.done == self.total:
            self.stream.write(self.line() + "\n")
            self.last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


# -- running -----------------------------------------------------------------------------------------------
def _run_in_process(tasks: Sequence[Task], on_row: Callable[[dict], None]) -> None:
    for task in tasks:
        on_row(run_task(task))


def _run_on_ray(tasks: Sequence[Task], on_row: Callable[[dict], None], *, workers: int, address: str | None) -> float:
    """Runs the tasks as Ray tasks (a worker that dies is retried once); gives the seconds ``ray.init`` took."""
    try:
        import ray
        from ray.exceptions import RayError
    except ImportError as error:
        raise InvalidParameterError(
            f"--workers {workers} or --address needs Ray: pip install "
            f"'drake-belief[cluster]' (or --workers 1 to run in this process)"
        ) from error
    # The workers import this module and the scene function's module: give them this process's path.
    python_path = os.pathsep.join([str(EXAMPLES)] + [p for p in sys.path if p])
    runtime_env = {"env_vars": {"PYTHONPATH": python_path, **SINGLE_THREADED}}
    start = time.perf_counter()
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                runtime_env=runtime_env,
                configure_logging=True,
                logging_level="warning",
            )
        else:
            ray.init(address=address, log_to_driver=False, runtime_env=runtime_env, logging_level="warning")
    init_seconds = time.perf_counter() - start
    try:
        remote = ray.remote(num_cpus=1, max_retries=1)(run_task)
        pending = {remote.remote(task): task for task in tasks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)  # a timeout: Ctrl-C is seen
            for ref in done:
                task = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except RayError as error:  # the worker died twice (or the cluster lost it)
                    first = str(error).strip().splitlines()[0] if str(error).strip() else ""
                    row = error_row(task, f"{type(error).__name__} (retried once): {first}")
                on_row(row)
    finally:
        if started_here:
            ray.shutdown()
    return init_seconds


@dataclass
class Evaluation:
    """What :func:`evaluate` did: the deduplicated rows, the table, the files, the times."""

    rows: list[dict]
    table: list[StrategySummary]
    new_rows: int
    skipped: int
    wall_seconds: float
    ray_init_seconds: float | None
    results_path: Path
    summary_path: Path
    plot_path: Path | None


def _settings(**kwargs) -> dict:
    return {key: list(value) if isinstance(value, tuple) else value for key, value in kwargs.items()}


def check_arguments(
    scenes: int,
    strategies: Sequence[str],
    cars: Sequence[int],
    workers: int,
    seed: int,
    camera_size: Sequence[int],
    num_samples: int,
    threshold: float,
    stop_after: int | None,
) -> None:
    """Raises InvalidParameterError naming the first bad argument."""

    def integer(value) -> bool:
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)

    if not integer(scenes) or scenes < 1:
        raise InvalidParameterError(f"scenes must be a positive integer, got {scenes!r}")
    if not strategies or len(set(strategies)) != len(strategies):
        raise InvalidParameterError(f"strategies must be distinct and not empty, got {list(strategies)!r}")
    if not cars or any(c not in (1, 2) for c in cars) or len(set(cars)) != len(cars):
        raise InvalidParameterError(f"cars must be distinct numbers of cars out of 1 and 2, got {list(cars)!r}")
    if not integer(workers) or workers < 1:
        raise InvalidParameterError(f"workers must be a positive integer, got {workers!r}")
    if not integer(seed) or seed < 0:
        raise InvalidParameterError(f"seed must be a non-negative integer, got {seed!r}")
    if len(camera_size) != 2 or not all(integer(v) and v >= 8 for v in camera_size):
        raise InvalidParameterError(f"camera_size must be two integers >= 8 (W, H), got {list(camera_size)!r}")
    if not integer(num_samples) or num_samples < 1:
        raise InvalidParameterError(f"num_samples must be a positive integer, got {num_samples!r}")
    if not (isinstance(threshold, (int, float)) and 0.5 < threshold < 1.0):
        raise InvalidParameterError(f"threshold must be in (0.5, 1), got {threshold!r}")
    if stop_after is not None and (not integer(stop_after) or stop_after < 0):
        raise InvalidParameterError(f"stop_after must be a non-negative integer, got {stop_after!r}")


def evaluate(
    *,
    scenes: int,
    strategies: Sequence[str] = DEFAULT_STRATEGIES,
    cars: Sequence[int] = (1, 2),
    workers: int = 1,
    address: str | None = None,
    out: str | Path = "evaluation",
    seed: int = 0,
    resume: bool = False,
    camera_size: Sequence[int] = (160, 120),
    num_samples: int = 64,
    threshold: float = 0.95,
    scene_function: str = DEFAULT_SCENE_FUNCTION,
    stop_after: int | None = None,
    retry_failed: bool = False,
    progress_stream=None,
    plot: bool = True,
) -> Evaluation:
    """Runs every scene under every strategy and writes the rows, the summary and the plot into ``out``.

    Args:
        scenes: how many random scenes (each runs once per strategy).
        strategies: the scene function's strategies to compare.
        cars: the truths to draw from (uniformly, by the scene's seed).
        workers: 1 runs in this process without Ray (unless ``address``); K > 1 runs Ray tasks on a local
            cluster of K CPUs.
        address: join this Ray cluster (e.g. "auto" or "ray://head:10001") instead of starting one; its CPUs
            are used (``workers`` then does not matter).
        out: the directory for ``results.jsonl``, ``run.json``, ``summary.md``, ``summary.json``, ``summary.png``.
        seed: the run's seed S; scene i's seed is ``scene_seed(S, i)``.
        resume: append to an existing run in ``out`` (same settings), running only the missing rows.
        camera_size: the camera's (W, H) pixels in each scene.
        num_samples: fusion's pose samples per type in each scene.
        threshold: P(truth) that counts as settled.
        scene_function: ``module:attr`` of the scenario's ``run`` (the default: ``train_demo:run``); it takes
            ``cars, strategy, seed, camera_size, num_samples, verbose`` as keywords and gives a result with
            ``times, p_one_car, p_one_car_final, contact, chosen_action, simulated_seconds``.
        stop_after: stop after this many new rows, as an interruption would (for budgeted runs and tests).
        retry_failed: with ``resume``, run the rows that failed again too (the table keeps one row per scene and
            strategy: the successful one).
        progress_stream: where the progress bar goes (stderr by default).
        plot: write ``summary.png`` (needs matplotlib).

    Raises:
        InvalidParameterError: a bad argument, a scene function that cannot be imported, a strategy it does
            not know, an existing run in ``out`` without ``resume`` or with other settings (all before any
            scene runs).
    """
    strategies, cars = tuple(strategies), tuple(int(c) if isinstance(c, (int, np.integer)) else c for c in cars)
    camera_size = tuple(camera_size)
    check_arguments(scenes, strategies, cars, workers, seed, camera_size, num_samples, threshold, stop_after)
    function = resolve_scene_function(scene_function)
    known = getattr(sys.modules[function.__module__], "STRATEGIES", None)
    for strategy in strategies:
        if known is not None and strategy not in known:
            raise InvalidParameterError(f"strategy {strategy!r} is not one of {scene_function}'s {tuple(known)}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"out {str(out)!r} exists and is not a directory")
    results_path, settings_path = out / RESULTS_FILE, out / SETTINGS_FILE
    settings = _settings(
        seed=seed,
        cars=cars,
        camera_size=camera_size,
        num_samples=num_samples,
        threshold=threshold,
        scene_function=scene_function,
    )
    existing: list[dict] = []
    if results_path.exists() and results_path.stat().st_size > 0:
        if not resume:
            raise InvalidParameterError(
                f"out {str(out)!r} holds a run ({RESULTS_FILE}): pass resume (--resume) to finish it, or another out"
            )
        if settings_path.exists():
            previous = json.loads(settings_path.read_text())
            different = {
                key: (previous.get(key), value) for key, value in settings.items() if previous.get(key) != value
            }
            if different:
                raise InvalidParameterError(
                    f"resume: the run in {str(out)!r} has other settings (theirs, these): {different}"
                )
        existing = read_rows(results_path)

    out.mkdir(parents=True, exist_ok=True)
    settings_path.write_text(json.dumps(settings, indent=1) + "\n")
    if existing:
        rewrite_complete_rows(results_path, existing)
    done = {(row["seed"], row["strategy"]) for row in existing if not (retry_failed and row["error"] is not None)}
    all_scenes = make_scenes(scenes, seed, cars)
    tasks = [
        Task(scene, strategy, scene_function, camera_size, num_samples, float(threshold))
        for scene in all_scenes
        for strategy in strategies
        if (scene.seed, strategy) not in done
    ]
    skipped = len(all_scenes) * len(strategies) - len(tasks)
    if stop_after is not None:
        tasks = tasks[:stop_after]

    progress = Progress(len(tasks), progress_stream)
    new_rows = 0
    start = time.perf_counter()
    ray_init = None
    with results_path.open("a") as results:

        def on_row(row: dict) -> None:
            nonlocal new_rows
            results.write(json.dumps({key: row[key] for key in COLUMNS}) + "\n")
            results.flush()
            new_rows += 1
            progress.update(row)

        progress.update()
        try:
            if (workers == 1 and address is None) or not tasks:
                _run_in_process(tasks, on_row)
            else:
                ray_init = _run_on_ray(tasks, on_row, workers=workers, address=address)
        finally:
            progress.close()
    wall = time.perf_counter() - start

    wanted = {(scene.seed, strategy) for scene in all_scenes for strategy in strategies}
    rows = [row for row in dedupe(read_rows(results_path)) if (row["seed"], row["strategy"]) in wanted]
    table = summarize(rows, strategies)
    summary_path = write_summary(
        out,
        table,
        rows,
        settings,
        scenes=scenes,
        strategies=strategies,
        wall_seconds=wall,
        workers=workers,
        address=address,
        new_rows=new_rows,
    )
    plot_path = write_plot(out / "summary.png", table, rows) if plot and rows else None
    return Evaluation(rows, table, new_rows, skipped, wall, ray_init, results_path, summary_path, plot_path)


def rerun_command(row: dict, camera_size: Sequence[int]) -> str:
    """The command that reruns a row's scene alone (the same numbers at the default ``num_samples``)."""
    return (
        f"python examples/train_demo.py --seed {row['seed']} --cars {row['truth_cars']} "
        f"--strategy {row['strategy']} --camera-size {camera_size[0]} {camera_size[1]}"
    )


def write_summary(
    out: Path,
    table: Sequence[StrategySummary],
    rows: Sequence[dict],
    settings: dict,
    *,
    scenes: int,
    strategies: Sequence[str],
    wall_seconds: float,
    workers: int,
    address: str | None,
    new_rows: int,
) -> Path:
    """Writes ``summary.md`` (the table, the settings, the failures with their rerun commands) and ``summary.json``."""
    failed = [row for row in rows if row["error"] is not None]
    where = (
        f"Ray cluster at {address}"
        if address
        else (f"{workers} local Ray workers" if workers > 1 else "in-process (1 worker, no Ray)")
    )
    truths = {cars: len({row["seed"] for row in rows if row["truth_cars"] == cars}) for cars in settings["cars"]}
    lines = [f"# Strategy evaluation: {scenes} scenes x {len(strategies)} strategies", "", format_table(table), ""]
    missing = [f"{s.strategy} {s.rows}/{scenes}" for s in table if s.rows < scenes]
    if missing:
        lines += ["**Incomplete** (rows present of scenes; finish with `--resume`): " + ", ".join(missing), ""]
    lines += [
        f"- rows: {len(rows)} ({len(failed)} failed); truths: "
        + ", ".join(f"{cars} car{'s' if cars == 2 else ''}: {n} scenes" for cars, n in truths.items()),
        f"- settings: seed {settings['seed']}, camera {settings['camera_size'][0]}x{settings['camera_size'][1]}, "
        f"{settings['num_samples']} samples per type, settled at P(truth) >= {settings['threshold']}, "
        f"scene function {settings['scene_function']}",
        f"- this invocation: {new_rows} new rows, {where}, {wall_seconds:.1f} s wall",
        "- success rate: scenes that ended with P(truth) >= the threshold, of those that ran to the end; "
        "95% Wilson interval; time to decision: simulated seconds until P(truth) reached the threshold "
        "for good",
        "",
    ]
    if failed:
        lines += ["## Failures", ""]
        for row in failed:
            lines.append(
                f"- seed {row['seed']} ({row['truth_cars']} cars, {row['strategy']}): {row['error']} "
                f"- rerun: `{rerun_command(row, settings['camera_size'])}`"
            )
        lines.append("")
    path = out / "summary.md"
    path.write_text("\n".join(lines))
    (out / "summary.json").write_text(
        json.dumps(
            {
                "settings": settings,
                "scenes": scenes,
                "strategies": list(strategies),
                "rows": len(rows),
                "failed": len(failed),
                "new_rows": new_rows,
                "wall_seconds": wall_seconds,
                "table": [asdict(s) for s in table],
            },
            indent=1,
        )
        + "\n"
    )
    return path


# -- the command line --------------------------------------------------------------------------------------
def _list(kind: Callable, name: str) -> Callable[[str], tuple]:
    def parse(text: str) -> tuple:
        try:
            return tuple(kind(part) for part in text.split(",") if part)
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"{name}: a comma-separated list, got {text!r}") from error

    return parse


def main(argv: Sequence[str] | None = None) -> Evaluation:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, required=True, help="how many random scenes")
    parser.add_argument(
        "--strategies",
        type=_list(str, "--strategies"),
        default=DEFAULT_STRATEGIES,
        help="comma-separated (default: board,sweep,auto,none)",
    )
    parser.add_argument(
        "--cars",
        type=_list(int, "--cars"),
        default=(1, 2),
        help="the truths to draw from, comma-separated (default: 1,2: half each)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="1: in this process, without Ray; K: a local Ray cluster of K CPUs (default: 1)",
    )
    parser.add_argument("--address", default=None, help="join this Ray cluster instead (e.g. auto)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("evaluation"),
        metavar="DIR",
        help="results.jsonl, summary.md, summary.png go there (default: evaluation)",
    )
    parser.add_argument("--seed", type=int, default=0, help="the run's seed S (default: 0)")
    parser.add_argument("--resume", action="store_true", help="finish the run in --out: skip its rows")
    parser.add_argument(
        "--camera-size",
        type=int,
        nargs=2,
        default=(160, 120),
        metavar=("W", "H"),
        help="camera pixels per scene (default: 160 120, as the demo)",
    )
    parser.add_argument("--num-samples", type=int, default=64, help="fusion's samples per type (default: 64)")
    parser.add_argument("--threshold", type=float, default=0.95, help="P(truth) that settles it (default: 0.95)")
    parser.add_argument(
        "--scene-function",
        default=DEFAULT_SCENE_FUNCTION,
        metavar="MODULE:ATTR",
        help=f"the scenario's run function (default: {DEFAULT_SCENE_FUNCTION})",
    )
    parser.add_argument(
        "--stop-after",
        type=int,
        default=None,
        metavar="ROWS",
        help="stop after this many new rows (finish later with --resume)",
    )
    parser.add_argument("--retry-failed", action="store_true", help="with --resume: run the failed rows again")
    parser.add_argument("--no-plot", action="store_true", help="do not write summary.png")
    args = parser.parse_args(argv)
    try:
        evaluation = evaluate(
            scenes=args.scenes,
            strategies=args.strategies,
            cars=args.cars,
            workers=args.workers,
            address=args.address,
            out=args.out,
            seed=args.seed,
            resume=args.resume,
            camera_size=tuple(args.camera_size),
            num_samples=args.num_samples,
            threshold=args.threshold,
            scene_function=args.scene_function,
            stop_after=args.stop_after,
            retry_failed=args.retry_failed,
            plot=not args.no_plot,
        )
    except InvalidParameterError as error:
        parser.error(str(error))
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: the finished rows are in {args.out / RESULTS_FILE}; rerun with --resume", file=sys.stderr
        )
        sys.exit(128 + signal.SIGINT)
    print(format_table(evaluation.table))
    print(
        f"{evaluation.new_rows} new rows ({evaluation.skipped} already there) in {evaluation.wall_seconds:.1f} s; "
        f"wrote {evaluation.results_path}, {evaluation.summary_path}"
        + (f", {evaluation.plot_path}" if evaluation.plot_path else "")
    )
    return evaluation


if __name__ == "__main__":
    main()
