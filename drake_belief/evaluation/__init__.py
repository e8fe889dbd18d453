"""Evaluating strategies over many random scenes: seeds, Wilson intervals, an in-process or Ray runner, resume.

The harness is generic: a scenario is a function named by a ``module:attr``
spec (the default, :data:`DEFAULT_SCENE_FUNCTION`, is the toy train of
``drake_belief.systems.scenes``), imported when a scene runs, so this package
imports neither pydrake nor Ray nor matplotlib until a run needs them. Its
command line is ``python -m drake_belief.evaluation`` (``--help`` says it all);
from Python::

    from drake_belief.evaluation import evaluate

    evaluation = evaluate(scenes=20, strategies=("board", "none"), out="evaluation")
    print(evaluation.table)

The rows stream into ``results.jsonl`` (one JSON row per scene and strategy,
see :data:`COLUMNS`), so a killed run is finished with ``resume=True``; the
table per strategy (success rate with its 95% Wilson interval, median time to
decision, contact rate) goes to ``summary.md`` and ``summary.json``, and the
plot (matplotlib, the ``examples`` extra) to ``summary.png``.
"""

from drake_belief.evaluation.command_line import main
from drake_belief.evaluation.rows import (
    COLUMNS,
    DEFAULT_SCENE_FUNCTION,
    LIBRARY_LOGGERS,
    MAX_SEED,
    RESULTS_FILE,
    SETTINGS_FILE,
    Scene,
    Task,
    WarningCounter,
    action_time,
    dedupe,
    error_row,
    is_row,
    make_scenes,
    make_scenes_at,
    p_truth_series,
    quiet_library_logging,
    read_rows,
    resolve_scene_function,
    rewrite_complete_rows,
    run_task,
    scene_seed,
    settings_from_rows,
    time_to_decision,
    write_atomically,
)
from drake_belief.evaluation.runner import (
    DEFAULT_STRATEGIES,
    SINGLE_THREADED,
    Evaluation,
    Progress,
    check_arguments,
    evaluate,
)
from drake_belief.evaluation.summary import (
    Z_95,
    StrategySummary,
    format_table,
    rerun_command,
    summarize,
    warning_counts,
    wilson_interval,
    write_plot,
    write_summary,
)

__all__ = [
    "COLUMNS",
    "DEFAULT_SCENE_FUNCTION",
    "DEFAULT_STRATEGIES",
    "LIBRARY_LOGGERS",
    "MAX_SEED",
    "RESULTS_FILE",
    "SETTINGS_FILE",
    "SINGLE_THREADED",
    "Z_95",
    "Evaluation",
    "Progress",
    "Scene",
    "StrategySummary",
    "Task",
    "WarningCounter",
    "action_time",
    "check_arguments",
    "dedupe",
    "error_row",
    "evaluate",
    "format_table",
    "is_row",
    "main",
    "make_scenes",
    "make_scenes_at",
    "p_truth_series",
    "quiet_library_logging",
    "read_rows",
    "rerun_command",
    "resolve_scene_function",
    "rewrite_complete_rows",
    "run_task",
    "scene_seed",
    "settings_from_rows",
    "summarize",
    "time_to_decision",
    "warning_counts",
    "wilson_interval",
    "write_plot",
    "write_atomically",
    "write_summary",
]
