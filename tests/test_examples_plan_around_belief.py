"""examples/plan_around_belief.py, run as a user runs it: the belief-aware plan is less risky, and the truth agrees."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "plan_around_belief.py"
LINE = re.compile(
    r"^\s*(grid only|belief aware): (\d+) segment\(s\) around (\d+) boxes; "
    r"collision probability under the belief ([0-9.]+); with the true train: (CONTACT|no contact)$"
)


def test_belief_aware_plan_is_less_risky_and_misses_the_hidden_car():
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    plans = {}
    for line in done.stdout.splitlines():
        match = LINE.match(line)
        if match:
            name, segments, _, risk, contact = match.groups()
            plans[name] = (int(segments), float(risk), contact == "CONTACT")
    assert list(plans) == ["grid only", "belief aware"], done.stdout
    (grid_segments, grid_risk, grid_contact), (aware_segments, aware_risk, aware_contact) = plans.values()
    assert aware_risk < grid_risk
    assert grid_risk > 0.3  # about P(two_cars): it drives through the second car's place
    assert aware_risk < 0.01
    # Checked with the true train (both cars): the grid-only plan hits the hidden car, the other does not.
    assert grid_contact and not aware_contact
    assert grid_segments == 1 and aware_segments > 1  # the straight motion, and a detour
    assert "after the look: P(one_car) = " in done.stdout
