"""The scripting API for users' own scripts: load, build, change, evaluate, save.

    import hairgraph
    g = hairgraph.load("graphs/wind_demo.hgraph")   # or hairgraph.new()
    head = g.add("mesh.load_head")                  # returns the new node's id
    g.connect(f"{head}.head", "strands.head")
    g.set("strands.links", 24)
    model = g.evaluate("strands.model")              # lazy: repeated pulls hit the cache
    hairgraph.save(g, "mine.hgraph")                 # atomic

Everything here is a thin, documented face over ``graph``, ``fileformat``, ``catalog`` and
``evaluate``; it adds no behaviour of its own.
"""

from __future__ import annotations

from pathlib import Path

from .catalog import default_registry
from .fileformat import load as _load
from .fileformat import save as _save
from .graph import Graph
from .registry import Registry


def load(path: str | Path, registry: Registry | None = None) -> Graph:
    """Read a ``.hgraph`` file (validated; raises ``InputError`` naming what is wrong)."""
    return _load(path, registry)


def save(graph: Graph, path: str | Path) -> None:
    """Write ``graph`` to ``path`` atomically."""
    _save(graph, path)


def new(registry: Registry | None = None) -> Graph:
    """An empty graph over ``registry`` (default: the installed node types and the user's presets)."""
    return Graph(registry or default_registry())


__all__ = ["Graph", "load", "save", "new"]
