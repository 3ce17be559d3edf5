"""The import graph of ``app/``: no cycles, no upward imports from the domain core.

Every ``import`` counts — at module level and inside functions (a deferred import hides a cycle
from Python, not from a reader) — except those under ``if TYPE_CHECKING:``, which never run.
A package's ``__init__`` re-exporting its own submodules is not a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parents[1] / "app"

#: The pure domain core: it knows nothing of HTTP, SQL, queues or devices (``app.campaigns``
#: runs a campaign on the batched twin: domain too).
CORE = ("app.core", "app.analysis", "app.mismatch", "app.nn", "app.campaigns", "app.compensator")
#: What the core must never import.
ABOVE_CORE = (
    "app.services",
    "app.storage",
    "app.jobs",
    "app.web",
    "app.reports",
    "app.devices",
    "app.cli",
    "app.replication",
    "app.plots",
    "app.assessment",
)


def _modules(root: Path = APP) -> dict[str, Path]:
    mods = {}
    for p in root.rglob("*.py"):
        parts = p.relative_to(root.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = p
    return mods


class _Imports(ast.NodeVisitor):
    def __init__(self, module: str, is_package: bool):
        self.module, self.is_package = module, is_package
        self.targets: set[str] = set()

    def visit_If(self, node: ast.If) -> None:
        if "TYPE_CHECKING" in ast.unparse(node.test):
            for n in node.orelse:
                self.visit(n)
            return
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        self.targets.update(a.name for a in node.names)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = self.module.split(".")
            if not self.is_package:
                base = base[:-1]
            base = base[: len(base) - (node.level - 1)]
            mod = ".".join([*base, *([node.module] if node.module else [])])
        else:
            mod = node.module or ""
        self.targets.add(mod)
        self.targets.update(f"{mod}.{a.name}" for a in node.names)


def import_graph(root: Path = APP) -> dict[str, set[str]]:
    """module → the ``app`` modules it imports (names resolved to the nearest module)."""
    mods = _modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        v = _Imports(name, path.name == "__init__.py")
        v.visit(ast.parse(path.read_text(), str(path)))
        deps = set()
        for t in v.targets:
            while t and t not in mods:
                t = t.rpartition(".")[0]
            # a package importing its own submodules (re-exports) is not a cycle
            if t and t != name and not (path.name == "__init__.py" and t.startswith(name + ".")):
                deps.add(t)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_the_graph_sees_deferred_imports_and_skips_type_checking(tmp_path):
    pkg = tmp_path / "app"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .a import x\n")
    (pkg / "sub" / "a.py").write_text("def f():\n    from .b import y\n")
    (pkg / "sub" / "b.py").write_text("from . import a\nx = 1\n")
    (pkg / "sub" / "c.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n"
    )
    g = import_graph(pkg)
    assert g["app.sub.a"] == {"app.sub.b"}  # the deferred import counts
    assert g["app.sub.c"] == set()  # type-only imports do not
    assert g["app.sub"] == set()  # a package re-exporting its own submodule
    assert cycles(g) == [["app.sub.a", "app.sub.b"]]


def test_app_has_no_import_cycle():
    found = cycles(import_graph())
    assert not found, "import cycles in app/: " + "; ".join(" ↔ ".join(c) for c in found)


@pytest.mark.parametrize("layer", CORE)
def test_the_domain_core_imports_nothing_above_it(layer):
    up = sorted(
        f"{m} → {d}"
        for m, deps in import_graph().items()
        if m == layer or m.startswith(layer + ".")
        for d in deps
        if d.startswith(ABOVE_CORE)
    )
    assert not up, f"{layer} imports upward: " + ", ".join(up)


#: The layers below the front ends: the PDF reports and the services layer read through the
#: services and the storage, never through the web package.
BELOW_WEB = ("app.reports", "app.services", "app.jobs", "app.storage", "app.devices")


@pytest.mark.parametrize("layer", BELOW_WEB)
def test_nothing_below_the_web_imports_it(layer):
    up = sorted(
        f"{m} → {d}"
        for m, deps in import_graph().items()
        if m == layer or m.startswith(layer + ".")
        for d in deps
        if d == "app.web" or d.startswith("app.web.")
    )
    assert not up, f"{layer} imports the web layer: " + ", ".join(up)


def test_the_job_system_does_not_import_the_paper_script():
    """The web's training and campaigns use the compensator recipe, not ``replicate``'s module."""
    uses = sorted(
        m
        for m, deps in import_graph().items()
        if m.startswith(("app.jobs", "app.web", "app.services", "app.reports"))
        and "app.replication" in deps
    )
    assert not uses, "import app.replication: " + ", ".join(uses)
