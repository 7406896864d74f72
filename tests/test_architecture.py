"""The layout's rules (docs/architecture.md): imports run one way, modules and
functions stay short enough to read."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "cedecouple"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 60


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield name, path


def _imports(name, path, known):
    """Package modules imported by ``path`` (relative and absolute, at any depth)."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            candidates = [target] + [f"{target}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        for c in candidates:
            while c and c not in known:
                c = c.rpartition(".")[0]
            if c and c != name:
                found.add(c)
    return found


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    mods = dict(_modules())
    graph = {name: _imports(name, path, mods) for name, path in mods.items()}
    assert _cycles(graph) == []


def test_a_circle_is_found():
    """The cycle finder itself can fail: a two-module circle is reported."""
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]


def test_modules_and_functions_are_short():
    long_modules, long_functions = [], []
    for name, path in _modules():
        text = path.read_text()
        if len(text.splitlines()) > MAX_MODULE_LINES:
            long_modules.append(name)
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                    long_functions.append(f"{name}.{node.name}")
    assert long_modules == [] and long_functions == []


def test_every_data_file_of_the_package_is_declared_package_data():
    """A non-editable install ships only .py files and the declared package data: every
    other file in the package (the FMU's C sources) must match a package-data pattern."""
    import fnmatch
    tomllib = pytest.importorskip("tomllib")
    conf = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text(encoding="utf-8"))
    declared = conf["tool"]["setuptools"].get("package-data", {})
    missing = []
    for path in PACKAGE.rglob("*"):
        if path.is_dir() or path.suffix in (".py", ".pyc") or "__pycache__" in path.parts:
            continue
        owner = ".".join(path.parent.relative_to(PACKAGE.parent).parts)
        patterns = declared.get(owner, []) + declared.get("*", [])
        if not any(fnmatch.fnmatch(path.name, pat) for pat in patterns):
            missing.append(str(path.relative_to(PACKAGE.parent)))
    assert not missing, f"not declared in pyproject.toml [tool.setuptools.package-data]: {missing}"


def test_importing_the_package_leaves_the_heavy_optional_libraries_alone():
    """``import cedecouple`` (every command's start) loads neither matplotlib (plots) nor
    scipy.stats (multi-start designs) nor scipy.optimize (located extrema): scipy.stats
    alone was a third of its import time (0.5 of 1.3 s of CPU)."""
    import subprocess
    import sys
    heavy = ["matplotlib", "scipy.stats", "scipy.optimize", "dask"]
    code = f"import sys, cedecouple; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent)
    assert out.stdout.strip() == "[]"


def test_every_warning_of_the_package_goes_through_errors_warn():
    """errors.warn points a warning at the first frame outside the package; a fixed
    stacklevel pointed into the library wherever the call was one frame deeper."""
    direct = [f"{path.relative_to(PACKAGE)}:{k}" for path in sorted(PACKAGE.rglob("*.py"))
              for k, line in enumerate(path.read_text().splitlines(), 1)
              if "warnings.warn(" in line and path.name != "errors.py"]
    assert direct == []
