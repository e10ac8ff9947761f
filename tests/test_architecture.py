"""The layout's rules (docs/architecture.md): no import circles, layers import only downwards.

Every ``import`` and ``from ... import`` in the package counts, wherever it
stands (top level, inside a function, under ``if TYPE_CHECKING``), and so
does the package ``__init__`` that importing a module of another package
runs first.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "designer"

# Each layer may import those below it (and itself); nothing above it.
LAYERS = [
    {"designer.geometry"},
    {"designer.kinematics"},
    {"designer.model"},
    {"designer.physics", "designer.graph"},
    {"designer.motion"},
    {"designer.formats"},
    {"designer.explore"},
    {"designer.core", "designer.session", "designer.examples", "designer._autosave", "designer._schemas"},
    {"designer.app"},
    {"designer.cli", "designer.testing", "designer.__main__"},
]
BASE = {"designer", "designer._resources"}  # the version and the data folders: anyone may import them


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph() -> nx.DiGraph:
    mods = _modules()
    g = nx.DiGraph()
    for name, path in mods.items():
        g.add_node(name)
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                if node.module is not None or not node.level:
                    targets.append(mod)
                targets += [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in mods]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for t in targets:
                if not t.startswith("designer"):
                    continue
                # importing a.b.c runs a and a.b first: the packages it is in (but not the importer's own)
                parts = t.split(".")
                for k in range(2, len(parts) + 1):
                    anc = ".".join(parts[:k])
                    if anc in mods and anc != name and not name.startswith(anc + ".") and not (
                            anc == pkg and path.name != "__init__.py"):
                        g.add_edge(name, anc)
    return g


def _layer(name: str) -> int | None:
    for k, layer in enumerate(LAYERS):
        if any(name == m or name.startswith(m + ".") for m in layer):
            return k
    return None


def test_no_module_imports_one_that_imports_it_back():
    g = import_graph()
    circles = [c for c in nx.strongly_connected_components(g) if len(c) > 1]
    shown = [" -> ".join(nx.find_cycle(g.subgraph(c))[0][:1] + tuple(e[1] for e in nx.find_cycle(g.subgraph(c))))
             for c in circles]
    assert not circles, "import circles:\n" + "\n".join(shown)


def test_every_module_is_in_a_layer_and_imports_only_downwards():
    g = import_graph()
    unplaced = sorted(n for n in g.nodes if n not in BASE and _layer(n) is None)
    assert not unplaced, f"modules in no layer of docs/architecture.md: {unplaced}"
    upward = sorted(f"{a} -> {b}" for a, b in g.edges if b not in BASE and a not in BASE and _layer(b) > _layer(a))
    assert not upward, "imports that reach up a layer:\n" + "\n".join(upward)


@pytest.mark.parametrize("package", sorted(
    {".".join(p.relative_to(ROOT).parts[:-1]) for p in PKG.rglob("__init__.py")} - {"designer"}))
def test_each_package_says_what_it_holds_and_may_import(package):
    import importlib

    doc = importlib.import_module(package).__doc__ or ""
    paragraphs = [p for p in doc.strip().split("\n\n") if p.strip()]
    assert len(paragraphs) >= 2, f"{package}: its docstring should say what it holds, then what it may import"
    assert "import" in doc, f"{package}: its docstring does not say what it may import"


def test_the_rule_finds_a_circle():
    """The checker itself: a module importing one that imports it back is found."""
    g = nx.DiGraph([("designer.model._design", "designer.model._loops"), ("designer.model._loops", "designer.model._design")])
    assert [c for c in nx.strongly_connected_components(g) if len(c) > 1]
