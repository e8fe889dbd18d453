"""Running an evaluation: every scene under every strategy, in this process or as Ray tasks, streamed to a file.

Ray workers import this package and the scene function's module by name, as
installed on their node: nothing is put on their ``PYTHONPATH``. A scenario
module that is not installed there can be shipped with Ray's own mechanism,
``ray_runtime_env={"py_modules": [module]}``.
"""

from __future__ import annotations

import errno
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from drake_belief.errors import InvalidParameterError
from drake_belief.evaluation.rows import (
    COLUMNS,
    DEFAULT_SCENE_FUNCTION,
    RESULTS_FILE,
    SETTINGS_FILE,
    Task,
    dedupe,
    error_row,
    make_scenes,
    read_rows,
    resolve_scene_function,
    rewrite_complete_rows,
    run_task,
    scene_module,
    settings_from_rows,
    write_atomically,
)
from drake_belief.evaluation.summary import StrategySummary, summarize, write_plot, write_summary

__all__ = ["DEFAULT_STRATEGIES", "SINGLE_THREADED", "Evaluation", "Progress", "check_arguments", "evaluate"]

DEFAULT_STRATEGIES = ("board", "sweep", "auto", "none")
# One thread per scene: a worker is one CPU, and the numbers must not depend on the machine's thread count.
SINGLE_THREADED = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "DRAKE_NUM_THREADS": "1",
}


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    """A progress bar on a stream: rows done, failed, elapsed, estimated remaining.

    On a terminal it redraws one line; otherwise it writes a line at most every
    ``every`` seconds and at the end.
    """

    def __init__(self, total: int, stream: TextIO | None = None, *, every: float = 10.0, width: int = 30):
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


def _run_in_process(tasks: Sequence[Task], on_row: Callable[[dict], None]) -> None:
    for task in tasks:
        on_row(run_task(task))


def _runtime_env(extra: Mapping[str, Any] | None) -> dict:
    """The workers' Ray runtime environment: single-threaded, plus the caller's (its env_vars added)."""
    runtime_env = dict(extra or {})
    runtime_env["env_vars"] = {**SINGLE_THREADED, **dict(runtime_env.get("env_vars") or {})}
    return runtime_env


def _run_on_ray(
    tasks: Sequence[Task],
    on_row: Callable[[dict], None],
    *,
    workers: int,
    address: str | None,
    ray_runtime_env: Mapping[str, Any] | None,
) -> float:
    """Runs the tasks as Ray tasks (a worker that dies is retried once); gives the seconds ``ray.init`` took."""
    try:
        import ray
        from ray.exceptions import RayError
    except ImportError as error:
        raise InvalidParameterError(
            f"workers={workers} or address={address!r} needs Ray: pip install "
            f"'drake-belief[cluster]' (or --workers 1 to run in this process)"
        ) from error
    runtime_env = _runtime_env(ray_runtime_env)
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
                # Ray annotates logging_level as an int, but takes a level name too (its default is "info").
                logging_level="warning",  # pyright: ignore[reportArgumentType]
            )
        else:
            ray.init(
                address=address,
                log_to_driver=False,
                runtime_env=runtime_env,
                # A level name, as above.
                logging_level="warning",  # pyright: ignore[reportArgumentType]
            )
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


def _read_settings(path: Path) -> dict:
    """A run's ``run.json``; InvalidParameterError when it is not a settings file."""
    try:
        previous = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as error:
        raise InvalidParameterError(f"resume: {str(path)!r} is not a run's settings file ({error})") from None
    if not isinstance(previous, dict):
        raise InvalidParameterError(
            f"resume: {str(path)!r} is not a run's settings file (a JSON {type(previous).__name__}, not an object)"
        )
    return previous


