"""Evaluate information-gathering strategies over many random scenes, in-process or on Ray.

The default scenario is the toy train (``drake_belief.systems.scenes.train_run:run_train_scenario``,
the scenario of ``examples/train_demo.py``): the train's pose (and with it where
the board stands: its edge is on the camera's line of sight through the engine),
the camera's noise and the fusion's samples are drawn from the scene's seed, and
its truth (one car or two) from the run's seed and the scene's index. Every scene
runs once per strategy, so the strategies are compared on the same scenes. Scene
``i``'s seed is derived from ``--seed S`` and ``i`` (``scene_seed``); the summary
gives, for each failed scene, a command that reruns it alone with the same
settings. ``--scene-function MODULE:ATTR`` evaluates another scenario (any
importable function with the train scenario's keywords and result fields).

The scenes run as Ray tasks (``pip install 'drake-belief[cluster]'``): on a
local cluster of ``--workers`` CPUs, or on an existing cluster with
``--address`` (every node needs drake-belief, and the scenario's module,
installed: the workers import them by name). ``--workers 1`` (the default)
without ``--address`` runs them in this process, without Ray, and gives the same
rows.

The rows stream into ``--out``/``results.jsonl`` (JSON lines, one row per scene
and strategy, flushed as each arrives), so an interrupted run keeps what it
finished and ``--resume`` runs only what is missing. At the end the table per
strategy is printed and ``summary.md``, ``summary.json`` and ``summary.png``
(matplotlib: the ``examples`` extra) are written into ``--out``. Without
``run.json`` (deleted, say) ``--resume`` checks that the rows are of this
``--seed`` and ``--cars`` and refuses otherwise. The libraries' logging is quiet
(``--verbose`` shows it): only progress and results are printed, and each row
counts its warnings per kind (a ``warnings`` column), summed in ``summary.md``.
Every mistake in the flags, ``--out`` or its files is one ``error:`` line and
exit status 2. A row's columns:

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
and ``--num-samples`` (default 64, as the demo). A cheaper camera is a poorer
one: at 80 60 the board and the look cost about half as much (the sweep's and
auto's cost is planning and does not change), but a few two-car scenes stay
unsettled after the board that 160 120 settles.

Example:
    python -m drake_belief.evaluation --scenes 200 --strategies board,sweep,auto,none --workers 2 --out eval
    python -m drake_belief.evaluation --scenes 200 --out eval --resume      # finish an interrupted run
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from drake_belief.errors import DrakeBeliefError
from drake_belief.evaluation.rows import DEFAULT_SCENE_FUNCTION, RESULTS_FILE
from drake_belief.evaluation.runner import DEFAULT_STRATEGIES, Evaluation, evaluate
from drake_belief.evaluation.summary import format_table, warning_counts

__all__ = ["main"]


def _list(kind: Callable, name: str) -> Callable[[str], tuple]:
    def parse(text: str) -> tuple:
        try:
            return tuple(kind(part) for part in text.split(",") if part)
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"{name}: a comma-separated list, got {text!r}") from error

    return parse


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m drake_belief.evaluation",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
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
    parser.add_argument(
        "--no-robot-evidence",
        action="store_true",
        help="the ablation: the scenes ignore the arm's swept cells (the scene function's robot_evidence=False)",
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="show the libraries' logging (pydrake's INFO lines, drake-belief's warnings) as it comes; by "
        "default only progress and results are shown, and summary.md counts the warnings per kind",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> Evaluation:
    """The command line (``python -m drake_belief.evaluation --help``): runs :func:`evaluate`, prints the table.

    Args:
        argv: the arguments (``sys.argv[1:]`` by default).

    Returns:
        What :func:`evaluate` gave.
    """
    parser = _parser()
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
            verbose=args.verbose,
            robot_evidence=not args.no_robot_evidence,
        )
    except DrakeBeliefError as error:  # every mistake in the arguments, the out folder or its files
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
    warnings = warning_counts(evaluation.rows)
    if warnings:
        print(
            f"library warnings: {sum(warnings.values())} of {len(warnings)} kind(s), counted per kind in "
            f"{evaluation.summary_path} (--verbose shows them)"
        )
    return evaluation
