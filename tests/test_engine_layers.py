"""The engine's modules import each other in layers: no cycle, counting imports inside
functions too (only ``if TYPE_CHECKING:`` imports, which never run, are left out)."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "hairgraph"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runtime_imports(tree: ast.AST):
    """Every import statement of ``tree`` outside ``if TYPE_CHECKING:`` blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def import_graph() -> nx.DiGraph:
    """hairgraph module -> the hairgraph modules it imports (a package's own
    ``__init__`` left out as a target: importing ``hairgraph.x`` runs it first anyway)."""
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    g = nx.DiGraph()
    g.add_nodes_from(files)
    for mod, path in files.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in _runtime_imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                targets = [stem] + [f"{stem}.{a.name}" for a in node.names]
            for t in targets:
                if t in files and t != mod and files[t].name != "__init__.py":
                    g.add_edge(mod, t)
    return g


def test_the_engine_modules_import_each_other_without_a_cycle():
    g = import_graph()
    cycles = list(nx.simple_cycles(g))
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c + [c[0]]) for c in cycles[:5])


def test_the_lower_layers_never_reach_up():
    g = import_graph()
    below = {
        "hairgraph.registry": {"hairgraph.presets", "hairgraph.catalog", "hairgraph.fileformat", "hairgraph.graph"},
        "hairgraph.graph": {"hairgraph.presets", "hairgraph.catalog", "hairgraph.fileformat", "hairgraph.document"},
        "hairgraph.evaluate": {"hairgraph.graph", "hairgraph.fileformat", "hairgraph.presets", "hairgraph.catalog"},
        "hairgraph.document": {"hairgraph.presets", "hairgraph.catalog", "hairgraph.fileformat"},
        "hairgraph.presets": {"hairgraph.catalog", "hairgraph.fileformat"},
    }
    for mod, forbidden in below.items():
        reach = nx.descendants(g, mod)
        assert not reach & forbidden, f"{mod} reaches {sorted(reach & forbidden)}"


def test_a_graph_is_over_the_registry_it_is_given_and_new_gives_the_catalogs():
    import hairgraph
    from hairgraph.catalog import default_registry
    from hairgraph.graph import Graph

    with pytest.raises(TypeError, match=r"hairgraph\.new\(\)"):
        Graph(None)  # the graph layer picks no registry of its own
    g = hairgraph.new()
    assert g.registry is default_registry() and "sim.batch" in g.registry
