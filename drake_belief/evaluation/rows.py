"""The scenes of an evaluation, one scene's row, and the results file (JSON lines).

A scene function is named by a ``module:attr`` spec and imported when a row
runs, in this process or on a Ray worker: the harness itself never imports a
scenario (nor pydrake).
"""

from __future__ import annotations

import contextlib
import importlib
import json
import logging
import math
import os
import stat
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from drake_belief.errors import InvalidParameterError

__all__ = [
    "COLUMNS",
    "DEFAULT_SCENE_FUNCTION",
    "LIBRARY_LOGGERS",
    "MAX_SEED",
    "RESULTS_FILE",
    "SETTINGS_FILE",
    "Scene",
    "Task",
    "WarningCounter",
    "action_time",
    "dedupe",
    "error_row",
    "is_row",
    "make_scenes",
    "make_scenes_at",
    "p_truth_series",
    "quiet_library_logging",
    "read_rows",
    "resolve_scene_function",
    "rewrite_complete_rows",
    "run_task",
    "scene_seed",
    "settings_from_rows",
    "time_to_decision",
    "write_atomically",
]

DEFAULT_SCENE_FUNCTION = "drake_belief.systems.scenes.train_run:run_train_scenario"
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


@dataclass(frozen=True)
class Scene:
    """One random scene: its index in the run, its seed and the true number of cars."""

    index: int
    seed: int
    truth_cars: int


@dataclass(frozen=True)
class Task:
    """One scene under one strategy, with the scene settings (what a worker needs).

    ``verbose``: let the libraries' logging (pydrake's INFO lines, drake-belief's warnings) through as it
    comes; by default it is quiet and the row counts the warnings per kind.
    """

    scene: Scene
    strategy: str
    scene_function: str
    camera_size: tuple[int, int]
    num_samples: int
    threshold: float
    verbose: bool = False
    robot_evidence: bool = True


LIBRARY_LOGGERS = ("drake", "drake_belief")  # pydrake's logger (its C++ spdlog follows its level) and ours


