"""drake_belief.evaluation: scenes in-process and on a local Ray cluster, failures, resume, the summary.

The mechanics run with a cheap stand-in for the train scenario
(``evaluation_scenes.fake_scene``, which the Ray workers receive through the
runtime environment's ``py_modules``); one slow test runs the real scenario.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import evaluation_scenes
import numpy as np
import pytest
from evaluation_scenes import DIE_SEED_ENV, MARKS_ENV, fake_scene

from drake_belief import evaluation as ev
from drake_belief.errors import InvalidParameterError

TESTS = Path(__file__).resolve().parent
FAKE = evaluation_scenes.SPEC
SHIP_FAKE = {"py_modules": [evaluation_scenes]}  # the Ray workers import the fake scene from this


def run_fake(out, **kwargs):
    kwargs = {
        "scenes": 6,
        "strategies": ("board", "none"),
        "scene_function": FAKE,
        "out": out,
        "seed": 11,
        "plot": False,
        "ray_runtime_env": SHIP_FAKE,
        **kwargs,
    }
    return ev.evaluate(**kwargs)


def without_wall_time(rows):
    """The rows without their wall-clock fields (wall_time, planning_seconds), which differ from run to run."""
    return sorted(
        ({k: v for k, v in row.items() if k not in ("wall_time", "planning_seconds")} for row in rows),
        key=lambda row: (row["seed"], row["strategy"]),
    )


def file_rows(out):
    return [json.loads(line) for line in (Path(out) / ev.RESULTS_FILE).read_text().splitlines()]


# -- seeds and statistics ------------------------------------------------------------------------------------
def test_scene_seeds_derive_from_the_run_seed_and_the_index():
    scenes = ev.make_scenes(200, 3, (1, 2))
    assert [s.seed for s in scenes] == [ev.scene_seed(3, i) for i in range(200)]
    assert ev.make_scenes(200, 3, (1, 2)) == scenes
    assert len({s.seed for s in scenes}) == 200 and all(1 <= s.seed <= ev.MAX_SEED for s in scenes)
    assert {s.seed for s in ev.make_scenes(50, 4, (1, 2))}.isdisjoint(s.seed for s in scenes[:50])
    ones = sum(s.truth_cars == 1 for s in scenes)
    assert 70 <= ones <= 130  # half each, drawn
    assert {s.truth_cars for s in ev.make_scenes(20, 3, (2,))} == {2}


def test_wilson_interval_against_its_formula_and_known_values():
    low, high = ev.wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    low, high = ev.wilson_interval(5, 10)
    assert (low, high) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    low, high = ev.wilson_interval(200, 200)
    assert high == 1.0 and low == pytest.approx(0.98116, abs=1e-4)
    assert all(math.isnan(v) for v in ev.wilson_interval(0, 0))


def test_time_to_decision_is_when_the_threshold_is_reached_for_good():
    times = [0.1, 0.2, 0.3, 0.4, 0.5]
    assert ev.time_to_decision(times, [0.5, 0.96, 0.5, 0.97, 0.99], 0.95) == 0.4
    assert ev.time_to_decision(times, [0.5, 0.96, 0.97, 0.98, 0.9], 0.95) is None
    assert ev.time_to_decision(times, [0.95] * 5, 0.95) == 0.1


def test_dedupe_keeps_one_row_per_seed_and_strategy_preferring_success():
    ok = {"seed": 1, "strategy": "board", "error": None, "n": 1}
    bad = {"seed": 1, "strategy": "board", "error": "x", "n": 2}
    other = {"seed": 2, "strategy": "board", "error": None, "n": 3}
    assert ev.dedupe([bad, ok, other, bad]) == [ok, other]


# -- in-process runs -------------------------------------------------------------------------------------------
def test_in_process_run_writes_rows_summary_and_plot(tmp_path):
    evaluation = run_fake(tmp_path, strategies=("board", "none", "explode"), plot=True)
    rows = file_rows(tmp_path)
    assert len(rows) == 18 and evaluation.new_rows == 18
    # The columns in order, then what travels beside them (the fake scene reports planning_seconds).
    assert all(list(row)[: len(ev.COLUMNS)] == list(ev.COLUMNS) for row in rows)
    assert all(set(row) - set(ev.COLUMNS) <= {"warnings", "planning_seconds"} for row in rows)
    seeds = [s.seed for s in ev.make_scenes(6, 11, (1, 2))]
    assert sorted({row["seed"] for row in rows}) == sorted(seeds)
    for row in rows:
        truth = row["truth_cars"]
        if row["strategy"] == "explode":  # recorded, with its seed, and the run went on
            assert row["error"] == f"RuntimeError: forced failure at seed {row['seed']}"
            assert row["correct"] is None and row["wall_time"] is not None
            continue
        expected = fake_scene(
            cars=truth,
            strategy=row["strategy"],
            seed=row["seed"],
            camera_size=(160, 120),
            num_samples=64,
            verbose=False,
        )
        p_truth = expected.p_one_car[-1] if truth == 1 else 1.0 - expected.p_one_car[-1]
        assert row["final_p_truth"] == pytest.approx(p_truth)
        assert row["correct"] == (p_truth >= 0.95) and row["error"] is None
        assert row["action_time"] == 2.5 and row["contacts"] == 0
    # the summary's counts are the rows'
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["rows"] == len(rows) and summary["failed"] == 6
    for entry in summary["table"]:
        mine = [row for row in rows if row["strategy"] == entry["strategy"]]
        good = [row for row in mine if row["error"] is None]
        assert entry["rows"] == len(mine) == 6
        assert entry["failures"] == len(mine) - len(good)
        assert entry["correct"] == sum(row["correct"] for row in good)
        assert entry["decided"] == sum(row["time_to_decision"] is not None for row in good)
        decisions = sorted(row["time_to_decision"] for row in good if row["time_to_decision"] is not None)
        if decisions:
            assert entry["median_time_to_decision"] == pytest.approx(float(np.median(decisions)))
    none = next(entry for entry in summary["table"] if entry["strategy"] == "none")
    assert none["correct"] == 0 and none["decided"] == 0  # looking on never settles the fake scene
    markdown = (tmp_path / "summary.md").read_text()
    table = {entry["strategy"]: entry for entry in summary["table"]}
    board = table["board"]
    assert f"| board | {board['scenes']} | {board['correct']} | " in markdown
    assert "| explode | 0 | 0 | - |" in markdown and "RuntimeError: forced failure" in markdown
    settings = summary["settings"]
    for row in rows:
        if row["strategy"] == "explode":  # each failure comes with the command that reruns it alone
            assert f"- rerun: `{ev.rerun_command(row, settings)}`" in markdown
    assert (tmp_path / "summary.png").stat().st_size > 1000


def test_the_rerun_command_reruns_the_scene_alone(tmp_path):
    """The printed command runs from a fresh shell (here: where the fake scene's module is) and gives the row."""
    run_fake(tmp_path, scenes=2, strategies=("board",))
    settings = json.loads((tmp_path / "summary.json").read_text())["settings"]
    for row in file_rows(tmp_path):
        command = ev.rerun_command(row, settings)
        assert command.startswith("python -c ")
        printed = subprocess.run(
            [sys.executable, *shlex.split(command)[1:]], cwd=TESTS, capture_output=True, text=True, check=True
        ).stdout
        p_one_car = float(printed.split()[-1])
        assert (p_one_car if row["truth_cars"] == 1 else 1.0 - p_one_car) == row["final_p_truth"]
    default = ev.rerun_command(
        {"seed": 7, "truth_cars": 2, "strategy": "board"}, {**settings, "scene_function": ev.DEFAULT_SCENE_FUNCTION}
    )
    assert "from drake_belief.systems.scenes.train_run import run" in default and "num_samples=64" in default


def test_resume_after_a_killed_run_finishes_without_duplicates(tmp_path):
    """The command line, killed (SIGKILL) once 3 rows are in the file, then --resume."""
    out = tmp_path / "run"
    command = [
        sys.executable,
        "-m",
        "drake_belief.evaluation",
        "--scenes",
        "6",
        "--strategies",
        "slow",
        "--scene-function",
        FAKE,
        "--out",
        str(out),
        "--seed",
        "11",
        "--no-plot",
    ]
    # from the tests' directory: `python -m` puts it on sys.path, where the fake scene's module is
    process = subprocess.Popen(command, cwd=TESTS, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    results = out / ev.RESULTS_FILE
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if results.exists() and results.read_text().count("\n") >= 3:
            break
        time.sleep(0.05)
    process.kill()
    process.wait()
    before = file_rows(out)
    assert 3 <= len(before) < 6, "the run was not interrupted mid-way"
    # without --resume the run refuses to mix into the old one
    with pytest.raises(InvalidParameterError, match="resume"):
        run_fake(out, strategies=("slow",))
    # other settings are refused too
    with pytest.raises(InvalidParameterError, match="other settings"):
        run_fake(out, strategies=("slow",), seed=12, resume=True)
    evaluation = run_fake(out, strategies=("slow",), resume=True)
    assert evaluation.skipped == len(before) and evaluation.new_rows == 6 - len(before)
    after = file_rows(out)
    assert len(after) == 6 and len({(row["seed"], row["strategy"]) for row in after}) == 6
    assert after[: len(before)] == before
    fresh = run_fake(tmp_path / "fresh", strategies=("slow",))
    assert without_wall_time(after) == without_wall_time(fresh.rows)


def test_stop_after_then_resume_and_a_cut_short_last_line(tmp_path):
    run_fake(tmp_path, stop_after=3)
    assert len(file_rows(tmp_path)) == 3
    with (tmp_path / ev.RESULTS_FILE).open("a") as results:
        results.write('{"seed": 1, "stra')  # killed while writing
    evaluation = run_fake(tmp_path, resume=True)
    assert evaluation.skipped == 3 and evaluation.new_rows == 9
    rows = file_rows(tmp_path)
    assert len(rows) == 12 and len({(row["seed"], row["strategy"]) for row in rows}) == 12
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["rows"] == 12 and [entry["rows"] for entry in summary["table"]] == [6, 6]


def test_retry_failed_reruns_failed_rows_and_counts_each_scene_once(tmp_path):
    run_fake(tmp_path, strategies=("board", "explode"))
    again = run_fake(tmp_path, strategies=("board", "explode"), resume=True, retry_failed=True)
    assert again.new_rows == 6 and again.skipped == 6  # only the failed rows ran again
    assert len(file_rows(tmp_path)) == 18 and len(again.rows) == 12
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["rows"] == 12 and [(e["rows"], e["failures"]) for e in summary["table"]] == [(6, 0), (6, 6)]
    assert run_fake(tmp_path, strategies=("board", "explode"), resume=True).new_rows == 0


def test_bad_arguments_name_the_argument(tmp_path):
    for kwargs, match in [
        ({"scenes": 0}, "scenes"),
        ({"strategies": ("board", "board")}, "strategies"),
        ({"cars": (3,)}, "cars"),
        ({"workers": 0}, "workers"),
        ({"seed": -1}, "seed"),
        ({"camera_size": (80,)}, "camera_size"),
        ({"num_samples": 0}, "num_samples"),
        ({"threshold": 1.0}, "threshold"),
        ({"strategies": ("teleport",)}, "teleport"),
        ({"scene_function": "nope_module:run"}, "nope_module"),
        ({"scene_function": "evaluation_scenes"}, "module:attr"),
    ]:
        with pytest.raises(InvalidParameterError, match=match):
            run_fake(tmp_path / "bad", **kwargs)
    assert not (tmp_path / "bad").exists()


def test_command_line_rejects_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit):
        ev.main(["--scenes", "2", "--cars", "1,x", "--out", str(tmp_path)])
    assert "--cars" in capsys.readouterr().err


# -- on Ray ------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_run(tmp_path_factory):
    """One local Ray run (2 workers) with every test-only strategy: its rows, and the in-process rows."""
    pytest.importorskip("ray")
    base = tmp_path_factory.mktemp("ray")
    marks = base / "marks"
    marks.mkdir()
    die_seed = ev.scene_seed(11, 2)
    old = {name: os.environ.get(name) for name in (DIE_SEED_ENV, MARKS_ENV)}
    os.environ[DIE_SEED_ENV], os.environ[MARKS_ENV] = str(die_seed), str(marks)
    try:
        on_ray = run_fake(base / "ray", strategies=("board", "none", "explode", "die-once", "die"), workers=2)
    finally:
        for name, value in old.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    in_process = run_fake(base / "local", strategies=("board", "none", "explode"), workers=1)
    return SimpleNamespace(
        on_ray=on_ray, in_process=in_process, die_seed=die_seed, marks=marks, rows=file_rows(base / "ray")
    )


def test_ray_gives_the_same_rows_as_in_process(ray_run):
    ray_rows = [row for row in ray_run.rows if row["strategy"] in ("board", "none", "explode")]
    assert len(ray_rows) == 18
    assert without_wall_time(ray_rows) == without_wall_time(file_rows(ray_run.in_process.results_path.parent))
    assert ray_run.on_ray.ray_init_seconds is not None and ray_run.in_process.ray_init_seconds is None


def test_ray_records_a_failing_scene_and_goes_on(ray_run):
    exploded = [row for row in ray_run.rows if row["strategy"] == "explode"]
    assert len(exploded) == 6 and all(row["error"].startswith("RuntimeError: forced failure") for row in exploded)


def test_ray_retries_a_killed_worker_once_and_counts_nothing_twice(ray_run):
    assert (ray_run.marks / f"die-once-{ray_run.die_seed}").exists()  # it was killed once
    once = [row for row in ray_run.rows if row["strategy"] == "die-once"]
    assert len(once) == 6 and all(row["error"] is None for row in once)  # retried, one row each
    dying = [row for row in ray_run.rows if row["strategy"] == "die" and row["seed"] == ray_run.die_seed]
    assert len(dying) == 1 and "retried once" in dying[0]["error"]
    assert all(row["error"] is None for row in ray_run.rows if row["strategy"] == "die" and row is not dying[0])
    assert len(ray_run.rows) == 30 and len({(row["seed"], row["strategy"]) for row in ray_run.rows}) == 30
    summary = json.loads((ray_run.on_ray.results_path.parent / "summary.json").read_text())
    counts = {entry["strategy"]: (entry["rows"], entry["failures"]) for entry in summary["table"]}
    assert counts == {"board": (6, 0), "none": (6, 0), "explode": (6, 6), "die-once": (6, 0), "die": (6, 1)}


# -- the real scenario -------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_the_real_scenario_in_process_and_on_ray(tmp_path):
    """Two scenes of the train scenario (the default), in-process and on 2 Ray workers (the installed package
    only): the same rows; the scene run alone agrees."""
    pytest.importorskip("ray")
    kwargs = {
        "scenes": 2,
        "strategies": ("board",),
        "seed": 1,
        "plot": False,
        "camera_size": (80, 60),
        "num_samples": 16,
    }
    local = ev.evaluate(out=tmp_path / "local", workers=1, **kwargs)
    on_ray = ev.evaluate(out=tmp_path / "ray", workers=2, **kwargs)
    assert all(row["error"] is None for row in local.rows), local.rows
    assert without_wall_time(local.rows) == without_wall_time(on_ray.rows)
    run = ev.resolve_scene_function(ev.DEFAULT_SCENE_FUNCTION)
    row = local.rows[0]
    alone = run(
        cars=row["truth_cars"], strategy="board", seed=row["seed"], camera_size=(80, 60), num_samples=16, verbose=False
    )
    p_truth = alone.p_one_car_final if row["truth_cars"] == 1 else 1.0 - alone.p_one_car_final
    assert row["final_p_truth"] == p_truth


def test_the_example_script_is_the_command_line():
    """examples/evaluate_strategies.py runs drake_belief.evaluation's command line, with its flags."""
    script = TESTS.parent / "examples" / "evaluate_strategies.py"
    printed = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, check=True)
    assert "--scene-function" in printed.stdout and "--resume" in printed.stdout


