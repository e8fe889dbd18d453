"""examples/paper_1d.py, run as a user runs it: headless, it writes its figures, prints the paper's numbers,
and its numbers (``--json``) are those of the tests' own copy of the worlds (``paper_worlds``)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import paper_worlds
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "paper_1d.py"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FIGURES = ("fig2.png", "fig3.png", "fig4.png", "fig5.png", "overview.png")


def run_script(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *arguments], capture_output=True, text=True)


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """One run with --docs (into a temporary folder) and --json (rendering takes seconds)."""
    root = tmp_path_factory.mktemp("paper_1d")
    out = root / "nested" / "figures"  # the script must create missing parents
    docs_figure = root / "docs" / "paper_1d.png"
    numbers_file = root / "numbers.json"
    process = run_script("--out", str(out), "--docs", str(docs_figure), "--json", str(numbers_file))
    assert process.returncode == 0, process.stderr
    return out, docs_figure, json.loads(numbers_file.read_text()), process.stdout


def test_it_writes_non_empty_pngs(ran):
    out, docs_figure, numbers, _ = ran
    for path in [out / name for name in FIGURES] + [docs_figure]:
        assert path.is_file(), path
        data = path.read_bytes()
        assert len(data) > 10_000, path
        assert data.startswith(PNG_SIGNATURE), path
    assert numbers["files"] == [str(out / name) for name in FIGURES] + [str(docs_figure)]


def test_it_prints_the_papers_numbers(ran):
    *_, printed = ran
    assert "cell 7 -> 1.0000; cells 6, 8 -> 0.7667, 0.7667; cells 5, 9 -> 0.5333, 0.5333; others -> 0.3000" in printed
    assert "unobserved cells 2, 3 -> 0.7999, 0.8076 > observed-occupied cell 4 -> 0.7288" in printed
    assert "most likely x = 2" in printed
    assert "P(L = 5): filter 0.50 -> posterior 0.10" in printed
    assert "filter mass on overlapping joint states: 0.5325; posterior: 0.0000" in printed
    assert "most likely joint (x1, x2) = (3, 6), P = 0.187" in printed
    assert "P(L1 = 3) = 0.977" in printed
    assert "joint states (3, 6), (3, 7), (4, 7) hold P = 0.907" in printed
    assert "wrote " in printed


def test_its_numbers_agree_with_the_printed_report(ran):
    *_, numbers, printed = ran
    assert numbers["report"] in printed
    occupancy = numbers["fig2"]["cell_occupancy"]
    assert np.round(occupancy, 4).tolist() == [0.3, 0.3, 0.3, 0.3, 0.5333, 0.7667, 1.0, 0.7667, 0.5333, 0.3]
    occupancy = numbers["fig3"]["cell_occupancy"]
    assert occupancy[1] > occupancy[3] and occupancy[2] > occupancy[3]  # 0-based: cells 2, 3 vs 4
    assert numbers["fig5"]["filter_length"]["5"] == pytest.approx(0.5)
    assert round(numbers["fig5"]["posterior_length"]["5"], 2) == 0.10
    assert numbers["fig4"]["c"]["most_likely_joint"] == [2, 5]  # 0-based (3, 6)
    assert numbers["fig4"]["c"]["overlapping_mass"] == 0.0
    assert numbers["fig4"]["d"]["top_joint_states"] == [[2, 5], [2, 6], [3, 6]]


def same_numbers(script, reference, where="numbers"):
    """Every number of ``reference`` (the tests' worlds, through JSON) is the script's."""
    if isinstance(reference, dict):
        for key, value in reference.items():
            assert key in script, f"{where}: the script has no {key!r}"
            same_numbers(script[key], value, f"{where}[{key!r}]")
    elif isinstance(reference, list):
        assert len(script) == len(reference), where
        for index, (mine, theirs) in enumerate(zip(script, reference)):
            same_numbers(mine, theirs, f"{where}[{index}]")
    elif isinstance(reference, float):
        assert script == pytest.approx(reference, rel=1e-12, abs=1e-15), where
    else:
        assert script == reference, where


def test_its_worlds_are_the_tests_worlds(ran):
    """The script builds the worlds that test_paper_examples.py checks against the paper (no drift)."""
    *_, numbers, _ = ran
    same_numbers(numbers, json.loads(json.dumps(paper_worlds.all_numbers())))


def test_help_is_the_module_docstring():
    process = run_script("--help")
    assert process.returncode == 0
    assert "Not Seeing Is Also Believing" in process.stdout
    assert "--docs" in process.stdout and "paper_1d.png" in process.stdout and "--json" in process.stdout


def test_out_is_required():
    process = run_script()
    assert process.returncode == 2
    assert "--out" in process.stderr
