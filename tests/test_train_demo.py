"""The toy-train scenario (drake_belief.systems.scenes.train*, examples/train_demo.py): its queries against
brute force, its driver, its results, and the script's pictures, replay and report.

The scenario tests run the whole simulation (camera, filters, fusion at every
step) with a small camera and a fast board; the many-seed matrix is marked
``slow`` (it still runs in ``make test``). The script is run as a user runs it,
in a subprocess.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from meshcat_html import hue_fractions

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, fuse
from drake_belief.errors import InvalidParameterError
from drake_belief.planning import expected_information_gain, footprints_meet
from drake_belief.systems.scenes import train as train_scene
from drake_belief.systems.scenes import train_run
from drake_belief.systems.scenes import train_sweep as train_belief
from drake_belief.systems.visualizer import type_color

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "train_demo.py"
FAST = {"camera_size": (96, 72), "board_speed": 0.3, "verbose": False}
FAST_FLAGS = ["--camera-size", "96", "72", "--board-speed", "0.3"]
RANDOM_SEEDS = (1, 2, 3, 4, 5)


# -- expected information gain against brute force ------------------------------------------------------------
def brute_force_gain(probabilities, footprints, keys, stuff, cells) -> float:
    """Enumerate every hypothesis and every stuff state of the cells: H(K) - E[H(K | contact or not)], in bits."""
    cells = sorted(cells)
    joint: dict[tuple, float] = {}
    for h, probability in enumerate(probabilities):
        for states in itertools.product((0, 1), repeat=len(cells)):
            weight = probability
            for j, state in zip(cells, states):
                weight *= stuff[j] if state else 1.0 - stuff[j]
            contact = any(states) or any(j in footprints[h] for j in cells)
            joint[(keys[h], contact)] = joint.get((keys[h], contact), 0.0) + weight

    def entropy(values):
        total = sum(values)
        return -sum(v / total * math.log2(v / total) for v in values if v > 0) if total > 0 else 0.0

    key_set = sorted(set(keys))
    prior = [sum(joint.get((k, c), 0.0) for c in (False, True)) for k in key_set]
    expected = 0.0
    for contact in (False, True):
        values = [joint.get((k, contact), 0.0) for k in key_set]
        expected += sum(values) * entropy(values)
    return entropy(prior) - expected


def one_d_posterior(seed: int):
    """A random 1-D world: 10 cells, 6 hypotheses of 2 types with interval footprints, a partly observed grid."""
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((10, 1, 1), 1.0, (0.0, 0.0, 0.0))
    footprints, labels = [], []
    for h in range(6):
        start = int(rng.integers(0, 7))
        footprints.append(np.arange(start, start + int(rng.integers(1, 4))))
        labels.append((h % 2, h))
    belief = ObjectBelief(footprints, rng.uniform(0.2, 1.0, 6), labels=labels, name="thing")
    occupancy = OccupancyGrid(grid, 0.5)
    probabilities = np.full(grid.shape, 0.5)
    observed = rng.random(grid.shape) < 0.5
    probabilities[observed] = rng.uniform(0.15, 0.95, observed.sum())
    occupancy.set_probabilities(probabilities, observed=observed)
    swept = np.zeros(grid.shape, dtype=bool)
    swept[int(rng.integers(0, 10))] = True
    occupancy.mark_swept(swept)
    return fuse([belief], occupancy), occupancy, [set(f.tolist()) for f in footprints]


@pytest.mark.parametrize("seed", range(6))
def test_board_gain_with_no_stuff_cells_counts_only_the_object(seed):
    """``auto``'s board outcome (the library's gain with ``stuff_cells`` an empty mask) against brute force
    with no stuff anywhere: the outcome is whether the object's footprint meets the cells."""
    posterior, _, footprints = one_d_posterior(seed)
    probabilities = posterior.objects[0].probabilities
    no_stuff = np.zeros((10, 1, 1), dtype=bool)
    rng = np.random.default_rng(100 + seed)
    for _ in range(4):
        cells = np.sort(rng.choice(10, size=int(rng.integers(1, 5)), replace=False))
        keys = [label[0] for label in posterior.objects[0].labels]
        expected = brute_force_gain(probabilities, footprints, keys, np.zeros(10), cells)
        gain = expected_information_gain(posterior, cells, 0, train_belief.type_key, stuff_cells=no_stuff)
        assert gain == pytest.approx(expected, abs=1e-9)


