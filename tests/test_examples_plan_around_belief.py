"""examples/plan_around_belief.py, run as a user runs it: the loose bound meets the hidden car, the tight one not."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ompl")

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "plan_around_belief.py"
LINE = re.compile(
    r"^risk bound ([0-9.]+): (solved|NOT solved), (\d+) knots in [0-9.]+ s; "
    r"collision probability under the belief ([0-9.]+); with the true train: (CONTACT|no contact)$"
)


def test_loose_bound_meets_the_hidden_car_and_tight_bound_goes_around():
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    plans = {}
    for line in done.stdout.splitlines():
        match = LINE.match(line)
        if match:
            bound, solved, knots, risk, contact = match.groups()
            plans[float(bound)] = (solved == "solved", int(knots), float(risk), contact == "CONTACT")
    assert list(plans) == [1.0, 0.5, 0.05], done.stdout
    for bound, (solved, _, risk, _) in plans.items():
        assert solved and risk <= bound
    loose_solved, loose_knots, loose_risk, loose_contact = plans[1.0]
    tight_solved, tight_knots, tight_risk, tight_contact = plans[0.05]
    assert loose_risk > 0.3  # about P(two_cars): the straight reach drives through the second car's place
    assert loose_knots == 2 and tight_knots > 2  # the straight motion, and a way around
    # Checked with the true train (both cars): the loose plan hits the hidden car, the tight one does not.
    assert loose_contact and not tight_contact
    assert "after the look: P(one_car) = " in done.stdout
