"""Smoke test of examples/paper_1d.py: it runs headless, writes its figures and prints the paper's numbers."""

import contextlib
import io

import numpy as np
import pytest
from repo_modules import load_script

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FIGURES = ("fig2.png", "fig3.png", "fig4.png", "fig5.png", "overview.png")


paper = load_script("examples/paper_1d.py")


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """One run of main() with --docs, writing the docs figure into a temporary folder (rendering takes seconds)."""
    root = tmp_path_factory.mktemp("paper_1d")
    out = root / "nested" / "figures"  # main must create missing parents
    docs_figure = root / "docs" / "paper_1d.png"
    printed = io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(printed):
        patch.setattr(paper, "DOCS_FIGURE", docs_figure)
        numbers = paper.main(["--out", str(out), "--docs"])
    return out, docs_figure, numbers, printed.getvalue()


def test_main_writes_non_empty_pngs(ran):
    out, docs_figure, numbers, _ = ran
    for path in [out / name for name in FIGURES] + [docs_figure]:
        assert path.is_file(), path
        data = path.read_bytes()
        assert len(data) > 10_000, path
        assert data.startswith(PNG_SIGNATURE), path
    assert numbers["files"] == [out / name for name in FIGURES] + [docs_figure]


def test_main_prints_the_papers_numbers(ran):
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


def test_returned_numbers_agree_with_the_printed_report(ran):
    *_, numbers, printed = ran
    assert numbers["report"] in printed
    occupancy = numbers["fig2"]["cell_occupancy"]
    assert np.round(occupancy, 4).tolist() == [0.3, 0.3, 0.3, 0.3, 0.5333, 0.7667, 1.0, 0.7667, 0.5333, 0.3]
    occupancy = numbers["fig3"]["cell_occupancy"]
    assert occupancy[1] > occupancy[3] and occupancy[2] > occupancy[3]  # 0-based: cells 2, 3 vs 4
    assert numbers["fig5"]["filter_length"][5] == pytest.approx(0.5)
    assert round(numbers["fig5"]["posterior_length"][5], 2) == 0.10
    assert numbers["fig4"]["c"]["most_likely_joint"] == (2, 5)  # 0-based (3, 6)
    assert numbers["fig4"]["c"]["overlapping_mass"] == 0.0
    assert numbers["fig4"]["d"]["top_joint_states"] == [(2, 5), (2, 6), (3, 6)]


def test_run_is_keyword_only(tmp_path):
    with pytest.raises(TypeError):
        paper.run(tmp_path)


def test_help_is_the_module_docstring(capsys):
    with pytest.raises(SystemExit) as exit_info:
        paper.main(["--help"])
    assert exit_info.value.code == 0
    assert "Not Seeing Is Also Believing" in capsys.readouterr().out


def test_out_is_required(capsys):
    with pytest.raises(SystemExit) as exit_info:
        paper.main([])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err
