"""A fresh virtual environment with a plain ``pip install`` of the project, then the README's diagram snippet.

The README says what a plain install gives and which extra the demo scene of
its snippet needs (``pip install "drake-belief[panda]"``). This test checks
both, as a new user would meet them: install the project without extras into
a new environment (pip resolves the dependencies from the index pip is set up
with), run the snippet from outside the repository, and, when the plain
install cannot find the Panda, check that the error says what to install;
then install the extra the README names and run the snippet again.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COPY_IGNORED = shutil.ignore_patterns(
    ".git",
    ".venv*",
    "build",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    ".hypothesis",
    "demo_output",
)


def readme_snippet() -> str:
    text = (ROOT / "README.md").read_text()
    match = re.search(r"<!-- readme-snippet[^>]*-->\s*```python\n(.*?)```", text, re.DOTALL)
    assert match, "README lost its tested diagram snippet"
    return match.group(1)


def readme_extra() -> str:
    """The extra the README tells a user to install for the snippet's demo scene (said just before the snippet)."""
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## In a Drake diagram") : readme.index("<!-- readme-snippet")]
    match = re.search(r'pip install "drake-belief\[(\w+)\]"', section)
    assert match, 'README does not say which extra the diagram snippet needs (pip install "drake-belief[...]")'
    return match.group(1)


def run(command: list[str], cwd: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_plain_install_in_a_fresh_environment_runs_the_readme_snippet(tmp_path):
    source = tmp_path / "drake-belief"  # a copy, so the build writes nothing into the repository
    shutil.copytree(ROOT, source, ignore=COPY_IGNORED)
    environment = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(environment)], check=True, timeout=300)
    python = str(environment / "bin" / "python")
    env = {
        key: value
        for key, value in os.environ.items()
        if key not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "EXAMPLE_ROBOT_DATA_PREFIX")
    }
    work = tmp_path / "user"
    work.mkdir()
    snippet = work / "snippet.py"
    snippet.write_text(readme_snippet())

    installed = run([python, "-m", "pip", "install", "--quiet", str(source)], work, env)
    assert installed.returncode == 0, installed.stdout + installed.stderr
    where = run([python, "-c", "import drake_belief.systems, drake_belief; print(drake_belief.__file__)"], work, env)
    assert where.returncode == 0, where.stderr
    assert where.stdout.strip().startswith(str(environment)), where.stdout  # the installed copy, not the repository

    plain = run([python, str(snippet)], work, env)
    if plain.returncode != 0:  # no Panda on this machine: the error must say what to install
        assert "FileNotFoundError" in plain.stderr, plain.stderr
        assert f'pip install "drake-belief[{readme_extra()}]"' in plain.stderr, plain.stderr
        assert "P(small)" not in plain.stdout

    extra = readme_extra()
    with_extra = run([python, "-m", "pip", "install", "--quiet", f"{source}[{extra}]"], work, env)
    assert with_extra.returncode == 0, with_extra.stdout + with_extra.stderr
    demo = run([python, str(snippet)], work, env)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    assert "P(small) = 1.000" in demo.stdout, demo.stdout