# -- the scene and the driver -----------------------------------------------------------------------------------
def test_random_poses_stay_near_the_nominal_pose_and_differ():
    x0, y0, _ = train_scene.NOMINAL_TRAIN_POSE
    poses = [train_scene.train_pose(seed) for seed in range(1, 30)]
    for x, y, yaw in poses:
        assert abs(x - x0) <= 0.03 and abs(y - y0) <= 0.03 and abs(yaw) <= math.radians(20)
    assert len({p for p in poses}) == len(poses)
    assert train_scene.train_pose(0) == train_scene.NOMINAL_TRAIN_POSE
    with pytest.raises(ValueError, match="-1"):
        train_scene.train_pose(-1)


def test_grid_is_the_papers():
    grid = train_scene.train_grid()
    assert grid.num_cells == 10_000 and grid.resolution == 0.02
    np.testing.assert_allclose(grid.upper - grid.origin, [0.4, 1.0, 0.2])


def test_driver_stops_at_contact_holds_and_withdraws_along_its_path():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.trajectories import PiecewisePolynomial

    scene = train_scene.AddTrainScene(DiagramBuilder(), cars=1, pose=train_scene.NOMINAL_TRAIN_POSE)
    driver = scene.driver
    knots = np.linspace(0.0, 1.0, 9)[:, None] * np.ones((9, 3))
    arm = PiecewisePolynomial.FirstOrderHold([1.0, 2.0, 3.0], knots)
    state = train_scene.DriverState(plan=train_scene.MotionPlan(arm=arm))
    np.testing.assert_allclose(driver.arm_positions(state, 2.5), arm.value(2.5).reshape(-1))
    state.contact_time = 2.5
    for t in (2.5, 2.7, 3.0):  # holds for 0.5 s
        np.testing.assert_allclose(driver.arm_positions(state, t), arm.value(2.5).reshape(-1))
    np.testing.assert_allclose(driver.arm_positions(state, 3.4), arm.value(2.1).reshape(-1))  # retraces
    assert driver.withdrawn_time(state) == pytest.approx(4.5)
    np.testing.assert_allclose(driver.arm_positions(state, 9.0), arm.value(1.0).reshape(-1))  # back at the start
    plan = train_scene.MotionPlan(board_start=1.0, board_speed=0.2)
    assert plan.board_position(0.5) == 0.0 and plan.board_position(2.0) == pytest.approx(0.2)
    assert plan.board_position(10.0) == pytest.approx(train_scene.BOARD_TRAVEL)


