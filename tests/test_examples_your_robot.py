"""examples/your_robot.py, run as a user runs it: the free space above the mug rules the tall bottle out."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "your_robot.py"
LINE = re.compile(
    r"^(before the look|after the look \([0-9.]+ s\)): P\(mug\) = ([0-9.]+), P\(tall_bottle\) = ([0-9.]+); "
    r"(\d+) cells seen, (\d+) of them occupied; collision probability of the sweep over the mug: ([0-9.]+)$"
)


def _run(*arguments: str) -> str:
    done = subprocess.run([sys.executable, str(SCRIPT), *arguments], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_mug_settles_from_free_space_and_the_sweep_over_it_is_scored():
    stdout = _run()
    rows = [match.groups() for match in map(LINE.match, stdout.splitlines()) if match]
    assert len(rows) == 2, stdout
    (_, mug_before, bottle_before, seen_before, _, risk_before), (_, mug, bottle, seen, occupied, risk) = rows
    assert float(mug_before) == float(bottle_before) == 0.5 and int(seen_before) == 0
    assert float(mug) >= 0.95 and float(bottle) <= 0.05, stdout
    assert int(seen) > 0 and int(occupied) > 0
    for value in (risk_before, risk):
        assert 0.0 <= float(value) <= 1.0
    # Unseen space is not counted as stuff: before the look the sweep's risk is that of the bottle's place.
    assert float(risk_before) > 0.3 and float(risk) < 0.05, stdout
    assert re.search(r"^detections fused: [1-9]\d* \(position only, from your detector\)", stdout, re.M), stdout
    assert stdout.rstrip().endswith("belief boxes): the sweep is collision-free"), stdout


def test_a_sweep_through_the_mug_is_refused_by_the_risk_and_the_checker_alike():
    after = json.loads(_run("--json", "--seed", "1", "--sweep-height", "0.12"))["after"]
    assert after["P(mug)"] >= 0.95 and after["detections"] >= 1
    assert after["sweep_risk"] >= 0.95 and not after["checker_free"]  # the forearm at 12 cm meets the 9.5 cm mug
    assert "position-only" in _run("--help")
