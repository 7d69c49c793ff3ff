"""The import graph: layers point one way (relax < baselines < uncertainty < studies), no cycles.

Every module of the four packages is parsed with :mod:`ast` (nothing is imported). An edge is
drawn for each ``import`` and ``from ... import`` anywhere in a module (module level and inside
functions; relative imports resolved), for ``importlib.import_module("...")`` with a literal
name, and for any string literal of the form ``"pkg.mod:attr"`` or ``"pkg.mod"`` naming one of
the packages (how plug-in targets are written).

A package's ``__init__`` importing its own submodules to re-export them is not a cycle: edges
from a package to modules inside it are dropped (a submodule importing its package's
``__init__`` is then an ordinary edge, and a loop through two submodules is still found).
What those dropped edges would hide is checked on its own (:func:`init_cycles`): a module of
package P that imports P itself (``from . import lift``, ``import P``) while P's ``__init__``
imports that module, directly or through other modules, closes a loop through the ``__init__``;
the modules of a package import each other (``from .lift import ...``), not the package.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

LAYERS = ("relax", "baselines", "uncertainty", "studies")
ROOT = Path(__file__).resolve().parents[1]
_MODULE_STRING = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)(?::[A-Za-z_][\w.]*)?$")


def _module_name(root, path):
    parts = list(path.relative_to(root).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    return ".".join(parts[:-1] if is_package else parts), is_package


def _resolve(module, is_package, level, name):
    """Absolute name of ``from <level dots><name> import``, seen from ``module``."""
    if level == 0:
        return name
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _targets(tree, module, is_package, packages):
    """Names of modules (possibly ``pkg.mod.attr``) a module refers to."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            yield base
            yield from (f"{base}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = _MODULE_STRING.match(node.value)
            if (
                m
                and m.group(1).split(".")[0] in packages
                and (":" in node.value or "." in node.value)
            ):
                yield m.group(1)


def import_graph(root, packages=LAYERS, reexports=False):
    """``{module: set of modules it imports}`` over the ``packages`` under ``root``.

    ``reexports``: keep the edges from a package's ``__init__`` to its own submodules.
    """
    files = {}
    for pkg in packages:
        for path in sorted((Path(root) / pkg).rglob("*.py")):
            files[path] = _module_name(Path(root), path)
    modules = {name for name, _ in files.values()}
    graph = {}
    for path, (name, is_package) in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        edges = set()
        for target in _targets(tree, name, is_package, packages):
            # "pkg.mod.attr" names the module "pkg.mod": take the longest known prefix.
            parts = target.split(".")
            hit = next(
                (
                    ".".join(parts[:k])
                    for k in range(len(parts), 0, -1)
                    if ".".join(parts[:k]) in modules
                ),
                None,
            )
            if hit is None or hit == name:
                continue
            if is_package and hit.startswith(name + ".") and not reexports:
                continue  # a package re-exporting its own submodules
            edges.add(hit)
        graph[name] = edges
    return graph


def upward_imports(graph, layers=LAYERS):
    """``(importer, imported)`` pairs where a lower layer imports a higher one."""
    rank = {pkg: k for k, pkg in enumerate(layers)}
    return sorted(
        (a, b)
        for a, targets in graph.items()
        for b in targets
        if rank[a.split(".")[0]] < rank[b.split(".")[0]]
    )


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def init_cycles(root, packages=LAYERS):
    """Cycles through a package's ``__init__``: the strongly connected components, with the
    re-export edges kept, that hold a package and a module inside it (each sorted)."""
    return [
        comp
        for comp in cycles(import_graph(root, packages, reexports=True))
        if any(m.startswith(p + ".") for p in comp for m in comp)
    ]


@pytest.fixture(scope="module")
def graph():
    return import_graph(ROOT)


def test_the_graph_covers_every_layer(graph):
    assert {m.split(".")[0] for m in graph} == set(LAYERS)
    assert "relax.diagnostics" in graph["relax.calibrate"]  # an edge the parser must see


def test_no_upward_import(graph):
    assert upward_imports(graph) == []


def test_no_import_cycle(graph):
    assert cycles(graph) == []


def test_no_cycle_through_a_package_init():
    assert init_cycles(ROOT) == []


def _write(root, files):
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_checker_reports_an_upward_import_and_a_cycle(tmp_path):
    _write(
        tmp_path,
        {
            "relax/__init__.py": "from .a import f\n",
            "relax/a.py": "def f():\n    from baselines import m  # lazy, upward\n    return m\n",
            "relax/b.py": "from . import c\n",
            "relax/c.py": "import relax.b\n",
            "relax/d.py": 'import importlib\nX = importlib.import_module("uncertainty.u")\n',
            "relax/e.py": 'TARGET = "studies.s:run"\n',
            "baselines/__init__.py": "",
            "baselines/m.py": "from relax.a import f\n",
            "uncertainty/__init__.py": "",
            "uncertainty/u.py": "",
            "studies/__init__.py": "",
            "studies/s.py": "from ..relax import a\n",
        },
    )
    g = import_graph(tmp_path)
    assert upward_imports(g) == [
        ("relax.a", "baselines"),
        ("relax.a", "baselines.m"),
        ("relax.d", "uncertainty.u"),
        ("relax.e", "studies.s"),
    ]
    # relax.a -> baselines.m -> relax.a (through a lazy import), and relax.b <-> relax.c
    assert cycles(g) == [["baselines.m", "relax.a"], ["relax.b", "relax.c"]]


def test_a_package_reexporting_its_submodules_is_no_cycle(tmp_path):
    _write(
        tmp_path,
        {
            "relax/__init__.py": "from .a import f\nfrom .b import g\n",
            "relax/a.py": "from .b import g\ndef f():\n    return g\n",
            "relax/b.py": "import relax.a as _a\ng = 1\n",
        },
    )
    g = import_graph(tmp_path, packages=("relax",))
    assert g["relax"] == set()
    assert cycles(g) == [["relax.a", "relax.b"]]


def test_the_checker_reports_a_cycle_through_a_package_init(tmp_path):
    """relax.sdp's former loop: its __init__ imports a module that imports the package back."""
    _write(
        tmp_path,
        {
            "relax/__init__.py": "",
            "relax/sdp/__init__.py": "from .a import f\n",
            "relax/sdp/a.py": "from .b import g\ndef f():\n    return g\n",
            "relax/sdp/b.py": "from . import lift\ng = lift.h\n",  # imports the package
            "relax/sdp/lift.py": "h = 1\n",
            "relax/ok/__init__.py": "from .a import f\n",
            "relax/ok/a.py": "from .lift import h as f\n",  # the module, not the package
            "relax/ok/lift.py": "h = 1\n",
        },
    )
    assert cycles(import_graph(tmp_path, packages=("relax",))) == []  # hidden by the drop
    found = init_cycles(tmp_path, packages=("relax",))
    assert found == [["relax.sdp", "relax.sdp.a", "relax.sdp.b"]]