# -- bad input ---------------------------------------------------------------------------------------------------
def run_script(*arguments, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python examples/train_demo.py ARGUMENTS`` as a user runs it."""
    return subprocess.run(
        [sys.executable, str(SCRIPT), *map(str, arguments)], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize("argument", ["out", "report", "html"])
def test_unwritable_outputs_fail_before_the_simulation(tmp_path, argument):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    target = blocker / "sub" if argument == "out" else blocker / "x.json"
    done = run_script(f"--{argument}", target, *FAST_FLAGS, timeout=120)
    assert done.returncode == 2, done.stderr
    assert f"--{argument}" in done.stderr and "Traceback" not in done.stderr
    assert "first look" not in done.stdout  # nothing was simulated


def test_bad_flag_values_are_argparse_errors(tmp_path):
    errors = []
    for argv in (
        ["--strategy", "wave"],
        ["--cars", "3"],
        ["--seed", "-2"],
        ["--report", str(tmp_path / "missing" / "r.json")],
        ["--camera-size", "0", "0"],  # a Drake traceback on today's main
        ["--camera-size", "100000", "60"],
        ["--board-speed", "nan"],
    ):
        done = run_script(*argv, timeout=120)
        assert done.returncode == 2, (argv, done.stderr)
        assert "first look" not in done.stdout
        assert "Traceback" not in done.stderr
        assert ": error: " in done.stderr.strip().splitlines()[-1]
        errors.append(done.stderr)
    assert "invalid choice: 'wave'" in errors[0]
    assert "does not exist" in errors[3]
    assert "camera_size must be two integers (W, H) from 8 to 4096, got (0, 0)" in errors[4]
    assert "got (100000, 60)" in errors[5]
    assert "board_speed" in errors[6]


@pytest.mark.parametrize(
    "arguments, match",
    [
        ({"strategy": "wave"}, "wave"),
        ({"cars": 3}, "3"),
        ({"seed": -2}, "-2"),
        ({"board_speed": 0.0}, "board_speed"),
        ({"camera_size": (0, 0)}, r"camera_size .* got \(0, 0\)"),
        ({"camera_size": (160,)}, "camera_size"),
        ({"camera_size": (160.0, 120)}, "camera_size"),
        ({"num_samples": 0}, "num_samples"),
        ({"num_samples": True}, "num_samples"),
    ],
)
def test_bad_scenario_arguments_raise_before_the_simulation(arguments, match, monkeypatch):
    monkeypatch.setattr(train_run, "build_train_scenario", lambda **kwargs: pytest.fail("the simulation was built"))
    with pytest.raises(InvalidParameterError, match=match):
        train_run.run_train_scenario(**{**FAST, **arguments})


def test_recording_needs_a_meshcat():
    with pytest.raises(InvalidParameterError, match="meshcat"):
        train_run.run_train_scenario(record=True, **FAST)


# -- the scenario --------------------------------------------------------------------------------------------------
def check_run(result, cars: int) -> None:
    assert result.consistent
    assert 0.3 <= result.p_one_car_initial <= 0.7, result.p_one_car_initial
    if cars == 1:
        assert result.p_one_car_final >= 0.95, result.report()
    else:
        assert 1.0 - result.p_one_car_final >= 0.95, result.report()


@pytest.mark.parametrize("cars", [1, 2])
def test_board_settles_the_question(cars):
    result = train_run.run_train_scenario(cars=cars, strategy="board", **FAST)
    check_run(result, cars)
    assert not result.contact
    data = json.loads(json.dumps(result.report()))
    for key in (
        "truth_cars",
        "strategy",
        "seed",
        "times",
        "p_one_car",
        "p_one_car_initial",
        "p_one_car_final",
        "contact",
        "chosen_action",
        "realtime_factor",
    ):
        assert key in data, key
    assert data["truth_cars"] == cars and data["strategy"] == "board" and data["chosen_action"] is None
    assert len(data["times"]) == len(data["p_one_car"]) >= 25
    print(f"board, {cars} car(s): real-time factor {result.realtime_factor:.2f}")


@pytest.mark.parametrize("cars", [1, 2])
def test_sweep_settles_the_question(cars):
    result = train_run.run_train_scenario(cars=cars, strategy="sweep", **FAST)
    check_run(result, cars)
    assert result.contact == (cars == 2)  # the hand touches the second car exactly when it is there
    assert result.sweep["planner"] == "plan_disambiguating_sweep" and result.sweep["found"]
    assert result.sweep["risk"] <= 0.05 and result.sweep["gain_bits"] > 0.5
    print(f"sweep, {cars} car(s): real-time factor {result.realtime_factor:.2f}")


def test_run_is_deterministic_for_a_seed():
    """Two runs with the same arguments give the same report, but for the wall-clock fields."""
    wall = ("realtime_factor", "wall_seconds", "planning_seconds")
    first, second = (train_run.run_train_scenario(cars=2, strategy="board", seed=4, **FAST).report() for _ in range(2))
    assert {k: v for k, v in first.items() if k not in wall} == {k: v for k, v in second.items() if k not in wall}


def test_looking_on_leaves_the_question_open():
    result = train_run.run_train_scenario(cars=1, strategy="none", **FAST)
    assert result.consistent and 0.3 <= result.p_one_car_final <= 0.7


def test_without_robot_evidence_the_sweep_leaves_it_open():
    result = train_run.run_train_scenario(cars=1, strategy="sweep", robot_evidence=False, **FAST)
    assert result.consistent and not result.contact
    assert result.p_one_car_final < 0.9


@pytest.mark.parametrize("cars", [1, 2])
def test_auto_picks_an_action_that_settles_it(cars, capsys):
    result = train_run.run_train_scenario(cars=cars, strategy="auto", **{**FAST, "verbose": True})
    assert result.chosen_action in ("board", "sweep")
    check_run(result, cars)
    gains, rates = result.choice["gains_bits"], result.choice["bits_per_second"]
    assert gains["look"] == 0.0 and gains[result.chosen_action] > 0.5
    assert set(gains) == {"look", "board", "sweep"}
    assert rates[result.chosen_action] == max(rates.values())  # the best expected bits per second
    out = capsys.readouterr().out
    assert "expected information gain per second" in out and "sweep:" in out and "board:" in out
    print(f"auto, {cars} car(s): {result.choice['reason']}; chose {result.chosen_action}")


def test_planned_sweep_cells_are_swept_in_the_simulation():
    """The planner's cells wholly inside the arm (its RobotCellQuery's motion cells) are exactly the cells the
    occupancy filter records along the simulated sweep (a knot at every filter update), and they tell the
    types apart."""
    demo = train_run.build_train_scenario(cars=1, seed=2, camera_size=(96, 72))
    demo.simulator.AdvanceTo(train_run.LOOK_UNTIL)
    before = np.asarray(demo.occupancy().occupancy.swept).reshape(-1).copy()
    plan = train_belief.plan_sweep(
        demo.posterior(), start_time=train_run.LOOK_UNTIL, model=demo.planning_model, period=train_run.PERIOD
    )
    knots = np.asarray(plan.trajectory.get_segment_times()) / train_run.PERIOD
    np.testing.assert_allclose(np.diff(knots), 1.0, atol=1e-9)  # a knot at every filter update, none between
    assert plan.trajectory.start_time() == pytest.approx(train_run.LOOK_UNTIL)
    np.testing.assert_allclose(
        plan.trajectory.value(train_run.LOOK_UNTIL).reshape(-1), train_belief.PANDA_HOME_POSITIONS
    )
    np.testing.assert_allclose(
        plan.trajectory.value(plan.trajectory.end_time()).reshape(-1), train_belief.PANDA_HOME_POSITIONS, atol=1e-12
    )
    assert plan.figures["duration"] == pytest.approx(plan.trajectory.end_time() - train_run.LOOK_UNTIL)
    demo.set_plan(train_scene.MotionPlan(arm=plan.trajectory))
    demo.simulator.AdvanceTo(plan.trajectory.end_time())
    swept = np.asarray(demo.occupancy().occupancy.swept).reshape(-1)
    predicted = plan.swept_cells
    assert predicted.size > 100 and demo.driver_state().contact_time is None
    expected = before.copy()
    expected[predicted] = True
    np.testing.assert_array_equal(swept, expected)  # recorded == predicted (and what was swept before)
    # The sweep reaches into every two-car hypothesis' second car, none of the one-car ones.
    posterior = demo.posterior()
    mask = np.zeros(posterior.grid.num_cells, dtype=bool)
    mask[predicted] = True
    meets = footprints_meet(posterior.objects[0].belief, mask)
    types = posterior.objects[0].belief.types
    assert meets[types == 1].all() and not meets[types == 0].any()


def sampled_revealed_cells(grid, pose, occupancy, samples: int = 60) -> np.ndarray:
    """The former reference: the cells behind the board whose sight line, sampled at ``samples`` points, meets
    no cell seen occupied past the board."""
    eye = np.asarray(train_scene.CAMERA_EYE)
    centres = grid.cell_centers().reshape(-1, 3)
    observed = np.asarray(occupancy.occupancy.observed).reshape(-1)
    occupied = observed & (occupancy.occupancy.probabilities().reshape(-1) >= 0.5)
    candidates = np.flatnonzero(~observed)
    edge = train_scene.board_edge_y(pose)
    fraction = (eye[0] - train_scene.BOARD_X) / (eye[0] - centres[candidates, 0])
    at_board = eye + fraction[:, None] * (centres[candidates] - eye)
    in_board = (
        (fraction > 0)
        & (fraction < 1)
        & (at_board[:, 1] >= edge)
        & (at_board[:, 1] <= edge + train_scene.BOARD_SIZE[1])
        & (at_board[:, 2] <= train_scene.BOARD_SIZE[2])
    )
    candidates = candidates[in_board]
    blocked = np.zeros(candidates.shape[0], dtype=bool)
    for f in np.linspace(0.02, 0.98, samples):
        points = eye + f * (centres[candidates] - eye)
        inside = grid.contains_point(points)
        flat = np.full(points.shape[0], -1)
        flat[inside] = grid.point_to_flat_index(points[inside])
        past_board = points[:, 0] < train_scene.BOARD_X - 0.5 * train_scene.BOARD_SIZE[0] - grid.resolution
        hit = inside & past_board & (flat != candidates)
        blocked[hit] |= occupied[flat[hit]]
    return candidates[~blocked]


def test_revealed_cells_agree_with_sampled_sight_lines():
    """The exact traversal against 60 sample points per sight line: the same cells, but for lines that only
    clip a seen-occupied cell between two samples (the exact caster sees those; brute force confirms each)."""
    from geometry_reference import segment_crosses_box

    from drake_belief.systems.scenes.train_actions import revealed_cells

    demo = train_run.build_train_scenario(cars=1, seed=0, camera_size=(96, 72))
    demo.simulator.AdvanceTo(train_run.LOOK_UNTIL)
    occupancy = demo.occupancy()
    grid = demo.grid
    exact = revealed_cells(grid, demo.scene.pose, occupancy)
    sampled = sampled_revealed_cells(grid, demo.scene.pose, occupancy)
    assert exact.size > 1000
    assert np.setdiff1d(exact, sampled).size == 0
    missed = np.setdiff1d(sampled, exact)
    assert missed.size <= 0.01 * exact.size
    observed = np.asarray(occupancy.occupancy.observed).reshape(-1)
    occupied = np.flatnonzero(observed & (occupancy.occupancy.probabilities().reshape(-1) >= 0.5))
    half = 0.5 * grid.resolution
    eye = np.asarray(train_scene.CAMERA_EYE)
    for cell in missed:  # each sight line the sampling let through does cross a seen-occupied cell
        target = grid.flat_cell_center(np.array([cell]))[0]
        centres = grid.flat_cell_center(occupied[occupied != cell])
        assert any(segment_crosses_box(eye, target, c - half, c + half) > 0 for c in centres), cell


@pytest.mark.slow
def test_auto_sweeps_when_the_board_is_slow():
    """With the board at 5 cm/s (9 s of travel) the sweep gives more bits per second: auto sweeps, and settles it."""
    result = train_run.run_train_scenario(cars=1, strategy="auto", **{**FAST, "board_speed": 0.05})
    rates = result.choice["bits_per_second"]
    assert result.chosen_action == "sweep" and rates["sweep"] > rates["board"], result.choice
    check_run(result, 1)


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["board", "sweep"])
@pytest.mark.parametrize("cars", [1, 2])
def test_random_poses_settle_the_question(strategy, cars):
    finals, planners = [], []
    for seed in RANDOM_SEEDS:
        result = train_run.run_train_scenario(cars=cars, strategy=strategy, seed=seed, **FAST)
        check_run(result, cars)
        if strategy == "sweep":
            assert result.contact == (cars == 2), seed
            planners.append(result.sweep["found"])
        finals.append(round(result.p_one_car_final, 4))
    print(f"{strategy}, {cars} car(s), seeds {RANDOM_SEEDS}: final P(one car) {finals}, sweeps {planners}")
    if strategy == "sweep":  # the library's planner finds a pass at every seed (there is no other planner)
        assert all(planners), planners


# -- the pictures and the replay -------------------------------------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def test_pictures_replay_and_report(tmp_path):
    """The script's outputs: its pictures, its replay page and its JSON report."""
    out = tmp_path / "pictures"
    html = tmp_path / "replay.html"
    report = tmp_path / "r.json"
    argv = ["--cars", "2", "--strategy", "sweep", "--out", out, "--html", html, "--report", report, *FAST_FLAGS]
    done = run_script(*argv)
    assert done.returncode == 0, done.stderr
    assert f"wrote {html}" in done.stdout and f"wrote {report}" in done.stdout
    result = json.loads(report.read_text())
    assert result["truth_cars"] == 2 and result["strategy"] == "sweep" and result["p_one_car_final"] <= 0.05
    names = sorted(p.name for p in out.iterdir())
    assert "train_stages.png" in names and "train_p_one_car.png" in names
    assert any(name.startswith("train_stage_1_contact") for name in names)
    size = html.stat().st_size
    print(f"replay: {size / 1e6:.1f} MB")
    assert size < 6e6  # Meshcat's own page is 2.2 MB; the drawn runs add about 1 MB
    assert result["contact"]

    from PIL import Image

    picture = np.asarray(Image.open(out / "train_stage_0_first_look.png").convert("RGB"), dtype=int)
    r, g, b = picture[..., 0], picture[..., 1], picture[..., 2]
    assert ((r > 200) & (g > 170) & (b < 80)).mean() > 0.005  # yellow: seen free
    assert ((g > r + 40) & (g > b + 20)).mean() > 0.001  # green: inferred from two cars


