"""The pipeline's folders show the order of its stages: a stage imports only the stages before it
(character -> motion -> bake -> model -> validate / export -> experiments -> cli), and the import
graph of the package's units (stage packages and top-level modules) has no cycle. Every
internal import counts, also those inside functions."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "aomitsuba"
STAGES = ["character", "motion", "bake", "model", "validate", "export", "experiments", "cli"]
SIBLINGS = {frozenset(("validate", "export"))}   # both come after model; they may use each other


def _unit(parts: tuple) -> str:
    return parts[0] if len(parts) > 1 else parts[0].removesuffix(".py")


def imports() -> list[tuple[str, str, str]]:
    """(importing unit, imported unit, where) for every relative import inside the package."""
    out = []
    for f in PKG.rglob("*.py"):
        rel = f.relative_to(PKG).parts
        me = _unit(rel)
        pkg_depth = len(rel) - 1                       # folders below aomitsuba/
        for node in ast.walk(ast.parse(f.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.level):
                continue
            up = node.level - 1                        # folders up from the file's folder
            if up > pkg_depth:
                continue
            base = list(rel[:pkg_depth - up])
            names = (node.module.split(".") if node.module else [])
            target = base + names
            if not target:                             # `from .. import x`: x is a unit or a name
                name = node.names[0].name               # of aomitsuba/__init__.py
                target = [name if (PKG / name).is_dir() or (PKG / f"{name}.py").is_file() else "__init__"]
            out.append((me, _unit(tuple(target) + ("",)) if len(target) == 1 else target[0],
                        f"{f.relative_to(PKG.parent)}:{node.lineno}"))
    return [(a, b, w) for a, b, w in out if a != b]


def test_the_import_graph_is_read():
    edges = {(a, b) for a, b, _ in imports()}
    assert ("motion", "character") in edges and ("model", "bake") in edges and ("cli", "model") in edges
    assert ("model", "export") not in edges and ("character", "motion") not in edges


def test_stages_import_only_earlier_stages():
    bad = [(a, b, w) for a, b, w in imports() if a in STAGES and b in STAGES
           and STAGES.index(b) > STAGES.index(a) and frozenset((a, b)) not in SIBLINGS]
    assert not bad, bad


def test_no_import_cycle_between_units():
    graph = {}
    for a, b, _ in imports():
        graph.setdefault(a, set()).add(b)
    merged = {frozenset(s) for s in SIBLINGS}
    def node(u):
        return next((m for m in merged if u in m), frozenset((u,)))
    g = {}
    for a, bs in graph.items():
        for b in bs:
            if node(a) != node(b):
                g.setdefault(node(a), set()).add(node(b))
    state, stack = {}, []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in g.get(u, ()):
            if state.get(v) == 1:
                raise AssertionError("import cycle: " + " -> ".join(
                    "/".join(sorted(x)) for x in stack[stack.index(v):] + [v]))
            if v not in state:
                visit(v)
        stack.pop()
        state[u] = 2
    for u in list(g):
        if u not in state:
            visit(u)
