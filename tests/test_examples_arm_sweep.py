"""Smoke test of examples/arm_sweep.py: a tiny duration runs headless and prints the type probabilities."""

from __future__ import annotations

import numpy as np
import pytest
from meshcat_html import html_commands
from repo_modules import load_script

arm_sweep = load_script("examples/arm_sweep.py")


def test_tiny_run_headless_prints_probabilities(capsys):
    result = arm_sweep.run(duration=0.2, resolution=0.04, camera_size=(80, 60), num_samples=16)
    out = capsys.readouterr().out
    assert "before the sweep" in out and "after the sweep" in out
    assert "P(one_car)" in out and "P(two_cars)" in out
    assert result.type_names == ("one_car", "two_cars")
    for probabilities in (result.before, result.after):
        assert probabilities.shape == (2,) and abs(probabilities.sum() - 1.0) < 1e-9
    assert result.html_out is None


def test_tiny_run_saves_an_html_replay(tmp_path, capsys):
    path = tmp_path / "sweep.html"
    result = arm_sweep.run(duration=0.2, html_out=path, resolution=0.04, camera_size=(80, 60), num_samples=16)
    assert result.html_out == path and path.is_file()
    html = path.read_text()
    commands = html_commands(html)
    assert any(b"set_object" in c and b"/voxels" in c for c in commands)
    assert any(b"set_animation" in c for c in commands)
    assert f"wrote {path}" in capsys.readouterr().out


def test_tiny_run_saves_a_still_snapshot(tmp_path, capsys):
    path = tmp_path / "end.html"
    result = arm_sweep.run(duration=0.2, snapshot_html_out=path, resolution=0.04, camera_size=(80, 60), num_samples=16)
    assert result.snapshot_html_out == path and result.html_out is None
    html = path.read_text()
    commands = html_commands(html)
    assert any(b"set_object" in c and b"/belief/current/voxels" in c for c in commands)
    assert not any(b"set_animation" in c for c in commands)
    assert f"wrote {path}" in capsys.readouterr().out


def test_replay_and_snapshot_are_exclusive(tmp_path):
    with pytest.raises(ValueError, match="not both"):
        arm_sweep.run(duration=0.2, html_out=tmp_path / "a.html", snapshot_html_out=tmp_path / "b.html")


def test_help_is_the_module_docstring(capsys):
    with pytest.raises(SystemExit) as exit_:
        arm_sweep.main(["--help"])
    assert exit_.value.code == 0
    assert "Toy train and arm sweep" in capsys.readouterr().out


@pytest.fixture(scope="module")
def full_run():
    return arm_sweep.run(verbose=False)


def test_full_sweep_concludes_the_one_car_type(full_run):
    """The camera cannot tell the types apart; the planned sweep through the engine's shadow can."""
    np.testing.assert_allclose(full_run.before, [0.5, 0.5], atol=0.05)
    assert full_run.after[0] >= 0.99
    assert full_run.swept_cells > 100


def test_the_sweep_is_planned_and_follows_its_pass(full_run):
    from pydrake.systems.framework import DiagramBuilder

    from drake_belief.systems.scenes import MakeTableTopScene

    plan = full_run.plan
    best = plan.best
    assert best is not None and best.rejected is None and best.screened
    assert best.risk <= 0.05 and best.known_contact <= 0.05
    assert best.gain > 0.5  # bits about the type, of at most 1
    assert all(np.isfinite(c.risk) and c.gain >= 0.0 for c in plan.candidates if c.trajectory is not None)
    assert any(c.rejected is not None for c in plan.candidates)  # the passes through the engine are refused
    # The trajectory holds home through the look, then its hand follows the planned pass.
    trajectory = plan.trajectory
    np.testing.assert_allclose(trajectory.value(arm_sweep.LOOK_UNTIL).reshape(-1), arm_sweep.PANDA_HOME_POSITIONS)
    scene = MakeTableTopScene(DiagramBuilder())
    context = scene.plant.CreateDefaultContext()
    hand = scene.plant.GetFrameByName("panda_hand")
    times = trajectory.get_segment_times()
    pass_times = times[3 : 3 + len(best.waypoints)] if arm_sweep.LOOK_UNTIL > 0 else times[2:]
    for t, waypoint in zip(pass_times, best.waypoints):
        scene.plant.SetPositions(context, trajectory.value(t).reshape(-1))
        np.testing.assert_allclose(hand.CalcPoseInWorld(context).translation(), waypoint, atol=2e-3)
