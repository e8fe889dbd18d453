"""No source, test or document names a tracker item: comments and tests say what they check, not which ticket.

A reference such as "issue 7" or "item 3" means nothing to a reader of the
repository (the tracker is not part of it), and it goes stale when the ticket
closes. Checked on every tracked text file.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
TRACKER = re.compile(r"\b(?:issue|item|ticket)\s*#?\d+\b|(?<![\w/])#\d{1,4}\b", re.IGNORECASE)
TEXT_SUFFIXES = {".py", ".md", ".toml", ".cfg", ".txt", ".yml", ".yaml"}


def tracked_text_files() -> list[Path]:
    try:
        listed = subprocess.run(
            ["git", "ls-files"], cwd=REPOSITORY, capture_output=True, text=True, check=True
        ).stdout.split()
        paths = [REPOSITORY / name for name in listed]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout (an unpacked sdist): walk the tree
        paths = [p for p in REPOSITORY.rglob("*") if ".venv" not in p.parts and ".git" not in p.parts]
    paths += [REPOSITORY / "Makefile", REPOSITORY / ".ci" / "run"]
    return sorted({p for p in paths if p.is_file() and (p.suffix in TEXT_SUFFIXES or p.name in ("Makefile", "run"))})


def test_no_file_names_a_tracker_item():
    found = []
    for path in tracked_text_files():
        if path == Path(__file__).resolve():  # its own examples of what it looks for
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
            if TRACKER.search(line):
                found.append(f"{path.relative_to(REPOSITORY)}:{number}: {line.strip()[:100]}")
    assert not found, "tracker references:\n" + "\n".join(found)


def test_the_pattern_finds_what_it_should():
    assert TRACKER.search("# -- item 3: several stacks") and TRACKER.search("(issue 21, round two)")
    assert TRACKER.search("see #12") and not TRACKER.search("colour #ff0000") and not TRACKER.search("x[#]")
    assert not TRACKER.search("the first item of the list") and not TRACKER.search("an issue with numbers")
