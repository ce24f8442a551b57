"""The package's shape, read from its source: the core imports none of the edges, imports run in
one direction (no cycles), and no module, class or function outgrows what a reader can hold."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "ilc_pin"
EDGES = ("ilc_pin.cli", "ilc_pin.viz", "ilc_pin.paper", "ilc_pin.runs", "ilc_pin.bench", "ilc_pin.studies")
EDGE_LIBRARIES = ("meshcat", "matplotlib", "argparse", "pink")
MAX_MODULE, MAX_CLASS, MAX_FUNCTION = 800, 400, 120  # lines


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
CORE = sorted(m for m in MODULES if not m.startswith(EDGES) and m != "ilc_pin.__main__")


def _imports(name: str, *, top_level_only: bool = False) -> set[str]:
    """The absolute names of the modules ``name`` imports (anywhere in it, or at module level)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if top_level_only else ast.walk(tree)
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            # "from pkg import mod" imports the module pkg.mod; "from mod import name", mod
            subs = {f"{stem}.{alias.name}" for alias in node.names} & MODULES.keys()
            out.update(subs)
            if len(subs) < len(node.names):
                out.add(stem)
    return out


def test_the_layout_has_its_subpackages_and_the_wheel_ships_them():
    packages = {m for m, p in MODULES.items() if p.name == "__init__.py"}
    assert {"ilc_pin.ik", "ilc_pin.runs", "ilc_pin.viz", "ilc_pin.paper", "ilc_pin.cli"} <= packages
    pyproject = tomllib.loads((PACKAGE.parents[1] / "pyproject.toml").read_text())
    listed = set(pyproject["tool"]["setuptools"]["packages"])
    assert packages <= listed, f"pyproject.toml does not ship {sorted(packages - listed)}"


@pytest.mark.parametrize("name", CORE)
def test_the_core_imports_none_of_the_edges(name):
    bad = sorted(i for i in _imports(name) if i.startswith(EDGES) or i.split(".")[0] in EDGE_LIBRARIES)
    assert not bad, f"{name} (core) imports {bad}"


@pytest.mark.slow
def test_module_level_imports_have_no_cycle():
    graph = {m: {i for i in _imports(m, top_level_only=True) if i in MODULES and i != m} for m in MODULES}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt) :] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)


def _sizes():
    for name, path in MODULES.items():
        text = path.read_text()
        yield "module", name, len(text.splitlines()), MAX_MODULE
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                yield "class", f"{name}.{node.name}", node.end_lineno - node.lineno + 1, MAX_CLASS
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield "function", f"{name}:{node.name}", node.end_lineno - node.lineno + 1, MAX_FUNCTION


@pytest.mark.slow
def test_no_module_class_or_function_outgrows_its_bound():
    over = [f"{kind} {name}: {n} lines > {bound}" for kind, name, n, bound in _sizes() if n > bound]
    assert not over, "; ".join(over)


@pytest.mark.slow
def test_the_checks_see_what_they_check():
    """The readers above find the imports they must find (a check that reads nothing passes)."""
    assert "ilc_pin.robot" in _imports("ilc_pin.task")
    assert "pinocchio" in _imports("ilc_pin.robot")
    assert {"ilc_pin.ik.solver", "ilc_pin.ik.results"} <= _imports("ilc_pin.ik")
    assert "ilc_pin.ik" in CORE and "ilc_pin.ik.batch" in CORE and "ilc_pin.cli" not in CORE
    assert max(lines for kind, _, lines, _ in _sizes() if kind == "function") > 50
