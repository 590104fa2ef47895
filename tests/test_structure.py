"""The pipeline's folders show the order of its stages: a stage imports only the stages before it
(character -> motion -> bake -> model -> export -> validate -> cli), and the import graph of the
package's units (stage packages and top-level modules) has no cycle. Every internal import
counts, also those inside functions. The research code (experiments/ at the repository root, not
in the package) uses the library's public names only."""

import ast
import os
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "aomitsuba"
STAGES = ["character", "motion", "bake", "model", "export", "validate", "cli"]
EXPERIMENTS = PKG.parent / "experiments"        # research: outside the package, on its public API
SIBLINGS: set = set()   # none: validate checks exports (viewer, glTF), export never needs validate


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


# Deferred imports. The heavy optional dependencies load only where they are used; the CLI defers
# the stage modules it runs; library modules import the package's own modules at the top, unless
# that module loads a heavy dependency at import or importing it at the top would be a cycle.
HEAVY = ("mitsuba", "drjit", "pyrender", "moderngl", "dask", "distributed", "OpenImageIO")


def test_importing_the_cli_loads_no_heavy_dependency():
    code = f"import aomitsuba.cli, sys; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=PKG.parent, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(PKG.parent)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"`import aomitsuba.cli` loads {out.stdout.strip()}"


def _name(f: Path) -> str:
    parts = f.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _targets(name: str, f: Path, node, modules) -> list[str]:
    """The aomitsuba modules an import statement names (``from P import m``: P.m where m is a module)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "aomitsuba"]
    if node.level:
        base = name.split(".")[:len(name.split(".")) - node.level + (f.name == "__init__.py")]
        module = ".".join(base + ([node.module] if node.module else []))
    else:
        module = node.module or ""
    if module.split(".")[0] != "aomitsuba":
        return []
    return [f"{module}.{a.name}" if f"{module}.{a.name}" in modules else module for a in node.names]


def _module_level(tree) -> list:
    """Import statements run at import time (module level, also under `if` / `try`)."""
    out, todo = [], list(tree.body)
    while todo:
        s = todo.pop()
        if isinstance(s, (ast.Import, ast.ImportFrom)):
            out.append(s)
        elif isinstance(s, (ast.If, ast.Try)):
            todo += s.body + s.orelse + getattr(s, "finalbody", []) + [x for h in getattr(s, "handlers", [])
                                                                       for x in h.body]
    return out


def test_library_modules_defer_only_heavy_or_cyclic_imports():
    files = {_name(f): f for f in PKG.rglob("*.py")}
    trees = {m: ast.parse(f.read_text()) for m, f in files.items()}
    top, heavy = {}, set()
    for m, tree in trees.items():
        stmts = _module_level(tree)
        top[m] = {t for s in stmts for t in _targets(m, files[m], s, files)}
        if any((a.name if isinstance(s, ast.Import) else s.module or "").split(".")[0] in HEAVY
               for s in stmts if not (isinstance(s, ast.ImportFrom) and s.level) for a in s.names):
            heavy.add(m)

    def reaches(start, goal, parents):
        """Whether importing ``start`` runs a module that ``goal`` accepts (``parents``: also counting
        the packages that importing a module runs first)."""
        seen, todo = set(), [start]
        while todo:
            u = todo.pop()
            if u in seen or u not in files:
                continue
            seen.add(u)
            if goal(u):
                return True
            todo += top[u]
            if parents:
                todo += [u.rsplit(".", i)[0] for i in range(1, u.count("."))]
        return False

    bad = []
    for m, tree in trees.items():
        if m.startswith("aomitsuba.cli"):
            continue
        module_level = set(map(id, _module_level(tree)))
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)) or id(node) in module_level:
                continue
            for t in sorted(set(_targets(m, files[m], node, files))):
                if not (reaches(t, heavy.__contains__, True)          # it loads a heavy dependency
                        or reaches(t, m.__eq__, False)):              # at the top: an import cycle
                    bad.append(f"{files[m].relative_to(PKG.parent)}:{node.lineno} {t}")
    assert not bad, "function-level imports that belong at the top of their module:\n" + "\n".join(bad)


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _dotted(node) -> str:
    """``a.b.c`` for a chain of attributes on a name, else ''."""
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return f"{base}.{node.attr}" if base else ""
    return node.id if isinstance(node, ast.Name) else ""


def private_uses_in(tree, module: str, package: bool, where: str) -> list[str]:
    """The uses of an aomitsuba module's private name (``_x``) in the parsed module ``module``
    (``package``: it is a package's ``__init__``): imported by name (``from .m import _x``,
    ``from aomitsuba.m import _x``) or read off an imported module (``from . import m``,
    ``import aomitsuba.m as m``, ``import aomitsuba.m``; ``m._x``, ``aomitsuba.m._x``). Relative
    imports resolve against ``module``; only those landing in aomitsuba count."""
    out, modules = [], set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            here = module.split(".")
            base = here[:len(here) - node.level + package] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            if target.split(".")[0] != "aomitsuba":
                continue
            for a in node.names:
                if _private(a.name):
                    out.append(f"{where}:{node.lineno} imports {a.name}")
                if (PKG.parent / Path(*target.split("."))).is_dir():
                    modules.add(a.asname or a.name)      # `from aomitsuba.p import m`: m may be a module
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "aomitsuba":
                    if any(map(_private, a.name.split("."))):
                        out.append(f"{where}:{node.lineno} imports {a.name}")
                    modules.add(a.asname or "aomitsuba")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            owner = _dotted(node.value)
            if owner and (owner in modules or (owner.split(".")[0] == "aomitsuba" and "aomitsuba" in modules)):
                out.append(f"{where}:{node.lineno} reads {owner}.{node.attr}")
    return out


def private_uses(root: Path) -> list[str]:
    """Every use of an aomitsuba module's private name by the Python files under ``root`` (the
    package: a module using another's; the research code: any use)."""
    out = []
    for f in sorted(root.rglob("*.py")):
        module = ".".join(f.relative_to(root.parent).with_suffix("").parts)
        package = f.name == "__init__.py"
        out += private_uses_in(ast.parse(f.read_text()), module.removesuffix(".__init__"), package,
                               str(f.relative_to(root.parent)))
    return out


