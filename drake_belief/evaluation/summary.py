"""The statistics of an evaluation: the table per strategy (Wilson intervals), ``summary.md``/``.json``, the plot.

matplotlib is imported only to draw the plot (the ``examples`` extra).
"""

from __future__ import annotations

import json
import math
import shlex
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = [
    "StrategySummary",
    "Z_95",
    "format_table",
    "rerun_command",
    "summarize",
    "warning_counts",
    "wilson_interval",
    "write_plot",
    "write_summary",
]

Z_95 = 1.959963984540054  # the standard normal's 97.5% quantile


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
    median_planning_seconds: float | None = None  # over the rows that planned (planning_seconds > 0)


def summarize(rows: Sequence[dict], strategies: Sequence[str]) -> list[StrategySummary]:
    """The table per strategy, from deduplicated rows (see :func:`drake_belief.evaluation.dedupe`)."""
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
        plans = [row["planning_seconds"] for row in good if (row.get("planning_seconds") or 0.0) > 0.0]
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
                median_planning_seconds=statistics.median(plans) if plans else None,
            )
        )
    return table


def _number(value: float | None, spec: str = ".2f", suffix: str = "") -> str:
    return "-" if value is None else f"{value:{spec}}{suffix}"


def format_table(table: Sequence[StrategySummary]) -> str:
    """The table as Markdown (also readable as plain text)."""
    lines = [
        "| strategy | scenes | correct | success rate (95% CI) | median time to decision | "
        "median action time | contact rate | failures | median wall time | median planning time |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in table:
        rate = (
            "-"
            if s.success_rate is None or s.success_low is None or s.success_high is None
            else f"{100 * s.success_rate:.1f}% ({100 * s.success_low:.1f}-{100 * s.success_high:.1f}%)"
        )
        decided = f"{_number(s.median_time_to_decision, '.1f', ' s')} ({s.decided} decided)"
        contact = "-" if s.contact_rate is None else f"{100 * s.contact_rate:.1f}% ({s.contacts})"
        lines.append(
            f"| {s.strategy} | {s.scenes} | {s.correct} | {rate} | {decided} | "
            f"{_number(s.median_action_time, '.1f', ' s')} | {contact} | {s.failures} | "
            f"{_number(s.median_wall_time, '.2f', ' s')} | {_number(s.median_planning_seconds, '.2f', ' s')} |"
        )
    return "\n".join(lines)


def write_plot(path: Path, table: Sequence[StrategySummary], rows: Sequence[dict]) -> Path:
    """Success rate (with its 95% interval) and time to decision per strategy, side by side (needs matplotlib)."""
    from matplotlib.figure import Figure  # no pyplot: nothing global, and the Agg canvas renders headless

    names = [s.strategy for s in table]
    labels = [f"{s.strategy}\n({s.scenes} scenes)" for s in table]
    figure = Figure(figsize=(max(9.0, 2.8 * len(table)), 3.6), dpi=110)  # room for each strategy's label
    left, right = figure.subplots(1, 2)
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
    return path


def warning_counts(rows: Sequence[Mapping]) -> dict[str, int]:
    """The libraries' warnings of all rows, count per kind (most frequent first); rows without any count 0."""
    counts: dict[str, int] = {}
    for row in rows:
        for kind, count in (row.get("warnings") or {}).items():
            counts[str(kind)] = counts.get(str(kind), 0) + int(count)
    return dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))


def rerun_command(row: Mapping, settings: Mapping) -> str:
    """A shell command that reruns a row's scene alone, with the run's settings, and prints P(one car) at the end.

    It calls the scene function by its module (``settings["scene_function"]``), so it works from any directory
    where that module is importable (for the default scenario: wherever drake-belief is installed).
    """
    module_name, _, attr = str(settings["scene_function"]).partition(":")
    width, height = settings["camera_size"]
    code = (
        f"from {module_name} import {attr}; "
        f"print({attr}(cars={row['truth_cars']}, strategy={row['strategy']!r}, seed={row['seed']}, "
        f"camera_size=({width}, {height}), num_samples={settings['num_samples']}, "
        + ("robot_evidence=False, " if settings.get("robot_evidence") is False else "")
        + "verbose=True).p_one_car_final)"
    )
    return f"python -c {shlex.quote(code)}"


def write_summary(
    out: Path,
    table: Sequence[StrategySummary],
    rows: Sequence[dict],
    settings: Mapping,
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
        f"scene function {settings['scene_function']}"
        + (" (the ablation: robot_evidence=False)" if settings.get("robot_evidence") is False else ""),
        f"- this invocation: {new_rows} new rows, {where}, {wall_seconds:.1f} s wall",
        "- success rate: scenes that ended with P(truth) >= the threshold, of those that ran to the end; "
        "95% Wilson interval; time to decision: simulated seconds until P(truth) reached the threshold "
        "for good",
        "",
    ]
    warnings = warning_counts(rows)
    if warnings:
        lines += ["## Library warnings (count per kind, over all rows; `--verbose` shows them)", ""]
        lines += [f"- {count} x {kind}" for kind, count in warnings.items()]
        lines.append("")
    if failed:
        lines += ["## Failures", ""]
        for row in failed:
            lines.append(
                f"- seed {row['seed']} ({row['truth_cars']} cars, {row['strategy']}): {row['error']} "
                f"- rerun: `{rerun_command(row, settings)}`"
            )
        lines.append("")
    path = out / "summary.md"
    path.write_text("\n".join(lines))
    (out / "summary.json").write_text(
        json.dumps(
            {
                "settings": dict(settings),
                "scenes": scenes,
                "strategies": list(strategies),
                "rows": len(rows),
                "failed": len(failed),
                "new_rows": new_rows,
                "wall_seconds": wall_seconds,
                "warnings": warnings,
                "table": [asdict(s) for s in table],
            },
            indent=1,
        )
        + "\n"
    )
    return path
