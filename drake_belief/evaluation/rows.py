"""The scenes of an evaluation, one scene's row, and the results file (JSON lines).

A scene function is named by a ``module:attr`` spec and imported when a row
runs, in this process or on a Ray worker: the harness itself never imports a
scenario (nor pydrake).
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from drake_belief.errors import InvalidParameterError

__all__ = [
    "COLUMNS",
    "DEFAULT_SCENE_FUNCTION",
    "MAX_SEED",
    "RESULTS_FILE",
    "SETTINGS_FILE",
    "Scene",
    "Task",
    "action_time",
    "dedupe",
    "error_row",
    "make_scenes",
    "p_truth_series",
    "read_rows",
    "resolve_scene_function",
    "rewrite_complete_rows",
    "run_task",
    "scene_seed",
    "time_to_decision",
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
    """Runs one scene under one strategy and gives its row; an exception becomes the row's ``error``."""
    start = time.perf_counter()
    try:
        function = resolve_scene_function(task.scene_function)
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
            "action_time": action_time(result, scene_module(function)),
            "contacts": int(bool(result.contact)),
            "chosen_action": result.chosen_action,
            "wall_time": None,
            "error": None,
        }
    except Exception as error:  # a scene that fails is a row, and the run goes on
        row = error_row(task, f"{type(error).__name__}: {error}")
    row["wall_time"] = time.perf_counter() - start
    return row


def read_rows(path: Path) -> list[dict]:
    """The rows of a results file; a last line cut short (the run was killed while writing it) is dropped.

    Raises:
        InvalidParameterError: a line before the last is not a JSON row (the file is not a results file).
    """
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