class WarningCounter(logging.Handler):
    """Counts log records per kind (the logger and the message's template, not its values)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.counts: dict[str, int] = {}

    def emit(self, record: logging.LogRecord) -> None:
        template = " ".join(str(record.msg).split())
        kind = f"{record.name}: {template[:100]}"
        self.counts[kind] = self.counts.get(kind, 0) + 1


@contextlib.contextmanager
def quiet_library_logging(verbose: bool = False) -> Iterator[dict[str, int]]:
    """Within: the libraries' logging is quiet, its warnings counted per kind (the dict yielded).

    pydrake's ``drake`` logger (which drives its C++ spdlog level, so ``INFO:drake:Allocating contexts...``
    is not even formatted) and ``drake_belief``'s loggers are set to WARNING and kept from the root
    logger's handlers; every warning is counted in the yielded dict, kind -> count. With ``verbose`` nothing
    changes (the records reach the root logger as usual) and the dict stays empty. Levels, handlers and
    propagation are restored on exit.
    """
    counts: dict[str, int] = {}
    if verbose:
        yield counts
        return
    counter = WarningCounter()
    saved = []
    for name in LIBRARY_LOGGERS:
        logger = logging.getLogger(name)
        saved.append((logger, logger.level, logger.propagate))
        logger.setLevel(logging.WARNING)
        logger.propagate = False
        logger.addHandler(counter)
    try:
        yield counts
    finally:
        for logger, level, propagate in saved:
            logger.removeHandler(counter)
            logger.setLevel(level)
            logger.propagate = propagate
        counts.update(counter.counts)


def scene_seed(base_seed: int, index: int) -> int:
    """The seed of scene ``index`` of a run with ``--seed base_seed``: in [1, 2^31 - 1], never 0 (the nominal pose)."""
    state = np.random.SeedSequence([SEED_SALT, int(base_seed), int(index)]).generate_state(1)
    return int(state[0]) % MAX_SEED + 1


def make_scenes(count: int, base_seed: int, cars: Sequence[int]) -> list[Scene]:
    """Scenes 0..count-1: seeds from :func:`scene_seed`, truths drawn uniformly from ``cars`` (by the same seeds)."""
    return make_scenes_at(range(count), base_seed, cars)


def make_scenes_at(indices: Iterable[int], base_seed: int, cars: Sequence[int]) -> list[Scene]:
    """The scenes of these indices of a run (as :func:`make_scenes` gives them)."""
    scenes = []
    for index in indices:
        seed = scene_seed(base_seed, index)
        truth = cars[int(np.random.default_rng([SEED_SALT, seed]).integers(len(cars)))]
        scenes.append(Scene(index, seed, int(truth)))
    return scenes


def resolve_scene_function(spec: str) -> Callable[..., Any]:
    """``module:attr`` -> the callable (the module imported by name, from the installed packages or ``sys.path``).

    Raises:
        InvalidParameterError: the spec is not ``module:attr``, the module cannot be imported, or it has no
            callable of that name.
    """
    if not isinstance(spec, str):
        raise InvalidParameterError(f"scene_function must be a 'module:attr' string, got {spec!r}")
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


def scene_module(function: Callable[..., Any]) -> ModuleType | None:
    """The module that defines a scene function (where its ``STRATEGIES``, ``LOOK_UNTIL``, ``SETTLE`` live)."""
    return sys.modules.get(getattr(function, "__module__", ""))


def p_truth_series(result: Any, truth_cars: int) -> list[float]:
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


def action_time(result: Any, module: ModuleType | None) -> float | None:
    """Simulated seconds of the action: the result's ``action_time``, else from the scenario's timeline.

    The timeline is the scene module's ``LOOK_UNTIL`` (when the action starts) and ``SETTLE`` (how long the
    scene looks on after it); without either (and without ``action_time``) it is None.
    """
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
    """Runs one scene under one strategy and gives its row; an exception becomes the row's ``error``.

    The row's ``warnings`` (beside :data:`COLUMNS`) counts the libraries' warnings per kind
    (:func:`quiet_library_logging`; empty with ``task.verbose``, when they were shown), and its
    ``planning_seconds`` (beside them too, when the scene function's result has it) is the time the scene spent
    planning its action (the train scenario's sweep planner and auto's choice).
    """
    start = time.perf_counter()
    with quiet_library_logging(task.verbose) as warnings:
        row = _scene_row(task)
    row["wall_time"] = time.perf_counter() - start
    row["warnings"] = dict(warnings)
    return row


def _scene_row(task: Task) -> dict:
    try:
        function = resolve_scene_function(task.scene_function)
        result = function(
            cars=task.scene.truth_cars,
            strategy=task.strategy,
            seed=task.scene.seed,
            camera_size=tuple(task.camera_size),
            num_samples=task.num_samples,
            verbose=False,
            # The ablation's keyword only when asked for, so scene functions without it still run.
            **({} if task.robot_evidence else {"robot_evidence": False}),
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
            "action_time": action_time(result, scene_module(function)),
            "contacts": int(bool(result.contact)),
            "chosen_action": result.chosen_action,
            "wall_time": None,
            "error": None,
        }
        planning = getattr(result, "planning_seconds", None)  # beside the columns, where the scene reports it
        if isinstance(planning, (int, float)) and not isinstance(planning, bool) and math.isfinite(planning):
            row["planning_seconds"] = float(planning)
    except Exception as error:  # a scene that fails is a row, and the run goes on
        row = error_row(task, f"{type(error).__name__}: {error}")
    return row


def is_row(value: Any) -> bool:
    """True for a results row: a JSON object with every column, the key columns of their types."""
    return (
        isinstance(value, dict)
        and all(key in value for key in COLUMNS)
        and isinstance(value["seed"], int)
        and not isinstance(value["seed"], bool)
        and isinstance(value["index"], int)
        and not isinstance(value["index"], bool)
        and isinstance(value["strategy"], str)
        and value["truth_cars"] in (1, 2)
        and (value["error"] is None or isinstance(value["error"], str))
    )


def read_rows(path: Path) -> list[dict]:
    """The rows of a results file; a last line cut short (the run was killed while writing it) is dropped.

    Raises:
        InvalidParameterError: the file cannot be read, or a line is not a row (a line before the last that
            is not JSON, or any line that is JSON but not a results row: the file is not a results file).
    """
    if not path.exists():
        return []
    rows = []
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise InvalidParameterError(f"{path}: cannot be read as a results file ({error})") from None
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, RecursionError) as error:
            if number == len(lines):
                break
            raise InvalidParameterError(f"{path}: line {number} is not a JSON row ({error})") from None
        if not is_row(row):
            raise InvalidParameterError(
                f"{path}: line {number} is JSON but not a results row ({line[:80]!r}): not a results file"
            )
        rows.append(row)
    return rows


def write_atomically(path: Path, text: str) -> None:
    """Replaces ``path`` with ``text``: a temporary file beside it, flushed to disk, renamed over it.

    An interruption at any point leaves the old file or the new one, whole (at worst a stray
    ``.<name>.*.tmp`` beside it).
    """
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(descriptor, "w") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        if path.exists():
            os.chmod(temporary, stat.S_IMODE(path.stat().st_mode))
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    try:
        directory = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(directory)
    except OSError:
        pass
    finally:
        os.close(directory)


def rewrite_complete_rows(path: Path, rows: list[dict]) -> None:
    """Rewrites the file with complete rows only (drops a line cut short), before appending to it.

    The rewrite is atomic (:func:`write_atomically`): a Ctrl-C during it leaves the old file, never an empty
    or half-written one.
    """
    text = "".join(json.dumps(row) + "\n" for row in rows)
    if path.read_text() != text:
        write_atomically(path, text)


def settings_from_rows(rows: Sequence[dict], seed: int, cars: Sequence[int]) -> str | None:
    """Why ``rows`` are not of a run with ``seed`` and ``cars`` (None when every row fits).

    A row's scene seed is ``scene_seed(seed, index)`` and its truth is drawn from ``cars`` by that seed, so the
    rows themselves tell which run seed and truths they belong to (what ``run.json`` would have said).
    """
    drawn: dict[int, Scene] = {}
    for row in rows:
        index = row["index"]
        if not 0 <= index <= 10**9:
            return f"a row has scene index {index}"
        if index not in drawn:
            drawn[index] = make_scenes_at([index], seed, cars)[0]
        scene = drawn[index]
        if row["seed"] != scene.seed:
            guess = next((s for s in range(1000) if scene_seed(s, index) == row["seed"]), None)
            return f"scene {index}'s row has scene seed {row['seed']}, --seed {seed} gives {scene.seed}" + (
                f" (the rows are of --seed {guess})" if guess is not None else " (the rows are of another seed)"
            )
        if row["truth_cars"] != scene.truth_cars:
            return f"scene {index}'s row has {row['truth_cars']} car(s), --cars {list(cars)} draws {scene.truth_cars}"
    return None


def dedupe(rows: Iterable[dict]) -> list[dict]:
    """One row per (seed, strategy): a successful row over a failed one, else the last; in first-seen order."""
    chosen: dict[tuple[int, str], dict] = {}
    for row in rows:
        key = (row["seed"], row["strategy"])
        if key not in chosen or chosen[key]["error"] is not None or row["error"] is None:
            chosen[key] = row
    return list(chosen.values())
