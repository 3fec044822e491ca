"""A shipped graph as an older hairgraph saved it, for the tests of node migrations.

A node type that gains a parameter bumps its version, and a graph saved with the old
version must load with the value that keeps its old results. ``saved_before`` writes a
shipped graph with one node's ``type_version`` lowered and the parameters that version
did not have removed, as that file would have been.
"""

from __future__ import annotations

import json
from pathlib import Path

from tests.conftest import ROOT


def saved_before(tmp_path: Path, graph: str, node: str, version: int, new_params: tuple[str, ...]) -> Path:
    """graphs/``graph``.hgraph with node ``node`` at ``version`` (the shipped file has the
    next one) and without ``new_params`` (each set in the shipped file); returns the
    written file's path."""
    doc = json.loads((ROOT / "graphs" / f"{graph}.hgraph").read_text(encoding="utf-8"))
    spec = doc["nodes"][node]
    assert spec["type_version"] == version + 1, spec["type_version"]
    spec["type_version"] = version
    for name in new_params:
        del spec["params"][name]
    path = tmp_path / f"{graph}.hgraph"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path