# -- data integrity and the command line's messages ---------------------------------------------------
def cli(*arguments, cwd=None):
    """Runs ``python -m drake_belief.evaluation`` with the fake scene importable; gives the finished process."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, "-m", "drake_belief.evaluation", "--scene-function", FAKE, "--no-plot", *arguments],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
    )


def assert_one_line_error(process, *fragments):
    """Exit status 2, no traceback, and the last line of stderr is argparse's ``error:`` line naming it."""
    assert process.returncode == 2, process.stderr
    assert "Traceback" not in process.stderr
    last = process.stderr.strip().splitlines()[-1]
    assert ": error: " in last
    for fragment in fragments:
        assert fragment in last, last


def test_an_interrupted_rewrite_of_a_cut_results_file_keeps_every_row(tmp_path, monkeypatch):
    out = tmp_path / "run"
    run_fake(out, stop_after=5)
    results = out / ev.RESULTS_FILE
    complete = results.read_text()
    results.write_text(complete + '{"seed": 12, "strat')  # the last line cut short by a kill
    before = results.read_bytes()

    def interrupted_write_text(self, text, *args, **kwargs):  # today's main: Path.write_text, truncating first
        with open(self, "w") as stream:
            stream.write(text[: len(text) // 3])
        raise KeyboardInterrupt

    def interrupted_fsync(descriptor):  # here: before the rename
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", interrupted_write_text)
    monkeypatch.setattr(os, "fsync", interrupted_fsync)
    with pytest.raises(KeyboardInterrupt):
        ev.rewrite_complete_rows(results, ev.read_rows(results))
    monkeypatch.undo()
    assert results.read_bytes() == before  # every complete row still there, the cut line too
    assert [p.name for p in out.iterdir() if p.name.endswith(".tmp")] == []
    # Uninterrupted, the rewrite drops the cut line, atomically.
    ev.rewrite_complete_rows(results, ev.read_rows(results))
    assert results.read_text() == complete


def test_resume_without_run_json_refuses_another_seed_and_finishes_its_own(tmp_path):
    out = tmp_path / "run"
    run_fake(out, seed=0, stop_after=5)
    (out / ev.SETTINGS_FILE).unlink()
    before = (out / ev.RESULTS_FILE).read_bytes()
    with pytest.raises(InvalidParameterError, match=r"run.json is missing.*not of this run.*--seed 5 gives.*--seed 0"):
        run_fake(out, seed=5, resume=True)
    assert (out / ev.RESULTS_FILE).read_bytes() == before
    assert not (out / ev.SETTINGS_FILE).exists()
    with pytest.raises(InvalidParameterError, match="run.json is missing.*car"):
        run_fake(out, seed=0, cars=(2,), resume=True)
    assert (out / ev.RESULTS_FILE).read_bytes() == before
    finished = run_fake(out, seed=0, resume=True)
    assert finished.skipped == 5 and len(finished.rows) == 12
    assert json.loads((out / ev.SETTINGS_FILE).read_text())["seed"] == 0


def test_command_line_mistakes_are_one_line_and_status_2(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert_one_line_error(cli("--scenes", "2", "--out", str(blocker / "out")), "cannot be written")
    # A run whose run.json is garbage, or whose last line is JSON but not a row.
    out = tmp_path / "run"
    run_fake(out, stop_after=3)
    (out / ev.SETTINGS_FILE).write_text("garbage{")
    assert_one_line_error(cli("--scenes", "6", "--out", str(out), "--seed", "11", "--resume"), "run.json")
    (out / ev.SETTINGS_FILE).write_text("[1, 2]")
    assert_one_line_error(cli("--scenes", "6", "--out", str(out), "--seed", "11", "--resume"), "not an object")
    (out / ev.SETTINGS_FILE).unlink()
    with (out / ev.RESULTS_FILE).open("a") as results:
        results.write('{"not": "a row"}\n')
    assert_one_line_error(
        cli("--scenes", "6", "--out", str(out), "--seed", "11", "--resume"), "line 4 is JSON but not a results row"
    )
    assert_one_line_error(cli("--scenes", "2", "--camera-size", "0", "0", "--out", str(tmp_path / "x")), "camera_size")
    assert not (tmp_path / "x").exists()


def test_library_logging_is_quiet_and_counted_unless_verbose(tmp_path):
    quiet = cli("--scenes", "2", "--strategies", "noisy,none", "--out", str(tmp_path / "quiet"))
    assert quiet.returncode == 0, quiet.stderr
    for text in (quiet.stdout, quiet.stderr):
        assert "Allocating contexts" not in text and "rejected detection" not in text
    assert "library warnings: 6 of 1 kind(s)" in quiet.stdout
    summary = (tmp_path / "quiet" / "summary.md").read_text()
    assert "- 6 x drake_belief.systems.object_filter: rejected detection %d: gate" in summary
    assert json.loads((tmp_path / "quiet" / "summary.json").read_text())["warnings"] == {
        "drake_belief.systems.object_filter: rejected detection %d: gate": 6
    }
    rows = file_rows(tmp_path / "quiet")
    assert sorted(
        row.get("warnings", {}).get("drake_belief.systems.object_filter: rejected detection %d: gate", 0)
        for row in rows
    ) == [0, 0, 3, 3]
    verbose = cli("--scenes", "2", "--strategies", "noisy,none", "--out", str(tmp_path / "verbose"), "--verbose")
    assert verbose.returncode == 0, verbose.stderr
    assert verbose.stderr.count("rejected detection") == 6
    assert "library warnings" not in verbose.stdout
    # In this process: the loggers are as they were after a quiet scene, and its row holds the counts.
    loggers = [logging.getLogger(name) for name in ev.LIBRARY_LOGGERS]
    before = [(logger.level, logger.propagate, list(logger.handlers)) for logger in loggers]
    row = run_fake(tmp_path / "here", scenes=1, strategies=("noisy",)).rows[0]
    assert row["warnings"] == {"drake_belief.systems.object_filter: rejected detection %d: gate": 3}
    assert [(logger.level, logger.propagate, list(logger.handlers)) for logger in loggers] == before


def test_the_ablation_reaches_the_scene_function_run_json_and_the_rerun_command(tmp_path):
    """--no-robot-evidence calls the scene with robot_evidence=False, records it, and its rerun commands say so."""
    evaluation = run_fake(tmp_path, strategies=("sweep", "board"), robot_evidence=False)
    rows = file_rows(tmp_path)
    assert len(rows) == 12 and evaluation.new_rows == 12
    for row in rows:  # the fake's ablated sweep never moves; its board does
        expected = fake_scene(
            cars=row["truth_cars"],
            strategy=row["strategy"],
            seed=row["seed"],
            camera_size=(160, 120),
            num_samples=64,
            verbose=False,
            robot_evidence=False,
        )
        truth = expected.p_one_car_final if row["truth_cars"] == 1 else 1.0 - expected.p_one_car_final
        assert row["final_p_truth"] == pytest.approx(truth)
    assert not any(row["correct"] for row in rows if row["strategy"] == "sweep")
    assert all(row["planning_seconds"] == 0.25 for row in rows if row["strategy"] == "sweep")
    assert all(row["planning_seconds"] == 0.0 for row in rows if row["strategy"] == "board")
    settings = json.loads((tmp_path / ev.SETTINGS_FILE).read_text())
    assert settings["robot_evidence"] is False
    command = ev.rerun_command(rows[0], settings)
    assert "robot_evidence=False" in command
    # Resuming with the evidence on is another run: refused, naming the setting.
    with pytest.raises(InvalidParameterError, match="robot_evidence"):
        run_fake(tmp_path, strategies=("sweep", "board"), resume=True)
    with pytest.raises(InvalidParameterError, match="robot_evidence must be True or False"):
        run_fake(tmp_path / "other", robot_evidence="no")


def test_planning_seconds_travel_beside_the_columns_and_the_table_gives_their_median(tmp_path):
    """A scene result's planning_seconds is written beside the columns; the table takes its median (of > 0)."""
    rows = [
        {**dict.fromkeys(ev.COLUMNS), "seed": s, "index": s, "truth_cars": 1, "strategy": "sweep", "correct": True}
        for s in range(4)
    ]
    for row, seconds in zip(rows, (0.2, 0.4, 0.0, None)):
        if seconds is not None:
            row["planning_seconds"] = seconds
    (summary,) = ev.summarize(rows, ["sweep"])
    assert summary.median_planning_seconds == pytest.approx(0.3)  # of 0.2 and 0.4: 0 means nothing was planned
    assert "0.30 s |" in ev.format_table([summary])
    (none,) = ev.summarize(rows[2:], ["sweep"])
    assert none.median_planning_seconds is None and ev.format_table([none]).endswith("| - |")
