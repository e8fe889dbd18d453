"""Bad input raises a DrakeBeliefError subclass: no library module raises a bare ValueError, TypeError or RuntimeError.

:mod:`drake_belief.errors` promises that every bad value raises a subclass of
:class:`~drake_belief.errors.DrakeBeliefError` (and of ``ValueError``), so a
caller can catch the library's errors apart from Python's. Checked on the
source of ``drake_belief/`` and ``systems/`` with ``ast``.
"""

from __future__ import annotations

import ast
import collections
from pathlib import Path

import pytest

import drake_belief.errors as errors

REPOSITORY = Path(__file__).resolve().parents[1]
BARE = ("ValueError", "TypeError", "RuntimeError")

# Raises that are not about a bad value, each with its reason: (file, exception) -> how many.
JUSTIFIED: dict[tuple[str, str], int] = {}

# Bare raises awaiting conversion, as (file, exception) -> how many: none; keep it so.
KNOWN_OFFENDERS: dict[tuple[str, str], int] = {}


def bare_raises() -> collections.Counter:
    """(file, exception name) -> how many ``raise ValueError(...)`` (or TypeError, RuntimeError) it holds."""
    counts: collections.Counter = collections.Counter()
    for folder in ("drake_belief", "systems"):
        for path in sorted((REPOSITORY / folder).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            for node in ast.walk(tree):
                if not isinstance(node, ast.Raise) or node.exc is None:
                    continue
                exception = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(exception, ast.Name) and exception.id in BARE:
                    counts[(path.relative_to(REPOSITORY).as_posix(), exception.id)] += 1
    return counts


def test_no_bare_value_type_or_runtime_error_is_raised():
    counts = bare_raises()
    allowed = collections.Counter(JUSTIFIED) + collections.Counter(KNOWN_OFFENDERS)
    extra = {key: count - allowed[key] for key, count in counts.items() if count > allowed[key]}
    assert not extra, f"bare raises (raise a drake_belief.errors subclass instead): {extra}"


def test_the_lists_of_exceptions_are_current():
    counts = bare_raises()
    stale = {
        key: count
        for key, count in (collections.Counter(JUSTIFIED) + collections.Counter(KNOWN_OFFENDERS)).items()
        if counts[key] < count
    }
    assert not stale, f"fewer bare raises than listed, lower the counts: {stale}"


@pytest.mark.parametrize("name", errors.__all__)
def test_every_bad_value_error_is_a_value_error(name):
    error = getattr(errors, name)
    assert issubclass(error, errors.DrakeBeliefError)
    if name in ("MissingPortError", "NoSolutionError"):  # a wiring error or a failed solve, not a bad value
        assert issubclass(error, RuntimeError) and not issubclass(error, ValueError)
    elif name == "MissingDependencyError":  # an optional package not installed, not a bad value
        assert issubclass(error, ImportError) and not issubclass(error, ValueError)
    elif name not in ("DrakeBeliefError", "InconsistentEvidenceError"):  # evidence, not a bad value
        assert issubclass(error, ValueError)


def test_invalid_type_error_is_also_a_type_error():
    assert issubclass(errors.InvalidTypeError, TypeError)
    from drake_belief import ObjectBelief

    with pytest.raises(errors.InvalidTypeError, match="name must be a str or None, got 3"):
        ObjectBelief([[0]], [1.0], name=3)
