"""examples/arm_sweep.py, run as a user runs it, and the library's arm-sweep scene and planned sweep it runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from meshcat_html import html_commands

from drake_belief.systems.scenes import PANDA_HOME_POSITIONS
from drake_belief.systems.scenes.arm_sweep import LOOK_UNTIL, look_and_plan_arm_sweep

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "arm_sweep.py"
TINY = ["--duration", "0.2", "--resolution", "0.04", "--camera-size", "80", "60", "--num-samples", "16"]


def run_script(*arguments, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python examples/arm_sweep.py ARGUMENTS``."""
    return subprocess.run(
        [sys.executable, str(SCRIPT), *map(str, arguments)], capture_output=True, text=True, timeout=timeout
    )


def printed_probabilities(out: str, when: str) -> np.ndarray:
    """(P(one_car), P(two_cars)) from the script's line ``WHEN the sweep ...: P(one_car) = a, P(two_cars) = b``."""
    line = next(line for line in out.splitlines() if line.startswith(when))
    return np.array([float(v) for v in re.findall(r"P\((?:one_car|two_cars)\) = ([0-9.]+)", line)])


def test_tiny_run_headless_prints_probabilities():
    done = run_script(*TINY)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "before the sweep" in out and "after the sweep" in out
    assert "P(one_car)" in out and "P(two_cars)" in out and "wrote" not in out
    for when in ("before the sweep", "after the sweep"):
        probabilities = printed_probabilities(out, when)
        assert probabilities.shape == (2,) and abs(probabilities.sum() - 1.0) <= 2e-3


def test_tiny_run_saves_an_html_replay(tmp_path):
    path = tmp_path / "sweep.html"
    done = run_script(*TINY, "--html", path)
    assert done.returncode == 0, done.stderr
    assert path.is_file() and f"wrote {path}" in done.stdout
    commands = html_commands(path.read_text())
    assert any(b"set_object" in c and b"/voxels" in c for c in commands)
    assert any(b"set_animation" in c for c in commands)


def test_tiny_run_saves_a_still_snapshot(tmp_path):
    path = tmp_path / "end.html"
    done = run_script(*TINY, "--snapshot-html", path)
    assert done.returncode == 0, done.stderr
    assert path.is_file() and f"wrote {path}" in done.stdout
    commands = html_commands(path.read_text())
    assert any(b"set_object" in c and b"/belief/current/voxels" in c for c in commands)
    assert not any(b"set_animation" in c for c in commands)


def test_replay_and_snapshot_are_exclusive(tmp_path):
    done = run_script(*TINY, "--html", tmp_path / "a.html", "--snapshot-html", tmp_path / "b.html", timeout=120)
    assert done.returncode == 2 and "not both" in done.stderr
    assert not (tmp_path / "a.html").exists() and "before the sweep" not in done.stdout


def test_help_is_the_module_docstring():
    done = run_script("--help", timeout=120)
    assert done.returncode == 0
    assert "Toy train and arm sweep" in done.stdout


def test_full_sweep_concludes_the_one_car_type():
    """The camera cannot tell the types apart; the planned sweep through the engine's shadow can."""
    done = run_script()
    assert done.returncode == 0, done.stderr
    np.testing.assert_allclose(printed_probabilities(done.stdout, "before the sweep"), [0.5, 0.5], atol=0.05)
    assert printed_probabilities(done.stdout, "after the sweep")[0] >= 0.99
    assert "planned sweep: pass along the train" in done.stdout or "planned sweep: pass across the train" in done.stdout
    swept = int(re.search(r"\((\d+) cells swept without contact\)", done.stdout).group(1))
    assert swept > 100


@pytest.fixture(scope="module")
def plan():
    _, plan = look_and_plan_arm_sweep()
    return plan


def test_the_sweep_is_planned_and_follows_its_pass(plan):
    from pydrake.systems.framework import DiagramBuilder

    from drake_belief.systems.scenes import MakeTableTopScene

    best = plan.best
    assert best is not None and best.rejected is None and best.screened
    assert best.risk <= 0.05 and best.known_contact <= 0.05
    assert best.gain > 0.5  # bits about the type, of at most 1
    assert all(np.isfinite(c.risk) and c.gain >= 0.0 for c in plan.candidates if c.trajectory is not None)
    assert any(c.rejected is not None for c in plan.candidates)  # the passes through the engine are refused
    # The trajectory holds home through the look, then its hand follows the planned pass.
    trajectory = plan.trajectory
    np.testing.assert_allclose(trajectory.value(LOOK_UNTIL).reshape(-1), PANDA_HOME_POSITIONS)
    scene = MakeTableTopScene(DiagramBuilder())
    context = scene.plant.CreateDefaultContext()
    hand = scene.plant.GetFrameByName("panda_hand")
    times = trajectory.get_segment_times()
    pass_times = times[3 : 3 + best.kept] if LOOK_UNTIL > 0 else times[2:]
    for t, waypoint in zip(pass_times, best.pass_waypoints):
        scene.plant.SetPositions(context, trajectory.value(t).reshape(-1))
        np.testing.assert_allclose(hand.CalcPoseInWorld(context).translation(), waypoint, atol=2e-3)