def test_the_private_name_scan_sees_each_form():
    src = ("from .proxy import _solve\nfrom . import spheres\nfrom ..motion import cmu as c\n"
           "from aomitsuba.model.io import _x\nimport aomitsuba.model.proxy as mp\nimport aomitsuba.bake.ao\n"
           "from experiments import common\nimport numpy as np\n"
           "spheres._posed(1); c._y; mp._z; aomitsuba.bake.ao._w; spheres.posed_skin; common._own; np._core\n")
    got = sorted(private_uses_in(ast.parse(src), "aomitsuba.model.fake", False, "f"))
    assert got == ["f:1 imports _solve", "f:4 imports _x", "f:9 reads aomitsuba.bake.ao._w", "f:9 reads c._y",
                   "f:9 reads mp._z", "f:9 reads spheres._posed"], got
    outside = sorted(private_uses_in(ast.parse(src), "experiments.fake", False, "f"))   # relative: not aomitsuba's
    assert outside == ["f:4 imports _x", "f:9 reads aomitsuba.bake.ao._w", "f:9 reads mp._z"], outside


def test_no_module_uses_another_modules_private_names():
    bad = private_uses(PKG)
    assert not bad, "\n".join(bad)


def test_the_experiments_use_no_private_name_of_the_library():
    assert (EXPERIMENTS / "__init__.py").is_file() and not (PKG / "experiments").exists()
    bad = private_uses(EXPERIMENTS)
    assert not bad, "\n".join(bad)




def module_graph() -> dict[str, set[str]]:
    """{module: modules it imports} over the package's concrete modules (function-level imports
    included; a package's ``__init__``, a re-export hub, is not a node)."""
    def name(f):
        parts = list(f.relative_to(PKG.parent).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    files = {name(f): f for f in PKG.rglob("*.py")}
    hubs = {m for m, f in files.items() if f.name == "__init__.py"}
    graph = {}
    for m, f in files.items():
        if m in hubs:
            continue
        here = m.rsplit(".", 1)[0].split(".")
        out = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = here[:len(here) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                out |= {t for t in [target] + [f"{target}.{a.name}" for a in node.names] if t in files}
            elif isinstance(node, ast.Import):
                out |= {a.name for a in node.names if a.name in files}
        graph[m] = out - hubs - {m}
    return graph


def cycles(graph) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)
    for v in list(graph):
        if v not in index:
            visit(v)
    return out


def test_no_new_import_cycle_between_modules():
    found = cycles(module_graph())
    assert not found, f"import cycles between modules: {[sorted(c) for c in found]}"
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]   # the check sees one



def switches_in(source: str, estimators) -> list[tuple[int, str]]:
    """(line, what) for each place in ``source`` that asks a model what it is instead of using
    the model protocol (aomitsuba.model.protocol): ``hasattr(model..., ...)``,
    ``isinstance(x, <estimator>)`` and ``type(x) is/== <estimator>``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        names = []
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.args:
            if node.func.id == "hasattr" and isinstance(node.args[0], ast.Name) and "model" in node.args[0].id:
                names.append("hasattr")
            if node.func.id == "isinstance" and len(node.args) == 2:
                kinds = node.args[1].elts if isinstance(node.args[1], ast.Tuple) else [node.args[1]]
                names += [k.id for k in kinds if isinstance(k, ast.Name) and k.id in estimators]
        if isinstance(node, ast.Compare) and any(isinstance(o, (ast.Is, ast.Eq)) for o in node.ops):
            names += [c.id for c in node.comparators if isinstance(c, ast.Name) and c.id in estimators]
        out += [(node.lineno, n) for n in names]
    return out


def test_no_type_switch_on_models_outside_the_model_package():
    from aomitsuba.model import ESTIMATORS
    bad = [f"{f.relative_to(PKG)}:{line} {what}" for f in PKG.rglob("*.py")
           if f.relative_to(PKG).parts[0] != "model"
           for line, what in switches_in(f.read_text(), ESTIMATORS)]
    assert not bad, bad
    probe = "hasattr(model, 'rig')\nisinstance(m, (int, ProxyAO))\ntype(m) is ClusteredAO\nm.family == 'proxy'\n"
    assert switches_in(probe, ESTIMATORS) == [(1, "hasattr"), (2, "ProxyAO"), (3, "ClusteredAO")]
