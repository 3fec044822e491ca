"""The one way the test suite shrinks a shipped graph: its own ``ui.test_overrides``.

Each shipped ``.hgraph`` names the smaller settings the suite runs it with (fewer
designs, a shorter simulation, fewer links, smaller frames) in ``ui.test_overrides``
({"node.param": value}). Tests apply them through these helpers only: as ``--set``
arguments, exactly as a user would on the command line, or on a loaded Graph.
"""

from __future__ import annotations

import json
from pathlib import Path


def overrides_of(path: str | Path) -> dict:
    """{"node.param": value}: the graph file's ``ui.test_overrides`` (empty if it has none)."""
    return json.loads(Path(path).read_text()).get("ui", {}).get("test_overrides", {})


def set_args(path: str | Path) -> list[str]:
    """``["--set", "node.param=JSON", ...]`` for the graph file's test overrides."""
    return [a for k, v in overrides_of(path).items() for a in ("--set", f"{k}={json.dumps(v)}")]


def shrink(graph, path: str | Path | None = None, only: tuple[str, ...] = ()):
    """Apply the test overrides of ``path`` (default: the graph's own file) to ``graph``,
    in place (through ``Graph.set``, so every value is checked); returns the graph.
    ``only``: apply just those whose "node.param" starts with one of these prefixes
    (a smaller database, say, with the shipped frames)."""
    for ref, value in overrides_of(path or graph.path).items():
        if not only or ref.startswith(only):
            graph.set(ref, value)
    return graph


def small_graph(path: str | Path):
    """The shipped graph at ``path``, loaded and shrunk."""
    import hairgraph

    return shrink(hairgraph.load(path), path)
