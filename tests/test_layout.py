"""The package's shape: ``hiro.py`` stays the hierarchy, functions stay short, tools use what a user could use."""

from __future__ import annotations

import ast
import importlib
import pkgutil
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PACKAGE = ROOT / "sb3_hiro"
#: the most lines ``hiro.py`` may have, and the most lines of body (docstring and signature not counted) of a function
MAX_HIRO_LINES = 900
MAX_BODY_LINES = 60


def _functions(path: Path) -> list[tuple[str, int]]:
    """Each function and method of a module with the lines of its body, docstring left out."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if len(body) > 1 and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                body = body[1:]
            assert node.end_lineno is not None
            found.append((f"{path.relative_to(ROOT)}:{node.lineno} {node.name}", node.end_lineno - body[0].lineno + 1))
    return found


def test_hiro_py_is_at_most_900_lines() -> None:
    lines = len((PACKAGE / "hiro.py").read_text().splitlines())
    assert lines <= MAX_HIRO_LINES, f"sb3_hiro/hiro.py has {lines} lines"


def test_no_function_in_the_package_has_more_than_60_lines_of_body() -> None:
    too_long = [(name, n) for path in sorted(PACKAGE.glob("*.py")) for name, n in _functions(path) if n > MAX_BODY_LINES]
    assert not too_long, f"functions with more than {MAX_BODY_LINES} lines of body: {too_long}"


def _private_reads(path: Path) -> list[str]:
    """Attributes read with a leading underscore (not dunders) on anything but ``self`` or ``cls``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} .{node.attr}")
    return found


def test_diagnostics_and_benchmarks_read_no_private_member() -> None:
    paths = [PACKAGE / "diagnostics.py", *sorted((ROOT / "benchmarks").rglob("*.py"))]
    found = [read for path in paths for read in _private_reads(path)]
    assert not found, f"private members read: {found}"


def test_no_benchmark_imports_another_by_path() -> None:
    found = [str(path.relative_to(ROOT)) for path in (ROOT / "benchmarks").rglob("*.py") if "sys.path" in path.read_text()]
    assert not found, f"scripts that change sys.path: {found}"


def _package_imports(module: str) -> set[str]:
    """The ``sb3_hiro`` modules that ``module`` imports at its top level (not inside functions or TYPE_CHECKING)."""
    tree = ast.parse((PACKAGE / f"{module.removeprefix('sb3_hiro.')}.py").read_text())
    imported = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sb3_hiro"):
            if node.module == "sb3_hiro":
                imported |= {f"sb3_hiro.{alias.name}" for alias in node.names}
            else:
                imported.add(node.module)
        elif isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names if alias.name.startswith("sb3_hiro.")}
    return {name for name in imported if (PACKAGE / f"{name.removeprefix('sb3_hiro.')}.py").is_file()}


def test_the_package_has_no_import_cycle() -> None:
    modules = [f"sb3_hiro.{info.name}" for info in pkgutil.iter_modules([str(PACKAGE)])]
    graph = {module: _package_imports(module) for module in modules}

    def visit(module: str, path: tuple[str, ...]) -> None:
        for imported in graph.get(module, ()):
            if imported in path:
                pytest.fail(f"import cycle: {' -> '.join((*path[path.index(imported) :], imported))}")
            visit(imported, (*path, imported))

    for module in modules:
        visit(module, (module,))
        importlib.import_module(module)


def _documented_parameters(node: ast.FunctionDef | ast.ClassDef) -> tuple[list[str], list[str]] | None:
    """A function's (or a class's ``__init__``'s) ``:param`` names and its parameters, if it documents any."""
    doc = ast.get_docstring(node)
    names = re.findall(r"^\s*:param (\w+):", doc or "", flags=re.M)
    function = node
    if isinstance(node, ast.ClassDef):
        function = next((n for n in node.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
    if not names or function is None:
        return None
    arguments = function.args
    parameters = [a.arg for a in (*arguments.posonlyargs, *arguments.args) if a.arg not in ("self", "cls")]
    parameters += [arguments.vararg.arg] if arguments.vararg else []
    parameters += [a.arg for a in arguments.kwonlyargs] + ([arguments.kwarg.arg] if arguments.kwarg else [])
    return names, parameters


def test_param_lines_name_the_parameters_in_signature_order() -> None:
    wrong = []
    for path in sorted(PACKAGE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and (found := _documented_parameters(node)):
                names, parameters = found
                if names != [name for name in parameters if name in names] or not set(names) <= set(parameters):
                    wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {names} for {parameters}")
    assert not wrong, wrong