def test_replay_records_each_cell_once_per_run():
    """The replay's runs reproduce every recorded frame exactly (the slow reference: one frame at a time)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    demo = train_run.build_train_scenario(
        cars=1, seed=0, camera_size=(96, 72), meshcat=Meshcat(MeshcatParams(host="localhost")), record=True
    )
    demo.set_plan(train_scene.MotionPlan(board_start=0.3, board_speed=0.4))
    for t in np.arange(0.1, 1.6, 0.1):
        demo.simulator.AdvanceTo(float(t))
        demo.recorder.add(t, demo.fusion_result().occupancy_posterior)
    runs = demo.recorder.runs()
    assert len(demo.recorder.frames) > 3
    for k, frame in enumerate(demo.recorder.frames):
        drawn = np.zeros_like(frame)
        for (begin, end), (cells, categories) in runs.items():
            if begin <= k < end:
                assert not drawn[cells].any()  # no cell drawn twice at once
                drawn[cells] = categories
        np.testing.assert_array_equal(drawn, frame)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium)")
def test_replay_draws_the_voxel_colours_in_a_browser(tmp_path):
    from PIL import Image

    html = tmp_path / "replay.html"
    done = run_script("--cars", "2", "--strategy", "board", "--html", html, *FAST_FLAGS)
    assert done.returncode == 0, done.stderr
    shot = tmp_path / "shot.png"
    # The page opens on its last frame; a short virtual-time budget renders it.
    subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=800,600",
            "--virtual-time-budget=3000",
            f"--screenshot={shot}",
            html.as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=180,
        env={**os.environ, "HOME": str(tmp_path)},
    )
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    # The replay frames the whole grid from above at three quarters, free space a translucent yellow layer.
    fractions = {
        **hue_fractions(shot, {"green": type_color(1)}),  # the seen second car's cells (through free space)
        "black": float(((r < 40) & (g < 40) & (b < 40)).mean()),  # seen occupied
        "yellow": float(((r > 150) & (g > 130) & (b < g - 40) & (np.abs(r - g) < 60)).mean()),  # seen free
    }
    print("fractions of the screenshot:", fractions)
    # The scene's own bodies are orange, white and brown: these colours are the voxels'. The car's cells are
    # small in the framed 1 m grid (0.25 % of the picture here).
    assert fractions["green"] > 0.001 and fractions["black"] > 0.005 and fractions["yellow"] > 0.005, fractions
