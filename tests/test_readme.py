"""The README's diagram-building snippet runs as written (so the README stays true)."""

import ast
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_diagram_snippet_runs(capsys):
    text = README.read_text()
    match = re.search(r"<!-- readme-snippet[^>]*-->\s*```python\n(.*?)```", text, re.DOTALL)
    assert match, "README lost its tested diagram snippet"
    namespace: dict = {}
    exec(compile(match.group(1), str(README), "exec"), namespace)
    printed = capsys.readouterr().out
    probabilities = namespace["posterior"].type_probabilities[0]
    assert probabilities[0] > 0.9, printed
    assert "P(small) = 1.000" in printed


def test_readme_diagram_snippet_imports_from_two_drake_belief_modules():
    text = README.read_text()
    snippet = re.search(r"<!-- readme-snippet[^>]*-->\s*```python\n(.*?)```", text, re.DOTALL).group(1)
    modules = set()
    for node in ast.walk(ast.parse(snippet)):
        if isinstance(node, ast.ImportFrom):
            modules.add(node.module)
        elif isinstance(node, ast.Import):
            modules.update(alias.name for alias in node.names)
    ours = {module for module in modules if module.split(".")[0] == "drake_belief"}
    assert ours == {"drake_belief.systems", "drake_belief.systems.scenes"}, ours  # the stack's API, the demo scene


def test_readme_core_snippet_runs():
    text = README.read_text()
    block = text.split("## Using the core", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    namespace: dict = {}
    exec(compile(block, str(README), "exec"), namespace)
    occupancy = namespace["posterior"].occupancy.ravel()
    assert abs(occupancy[6] - 1.0) < 1e-9 and abs(occupancy[5] - 0.7667) < 1e-4
