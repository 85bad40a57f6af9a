"""The package's shape, read from its source with ``ast`` (nothing is imported): layers that only
import downwards, no import cycle between modules, and no module or function too long to read.

A module's layer is its top-level subpackage (``LAYERS``); the package ``__init__`` sits above all
of them, since it re-exports the public names of every layer. Imports inside functions count: a
function-local import is still a dependency, and hiding one there is how cycles went unnoticed.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = "ctr_casadi"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: Lower layers must not import higher ones; a layer may import itself and any layer below.
LAYERS = {
    "description": 0,
    "layout": 1,
    "numerics": 2,
    "models": 3,
    "analysis": 4,
    "policy": 5,
    "runtime": 6,
    "codegen": 7,
    "apps": 8,
    "calibrate": 8,
    "design": 8,
    "cli": 9,
    "bench": 9,
    "presets": 0,  # ctr_casadi/presets.py: the name docs/conventions.md uses for description.presets
}
TOP = max(LAYERS.values()) + 1
"""The layer of ``ctr_casadi/__init__.py``."""

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
#: A module may be longer than MAX_MODULE_LINES if its docstring says why, in a sentence that
#: names the limit, e.g. "This module is over 400 lines because ...".
LENGTH_REASON = re.compile(r"\b(over|more than|longer than)\s+~?400\s+lines\b[^.]*\bbecause\b", re.IGNORECASE | re.DOTALL)

#: Exempt from the length rules by name (its imports are still checked); each one must be a module
#: of the package (``test_every_length_exemption_is_a_module``). Empty: the single-file code
#: generation that was exempt has been split into the ``codegen`` subpackage and removed.
LENGTH_EXEMPT: set[str] = set()


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_package(name: str) -> bool:
    return (ROOT.parent / name.replace(".", "/") / "__init__.py").exists()


MODULES = {module_name(path): path for path in sorted(ROOT.rglob("*.py"))}
TREES = {name: ast.parse(path.read_text(), filename=str(path)) for name, path in MODULES.items()}


def layer(name: str) -> int:
    parts = name.split(".")
    if len(parts) == 1:
        return TOP
    if parts[1] not in LAYERS:
        raise AssertionError(f"{name}: subpackage {parts[1]!r} has no layer in LAYERS")
    return LAYERS[parts[1]]


def imported_modules(name: str, tree: ast.Module | None = None) -> list[tuple[str, int]]:
    """(module of the package, line) for every import in module ``name`` (its parsed source, or
    ``tree``), anywhere in its body: module level, functions, classes, ``if`` blocks, and
    ``importlib.import_module("...")`` with a literal name. ``from x import y`` names the module
    ``x.y`` where that is a module, else ``x``."""
    found = []
    package = name if is_package(name) else name.rpartition(".")[0]
    for node in ast.walk(TREES[name] if tree is None else tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in node.names]
        elif (isinstance(node, ast.Call) and ast.unparse(node.func).endswith("import_module") and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            targets = [node.args[0].value]
        else:
            continue
        for target in targets:
            if target == PACKAGE or target.startswith(PACKAGE + "."):
                # a name the index does not know (an attribute, a missing module) resolves to the
                # closest enclosing module
                while target not in MODULES:
                    target = target.rpartition(".")[0]
                found.append((target, node.lineno))
    return found


GRAPH = {name: sorted({target for target, _ in imported_modules(name) if target != name}) for name in MODULES}


def strongly_connected_components(graph: dict) -> list[list[str]]:
    """Tarjan's algorithm (iterative): the components of more than one module are the cycles."""
    index, low, on_stack, stack, components, counter = {}, {}, set(), [], [], [0]

    def visit(root):
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    components.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = counter[0]
                counter[0] += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(graph[child])))
            elif child in on_stack:
                low[node] = min(low[node], index[child])

    for name in graph:
        if name not in index:
            visit(name)
    return components


def upward_imports(modules=None) -> list[str]:
    """Every import of a higher layer, in ``modules`` ({name: parsed tree}; default the package)."""
    problems = []
    for name, tree in (modules or TREES).items():
        for target, line in imported_modules(name, tree):
            if layer(target) > layer(name):
                problems.append(f"{MODULES[name].relative_to(ROOT.parent)}:{line}: {name} (layer {layer(name)}) "
                                f"imports {target} (layer {layer(target)})")
    return problems


