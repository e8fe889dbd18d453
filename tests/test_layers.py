"""The layer table of docs/design.md is true: each module imports only modules of its own row or rows above.

The table ("Where each piece lives") lists, per row, module paths in backticks: a path with a folder
(`drake_belief/grid.py`), a bare name resolved against the folder of the row's first path (`integration.py`),
or a whole folder (`systems/`). The test reads the table as written, so moving a module means moving its
name in the table, and every module of `drake_belief/` and `systems/` must be listed in some row.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPOSITORY = Path(__file__).resolve().parents[1]
DESIGN = REPOSITORY / "docs" / "design.md"
# Installed package name of each source folder (pyproject.toml's package-dir).
PACKAGE_OF_FOLDER = {"drake_belief": "drake_belief", "systems": "drake_belief.systems"}
TABLE_HEADING = "Where each piece lives"


def read_layer_table() -> list[tuple[str, list[str]]]:
    """Rows of the layer table, top to bottom, as (layer name, repository-relative module paths)."""
    lines = DESIGN.read_text(encoding="utf-8").splitlines()
    start = next(index for index, line in enumerate(lines) if TABLE_HEADING in line)
    rows: list[tuple[str, list[str]]] = []
    in_table = False
    for line in lines[start + 1 :]:
        if not line.startswith("|"):
            if in_table:
                break
            continue
        in_table = True
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) < 2 or set(cells[0]) <= set("-: ") or cells[0] == "layer":
            continue
        names = re.findall(r"`([^`]+)`", cells[1])
        paths: list[str] = []
        folder = ""
        for name in names:
            if not (name.endswith(".py") or name.endswith("/")):
                continue
            if "/" in name.rstrip("/"):
                folder = name.rsplit("/", 1)[0] if name.endswith(".py") else name.rstrip("/")
                path = name
            elif name.endswith("/"):
                folder = name.rstrip("/")
                path = name
            else:
                assert folder, f"row {cells[0]!r}: {name!r} has no folder to resolve against"
                path = f"{folder}/{name}"
            paths.append(path)
        rows.append((cells[0], paths))
    assert rows, f"no layer table after {TABLE_HEADING!r} in {DESIGN}"
    return rows


def source_modules() -> list[Path]:
    """Repository-relative paths of every module of the core and of the Drake systems."""
    return sorted(
        path.relative_to(REPOSITORY)
        for folder in PACKAGE_OF_FOLDER
        for path in (REPOSITORY / folder).rglob("*.py")
        if "__pycache__" not in path.parts
    )


def row_of_module(rows: list[tuple[str, list[str]]]) -> dict[str, int]:
    """Row index of each module path; a module named explicitly wins over a folder that holds it."""
    explicit: dict[str, int] = {}
    folders: list[tuple[str, int]] = []
    for index, (_, paths) in enumerate(rows):
        for path in paths:
            if path.endswith("/"):
                folders.append((path, index))
            else:
                explicit[path] = index
    result: dict[str, int] = {}
    for module in source_modules():
        key = module.as_posix()
        if key in explicit:
            result[key] = explicit[key]
            continue
        holders = [index for folder, index in folders if key.startswith(folder)]
        if holders:
            result[key] = holders[0]
    return result


def module_name_of(path: Path) -> str:
    """Installed dotted name of a repository-relative source path (`systems/x.py` -> `drake_belief.systems.x`)."""
    parts = list(path.with_suffix("").parts)
    parts[0] = PACKAGE_OF_FOLDER[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def path_of_module_name(name: str) -> str | None:
    """Repository-relative path of a first-party dotted module name, or None when it is no module of ours."""
    for folder, package in sorted(PACKAGE_OF_FOLDER.items(), key=lambda item: -len(item[1])):
        if name == package or name.startswith(package + "."):
            rest = name[len(package) :].lstrip(".").split(".") if name != package else []
            base = REPOSITORY / folder / Path(*rest) if rest else REPOSITORY / folder
            if base.with_suffix(".py").is_file():
                return base.with_suffix(".py").relative_to(REPOSITORY).as_posix()
            if (base / "__init__.py").is_file():
                return (base / "__init__.py").relative_to(REPOSITORY).as_posix()
            return None
    return None


def imported_modules(path: Path) -> set[str]:
    """Repository-relative paths of the first-party modules that a source file imports (anywhere in it)."""
    tree = ast.parse((REPOSITORY / path).read_text(encoding="utf-8"), filename=str(path))
    own_name = module_name_of(path)
    package = own_name if path.name == "__init__.py" else own_name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = path_of_module_name(alias.name)
                if target:
                    found.add(target)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for alias in node.names:
                # `from package import module` imports the module; `from module import name` the module.
                target = path_of_module_name(f"{base}.{alias.name}") or path_of_module_name(base)
                if target:
                    found.add(target)
    found.discard(path.as_posix())
    return found


def effective_rows(path: str, rows_by_path: dict[str, int], seen: frozenset[str] = frozenset()) -> set[int]:
    """Rows that importing `path` reaches: its own row, or, for a package's `__init__.py` (a facade that
    re-exports), the rows of what the facade imports."""
    if path in rows_by_path:
        return {rows_by_path[path]}
    if path.endswith("__init__.py") and path not in seen:
        reached: set[int] = set()
        for target in imported_modules(Path(path)):
            reached |= effective_rows(target, rows_by_path, seen | {path})
        return reached
    return set()


def test_the_table_parses_into_rows_with_modules() -> None:
    rows = read_layer_table()
    listed = [path for _, paths in rows for path in paths]
    assert len(rows) >= 3
    assert any(path.startswith("drake_belief/") for path in listed)
    assert any(path.startswith("systems/") for path in listed)


def test_every_module_is_listed_in_the_table() -> None:
    rows_by_path = row_of_module(read_layer_table())
    missing = [
        path.as_posix()
        for path in source_modules()
        if path.name != "__init__.py" and path.as_posix() not in rows_by_path
    ]
    assert not missing, f"modules missing from the layer table of docs/design.md: {missing}"


def test_every_listed_module_exists() -> None:
    for layer, paths in read_layer_table():
        for path in paths:
            assert (REPOSITORY / path).exists(), f"layer {layer!r} lists {path}, which does not exist"


@pytest.mark.parametrize("module", [path for path in source_modules() if path.name != "__init__.py"], ids=str)
def test_module_imports_only_its_own_row_or_rows_above(module: Path) -> None:
    rows = read_layer_table()
    rows_by_path = row_of_module(rows)
    if module.as_posix() not in rows_by_path:
        pytest.fail(f"{module} is not in the layer table of docs/design.md")
    own_row = rows_by_path[module.as_posix()]
    below = {
        target: sorted(rows[index][0] for index in effective_rows(target, rows_by_path) if index > own_row)
        for target in imported_modules(module)
    }
    below = {target: layers for target, layers in below.items() if layers}
    assert not below, (
        f"{module} (layer {rows[own_row][0]!r}) imports modules listed below it in docs/design.md: {below}"
    )
