"""The house rules of issue #19: short functions in planning/ and trajectory/, geometry split
by concern, one-way layering."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ipp_opt"
MAX_FUNCTION_LINES = 80  # a def's whole span, decorators and docstring included
MAX_GEOMETRY_MODULE_LINES = 400


def _functions(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            yield node.name, node.lineno, node.end_lineno - first + 1


@pytest.mark.parametrize("package", ["planning", "trajectory"])
def test_no_function_is_over_80_lines(package):
    long = [
        f"{path.relative_to(PACKAGE.parent)}:{line} {name} ({n} lines)"
        for path in sorted((PACKAGE / package).rglob("*.py"))
        for name, line, n in _functions(path)
        if n > MAX_FUNCTION_LINES
    ]
    assert not long, "split these into named steps:\n" + "\n".join(long)


def test_geometry_is_a_package_of_modules_by_concern():
    modules = sorted((PACKAGE / "geometry").glob("*.py"))
    assert {m.stem for m in modules} >= {
        "polygon",
        "clearance",
        "routing",
        "chords",
        "separation",
        "excursion",
    }
    for m in modules:
        n = len(m.read_text().splitlines())
        assert n <= MAX_GEOMETRY_MODULE_LINES, f"{m.name}: {n} lines"
    import ipp_opt.geometry as geometry

    for name in geometry.__all__:  # the old import paths keep working
        assert hasattr(geometry, name), name


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


@pytest.mark.parametrize("lower", ["geometry", "trajectory"])
def test_layering_is_one_way(lower):
    """Neither the geometry nor the trajectory layer imports the planner."""
    bad = [
        f"{path.name}: {m}"
        for path in sorted((PACKAGE / lower).rglob("*.py"))
        for m in _imports(path)
        if m.startswith(("ipp_opt.planning", "ipp_opt.constraints"))
    ]
    assert not bad, bad
