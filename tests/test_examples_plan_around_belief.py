"""examples/plan_around_belief.py: the belief-aware plan is less risky, and the truth agrees."""

from __future__ import annotations

from repo_modules import load_script

plan_around_belief = load_script("examples/plan_around_belief.py")


def test_belief_aware_plan_is_less_risky_and_misses_the_hidden_car(capsys):
    grid_only, belief_aware = plan_around_belief.run()
    assert (grid_only.name, belief_aware.name) == ("grid only", "belief aware")
    assert belief_aware.risk < grid_only.risk
    assert grid_only.risk > 0.3  # about P(two_cars): it drives through the second car's place
    assert belief_aware.risk < 0.01
    # Checked with the true train (both cars): the grid-only plan hits the hidden car, the other does not.
    assert grid_only.contact and not belief_aware.contact
    assert len(grid_only.configurations) == 2 and len(belief_aware.configurations) > 2
    out = capsys.readouterr().out
    assert "collision probability under the belief" in out and "CONTACT" in out and "no contact" in out