def _settings(**kwargs: Any) -> dict:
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

    def integer(value: object) -> bool:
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
    progress_stream: TextIO | None = None,
    plot: bool = True,
    ray_runtime_env: Mapping[str, Any] | None = None,
    verbose: bool = False,
    robot_evidence: bool = True,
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
        scene_function: ``module:attr`` of the scenario's run function (default: the toy train,
            ``drake_belief.systems.scenes.train_run:run_train_scenario``); it takes ``cars, strategy, seed, camera_size,
            num_samples, verbose`` as keywords and gives a result with ``times, p_one_car, p_one_car_final,
            contact, chosen_action`` and either ``action_time`` or ``simulated_seconds`` (with the module's
            ``LOOK_UNTIL`` and ``SETTLE``). The module's ``STRATEGIES``, if it has one, are the strategies it
            knows.
        stop_after: stop after this many new rows, as an interruption would (for budgeted runs and tests).
        retry_failed: with ``resume``, run the rows that failed again too (the table keeps one row per scene and
            strategy: the successful one).
        progress_stream: where the progress bar goes (stderr by default).
        plot: write ``summary.png`` (needs matplotlib).
        ray_runtime_env: more of the Ray workers' runtime environment when this call starts Ray (e.g.
            ``{"py_modules": [module]}`` for a scenario module not installed on the workers' nodes); its
            ``env_vars`` are added to :data:`SINGLE_THREADED`. A Ray session started by the caller is used as
            it is.
        verbose: let the libraries' logging through (pydrake's INFO lines, drake-belief's warnings); by
            default it is quiet and each row counts its warnings per kind (``summary.md`` sums them).
        robot_evidence: False for the ablation (``--no-robot-evidence``): the scene function is called with
            ``robot_evidence=False`` (the train scenario then ignores the arm's swept cells); it is recorded in
            ``run.json`` and in the rerun commands.

    Raises:
        InvalidParameterError: a bad argument, a scene function that cannot be imported, a strategy it does
            not know, an existing run in ``out`` without ``resume`` or with other settings (its ``run.json``,
            or without one the seed and truths its rows are of), a ``run.json`` or ``results.jsonl`` that is
            not one, an ``out`` that cannot be written (all before any scene runs).
    """
    strategies, cars = tuple(strategies), tuple(int(c) if isinstance(c, (int, np.integer)) else c for c in cars)
    camera_size = tuple(camera_size)
    check_arguments(scenes, strategies, cars, workers, seed, camera_size, num_samples, threshold, stop_after)
    function = resolve_scene_function(scene_function)
    known = getattr(scene_module(function), "STRATEGIES", None)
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
    if not isinstance(robot_evidence, (bool, np.bool_)):
        raise InvalidParameterError(f"robot_evidence must be True or False, got {robot_evidence!r}")
    if not robot_evidence:  # recorded only for the ablation, so that earlier runs' settings still match
        settings["robot_evidence"] = False
    existing: list[dict] = []
    if results_path.exists() and results_path.stat().st_size > 0:
        if not resume:
            raise InvalidParameterError(
                f"out {str(out)!r} holds a run ({RESULTS_FILE}): pass resume (--resume) to finish it, or another out"
            )
        existing = read_rows(results_path)
        if settings_path.exists():
            previous = _read_settings(settings_path)
            different = {
                key: (previous.get(key), settings.get(key))
                for key in dict.fromkeys([*settings, *previous])
                if previous.get(key) != settings.get(key)
            }
            if different:
                raise InvalidParameterError(
                    f"resume: the run in {str(out)!r} has other settings (theirs, these): {different}"
                )
        else:
            # No run.json: the rows say which seed and truths they are of; a run they do not fit is refused.
            mismatch = settings_from_rows(existing, seed, cars)
            if mismatch is not None:
                raise InvalidParameterError(
                    f"resume: {SETTINGS_FILE} is missing from {str(out)!r} and its rows are not of this run: "
                    f"{mismatch}; resume with that run's settings, or use another out"
                )

    try:
        out.mkdir(parents=True, exist_ok=True)
        if not os.access(out, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, "permission denied")
        write_atomically(settings_path, json.dumps(settings, indent=1) + "\n")
        if existing:
            rewrite_complete_rows(results_path, existing)
        results = results_path.open("a")
    except OSError as error:
        raise InvalidParameterError(f"out {str(out)!r} cannot be written: {error.strerror or error}") from None
    done = {(row["seed"], row["strategy"]) for row in existing if not (retry_failed and row["error"] is not None)}
    all_scenes = make_scenes(scenes, seed, cars)
    tasks = [
        Task(
            scene,
            strategy,
            scene_function,
            (int(camera_size[0]), int(camera_size[1])),
            num_samples,
            float(threshold),
            bool(verbose),
            bool(robot_evidence),
        )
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
    with results:

        def on_row(row: dict) -> None:
            nonlocal new_rows
            written = {key: row[key] for key in COLUMNS}
            if row.get("warnings"):
                written["warnings"] = row["warnings"]
            if row.get("planning_seconds") is not None:
                written["planning_seconds"] = row["planning_seconds"]
            results.write(json.dumps(written) + "\n")
            results.flush()
            new_rows += 1
            progress.update(row)

        progress.update()
        try:
            if (workers == 1 and address is None) or not tasks:
                _run_in_process(tasks, on_row)
            else:
                ray_init = _run_on_ray(tasks, on_row, workers=workers, address=address, ray_runtime_env=ray_runtime_env)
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