def import_cycles() -> list[str]:
    return [" <-> ".join(component) for component in strongly_connected_components(GRAPH) if len(component) > 1]


def long_modules() -> list[str]:
    problems = []
    for name, path in MODULES.items():
        lines = len(path.read_text().splitlines())
        if name in LENGTH_EXEMPT or lines <= MAX_MODULE_LINES:
            continue
        if not LENGTH_REASON.search(ast.get_docstring(TREES[name]) or ""):
            problems.append(f"{path.relative_to(ROOT.parent)}: {lines} lines, and its docstring does not say why")
    return problems


def long_functions() -> list[str]:
    problems = []
    for name, tree in TREES.items():
        if name in LENGTH_EXEMPT:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    problems.append(f"{MODULES[name].relative_to(ROOT.parent)}:{node.lineno}: {node.name} is {lines} lines")
    return problems


# --- the checker checks ----------------------------------------------------------------------
def test_every_module_is_read_and_has_a_layer():
    assert f"{PACKAGE}.layout.segments" in MODULES and f"{PACKAGE}.cli.__main__" in MODULES
    assert {name.split(".")[1] for name in MODULES if "." in name} <= set(LAYERS)
    assert layer(PACKAGE) == TOP and layer(f"{PACKAGE}.description.robot") == 0


def test_every_length_exemption_is_a_module():
    """An exemption outlives its module silently otherwise (and would exempt a new module that
    happened to take the name)."""
    assert LENGTH_EXEMPT <= set(MODULES), sorted(LENGTH_EXEMPT - set(MODULES))


def test_relative_imports_resolve_to_modules():
    # models/base.py: "from ..layout.vectors import ..." and "from .solution import Solution"
    targets = {target for target, _ in imported_modules(f"{PACKAGE}.models.base")}
    assert {f"{PACKAGE}.layout.vectors", f"{PACKAGE}.models.solution"} <= targets
    # the package __init__: "from . import codegen" names the subpackage
    assert f"{PACKAGE}.codegen" in GRAPH[PACKAGE]


def test_a_function_local_upward_import_is_found():
    source = (
        "from .vectors import LoadVector\n"
        "def helper():\n"
        "    from ..apps.paths import follow_path\n"
        "    import ctr_casadi.cli\n"
        "    return importlib.import_module('ctr_casadi.models.pcs')\n"
    )
    problems = upward_imports({f"{PACKAGE}.layout.segments": ast.parse(source)})
    assert len(problems) == 3, problems
    report = "\n".join(problems)
    assert "segments.py:3: ctr_casadi.layout.segments (layer 1) imports ctr_casadi.apps.paths (layer 8)" in report
    assert "segments.py:4: ctr_casadi.layout.segments (layer 1) imports ctr_casadi.cli (layer 9)" in report
    assert "segments.py:5: ctr_casadi.layout.segments (layer 1) imports ctr_casadi.models.pcs (layer 3)" in report


def test_cycle_finder_finds_cycles():
    graph = {"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a", "e"], "e": ["d"], "f": []}
    components = [c for c in strongly_connected_components(graph) if len(c) > 1]
    assert sorted(components) == [["a", "b", "c"], ["d", "e"]]


# --- the rules -----------------------------------------------------------------------------
def test_no_module_imports_a_higher_layer():
    problems = upward_imports()
    assert not problems, "imports of a higher layer:\n" + "\n".join(problems)


def test_no_import_cycles():
    cycles = import_cycles()
    assert not cycles, "import cycles (module-level and function-local imports):\n" + "\n".join(cycles)


def test_no_module_is_too_long_without_a_reason():
    problems = long_modules()
    assert not problems, f"modules over {MAX_MODULE_LINES} lines:\n" + "\n".join(problems)


def test_no_function_is_too_long():
    problems = long_functions()
    assert not problems, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(problems)


@pytest.mark.parametrize("docstring, says_why", [
    ("Many things.\n\nThis module is over 400 lines because the C templates are one table.", True),
    ("Many things. It is long.", False),
    ("Over 400 lines.", False),
])
def test_length_reason_is_a_sentence_that_gives_the_reason(docstring, says_why):
    assert bool(LENGTH_REASON.search(docstring)) is says_why
