"""Imports go one way through the layers, with no circles, module-level or inside functions."""

import ast
from pathlib import Path

import biomimic

ROOT = Path(biomimic.__file__).parent
# Lowest first: a module may import from its own layer or the ones before it.
LAYERS = [
    "errors", "faults", "atomic", "runs", "logs", "sim", "bodies", "motion", "tasks", "learn", "policies",
    "analysis", "studies", "benchmark", "cli",
]  # fmt: skip


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(("biomimic", *parts)).removesuffix(".__init__")


def _imports() -> dict[str, set[str]]:
    """Every biomimic module each module imports, wherever in the file the import stands."""
    modules = {_module(p): p for p in ROOT.rglob("*.py")}
    edges = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module)
                found |= {f"{node.module}.{a.name}" for a in node.names}
        edges[name] = {m for m in found if m in modules and m not in (name, "biomimic")}
    return edges


def _layer(module: str) -> int:
    top = module.split(".")[1] if module.count(".") else "cli"
    return LAYERS.index(top)


def test_every_package_has_a_layer():
    tops = {_module(p).split(".")[1] for p in ROOT.rglob("*.py") if _module(p) != "biomimic"}
    assert tops <= set(LAYERS), tops - set(LAYERS)


def test_no_import_goes_up_a_layer():
    upward = [f"{a} -> {b}" for a, bs in _imports().items() if a != "biomimic" for b in bs if _layer(b) > _layer(a)]
    assert not upward


def test_no_import_circle():
    edges = _imports()  # a module importing its own package counts: the package imports it back
    state, stack, circles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                circles.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)
    assert not circles, "\n".join(" -> ".join(c) for c in circles)
