"""No module reads another module's private names (checked on the source with ``ast``).

A name with a leading underscore is its module's own: other modules reach
what they need through public names (a private module such as
``drake_belief/_validation.py`` may be imported, and its names without an
underscore used). Checked in ``drake_belief/``, ``systems/``, ``examples/``
and ``benchmarks/``:

- ``from m import _name`` (``_name`` not a module of the repository);
- ``m._name`` on an imported module ``m``;
- ``expression._name`` on any other object but ``self`` / ``cls``, unless the
  module itself defines ``_name`` (a method, a ``self._name`` attribute, a
  ``__slots__`` entry): reading an attribute of one's own class on another
  instance of it (``other._indices`` in ``__eq__``) is the class's business.

Dunder names (``__name__``, ``__dict__``) are public.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
CHECKED_FOLDERS = ("drake_belief", "systems", "examples", "benchmarks")

# Private attributes of third-party objects that have no public equivalent, each with its reason.
THIRD_PARTY_PRIVATE_USES = {
    # numba's Dispatcher keeps its on-disk cache as ``_cache`` (a NullCache when caching is off); numba has no
    # public way to ask whether a kernel caches, and ``caches`` is a diagnostic for the tests.
    ("drake_belief/_jit.py", "kernel._cache"),
}

# Private names read across modules awaiting a fix: none; keep it so.
KNOWN_OFFENDERS: set[tuple[str, str]] = set()


def is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def repository_modules() -> set[str]:
    """Dotted names of the repository's modules and packages (``systems/`` installs as ``drake_belief.systems``)."""
    names = set()
    for folder, package in (("drake_belief", "drake_belief"), ("systems", "drake_belief.systems")):
        for path in (REPOSITORY / folder).rglob("*.py"):
            parts = path.relative_to(REPOSITORY / folder).with_suffix("").parts
            names.add(".".join((package,) + parts).removesuffix(".__init__"))
    for folder in ("examples", "benchmarks"):
        names.update(path.stem for path in (REPOSITORY / folder).glob("*.py"))
    return names


def own_private_names(tree: ast.AST) -> set[str]:
    """The private names a module defines: functions, classes, module and class names, self/cls attributes, slots."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif (
            isinstance(node, ast.Attribute)
            and isinstance(node.ctx, ast.Store)
            and isinstance(node.value, ast.Name)
            and node.value.id in ("self", "cls")
        ):
            names.add(node.attr)
        elif isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__slots__" for t in node.targets
        ):
            names.update(
                c.value for c in ast.walk(node.value) if isinstance(c, ast.Constant) and isinstance(c.value, str)
            )
    return {name for name in names if is_private(name)}


def private_uses(path: Path, modules: set[str]) -> list[tuple[int, str]]:
    """(line, source text) of each use in ``path`` of another module's private name."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    own = own_private_names(tree)
    imported_modules: dict[str, str] = {}  # local name -> dotted module name
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname is not None:
                    imported_modules[alias.asname] = alias.name
                else:
                    imported_modules[alias.name.split(".")[0]] = alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            for alias in node.names:
                dotted = f"{node.module}.{alias.name}" if node.module else alias.name
                if dotted in modules:
                    imported_modules[alias.asname or alias.name] = dotted
                elif is_private(alias.name):
                    found.append((node.lineno, f"from {'.' * node.level}{node.module or ''} import {alias.name}"))
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and is_private(node.attr)):
            continue
        value = node.value
        if isinstance(value, ast.Name) and value.id in imported_modules:
            if f"{imported_modules[value.id]}.{node.attr}" not in modules:
                found.append((node.lineno, ast.unparse(node)))
        elif isinstance(value, ast.Name) and value.id in ("self", "cls"):
            continue
        elif node.attr not in own:
            found.append((node.lineno, ast.unparse(node)))
    return found


def all_private_uses() -> dict[tuple[str, str], int]:
    modules = repository_modules()
    uses = {}
    for folder in CHECKED_FOLDERS:
        for path in sorted((REPOSITORY / folder).rglob("*.py")):
            relative = path.relative_to(REPOSITORY).as_posix()
            for line, text in private_uses(path, modules):
                uses.setdefault((relative, text), line)
    return uses


def test_no_module_reads_another_modules_private_names():
    uses = all_private_uses()
    offences = {key: line for key, line in uses.items() if key not in THIRD_PARTY_PRIVATE_USES | KNOWN_OFFENDERS}
    assert not offences, "private names read across modules:\n" + "\n".join(
        f"{path}:{line}: {text}" for (path, text), line in sorted(offences.items())
    )


def test_the_lists_of_exceptions_are_current():
    uses = all_private_uses()
    stale = sorted((THIRD_PARTY_PRIVATE_USES | KNOWN_OFFENDERS) - uses.keys())
    assert not stale, f"no longer found, remove from the lists: {stale}"


def test_the_check_finds_each_kind_of_offence(tmp_path):
    source = tmp_path / "example.py"
    source.write_text(
        "from drake_belief.planning import _private_helper\n"
        "from drake_belief import _cells\n"
        "import numpy as np\n"
        "from drake_belief import fusion\n"
        "class Mine:\n"
        "    def __init__(self):\n"
        "        self._own = 1\n"
        "    def same(self, other):\n"
        "        return other._own + self._own + _cells.sparse_object_cells.__name__.__len__()\n"
        "def reads(posterior):\n"
        "    return posterior._groups, np._core, fusion._log_sigmoid\n",
        encoding="utf-8",
    )
    found = sorted(text for _, text in private_uses(source, repository_modules()))
    assert found == [
        "from drake_belief.planning import _private_helper",
        "fusion._log_sigmoid",
        "np._core",
        "posterior._groups",
    ]
