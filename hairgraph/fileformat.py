"""``.hgraph`` files: load (with the presets kept beside the file) and atomic save.

This module owns files on disk: opening one, checking the input files it names, saving
one. The document inside a file (parsing, limits, validation, migration, writing it out)
is ``hairgraph.document``, whose functions are named here too for the callers that open
files. It sits above ``presets`` (a file may use the presets in a ``presets/`` folder
beside it) and ``catalog`` (the registry a file is read against by default).
"""

from __future__ import annotations

import os
from pathlib import Path

from .cache import atomic_write_bytes
from .catalog import default_registry
from .document import (
    FORMAT,
    FORMAT_VERSION,
    MAX_FILE_BYTES,
    dumps,
    graph_from_document,
    graph_to_document,
    migrate_document,
    parse_json_document,
    read_document,
)
from .errors import InputError
from .graph import Edge, Graph
from .presets import load_presets_into
from .registry import Registry


def check_input_files(g: Graph) -> None:
    """Every input file the graph's parameters name must exist: a ``path`` parameter,
    or each entry of a ``paths`` one, relative to the graph file's folder. ``builtin:``
    values and empty strings (no file) are not files; output paths are not inputs."""
    base = Path(g.path).parent if g.path else Path.cwd()
    for nid, n in sorted(g.nodes.items()):
        for pname, param in n.type.params.items():
            kind = param.resolved_kind()
            if kind not in ("path", "paths"):
                continue
            value = n.params.get(pname, param.default)
            for f in value if kind == "paths" and isinstance(value, list) else [value]:
                if not isinstance(f, str) or not f or f.startswith("builtin:"):
                    continue
                p = Path(os.path.expanduser(f))
                if not (p if p.is_absolute() else base / p).exists():
                    raise InputError(
                        f"no such file {f!r} (relative to {base})",
                        file=str(g.path) if g.path else None,
                        node=nid,
                        field=pname,
                    )


def graph_registry_for(path: Path, registry: Registry | None) -> Registry:
    """The registry a file is read against: the shared one plus the presets kept in a
    ``presets/`` folder beside the file (how ``graphs/presets/`` reaches ``graphs/``)."""
    base = registry or default_registry()
    local = Path(path).parent / "presets"
    if local.is_dir():
        base = base.child()
        load_presets_into(base, local)
    return base


def load(path: str | Path, registry: Registry | None = None) -> Graph:
    """Read and validate a ``.hgraph`` file against ``registry`` (default: the installed
    node packs and the user's presets) plus the presets beside the file."""
    p = Path(path)
    doc = read_document(p)
    reg = graph_registry_for(p, registry)
    return graph_from_document(doc, str(p), reg, path=p)


def save(g: Graph, path: str | Path) -> None:
    """Atomic: a crash mid-save leaves the previous file intact."""
    p = Path(path)
    text = dumps(g)
    atomic_write_bytes(p, text.encode("utf-8"))
    g.path = p


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_FILE_BYTES",
    "Edge",
    "check_input_files",
    "dumps",
    "graph_from_document",
    "graph_registry_for",
    "graph_to_document",
    "load",
    "migrate_document",
    "parse_json_document",
    "read_document",
    "save",
]
