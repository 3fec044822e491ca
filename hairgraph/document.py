"""The ``.hgraph`` document, version 1: safe parsing, limits, validation, migration.

This module owns turning the bytes of a file into a ``Graph`` and back, with no file
system beyond reading one file: a file is UTF-8 JSON: ``{"format": "hgraph",
"version": 1, "nodes": {ID: {"type": TYPE_ID, "type_version": N, "params": {...}}},
"edges": [[SRC, SRC_PORT, DST, DST_PORT], ...], "ui": {...}}``. Parsing never runs code
from the file, never imports a module it names and never unpickles: node types are
looked up by id in the registry it is given, parameters are JSON values checked against
their declarations. Every problem is an ``InputError`` naming the file, the node and the
field. Limits (file size, node count, nesting) make hostile files fail fast. Older
format versions are upgraded by the declared ``FORMAT_MIGRATIONS``; older node type
versions by each node type's own ``migrations``. Presets (``hairgraph.presets``) are
documents too; ``hairgraph.fileformat`` opens a file with the presets beside it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import GraphError, InputError, ParamError
from .graph import NODE_ID_RE, Graph
from .registry import Registry

FORMAT = "hgraph"
FORMAT_VERSION = 1
MAX_FILE_BYTES = 32 << 20
MAX_NODES = 20_000
MAX_EDGES = 100_000
MAX_DEPTH = 48


def _reject_constant(name: str):
    raise ValueError(f"{name} is not allowed (JSON numbers must be finite)")


def _finite_float(s: str) -> float:
    v = float(s)
    if not math.isfinite(v):
        raise ValueError(f"number {s[:40]} is too large")
    return v


def parse_json_document(blob: bytes | str, name: str, *, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """Strict, bounded JSON: UTF-8, finite numbers, limited size and nesting."""
    if isinstance(blob, bytes):
        if len(blob) > max_bytes:
            raise InputError(f"file is {len(blob) >> 20} MiB, above the {max_bytes >> 20} MiB limit", file=name)
        try:
            text = blob.decode("utf-8-sig")
        except UnicodeDecodeError as e:
            raise InputError(f"not UTF-8 text (byte {e.start})", file=name) from None
    else:
        text = blob
        if len(text) > max_bytes:
            raise InputError(f"document above the {max_bytes >> 20} MiB limit", file=name)
    # Nesting is checked before parsing: json's recursion on 10^6 '[' would be slow or
    # crash, and no valid document of ours is deeper than a few levels.
    depth = _max_depth(text)
    if depth > MAX_DEPTH:
        raise InputError(f"nested {depth} levels deep, more than the {MAX_DEPTH} allowed", file=name)
    try:
        return json.loads(text, parse_constant=_reject_constant, parse_float=_finite_float)
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}", file=name) from None
    except (ValueError, RecursionError) as e:
        raise InputError(f"not valid JSON: {e}", file=name) from None


def _max_depth(text: str) -> int:
    depth = best = 0
    in_str = esc = False
    # A plain scan is fast enough for the size limit (tens of MB/s) and exact for JSON.
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > best:
                best = depth
                if best > MAX_DEPTH:
                    return best
        elif ch in "]}":
            depth -= 1
    return best


def read_document(path: str | Path, *, max_bytes: int = MAX_FILE_BYTES) -> Any:
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise InputError(f"file is {size >> 20} MiB, above the {max_bytes >> 20} MiB limit", file=str(p))
        blob = p.read_bytes()
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError("no such file", file=str(p)) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a file", file=str(p)) from None
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror or e}", file=str(p)) from None
    return parse_json_document(blob, str(p), max_bytes=max_bytes)


# -- migrations -------------------------------------------------------------------------


def _v0_to_v1(doc: dict) -> dict:
    """Version 0 (the pre-release format) kept nodes as a list and edges as
    ``{"from": "a.port", "to": "b.port"}``; version 1 keys nodes by id and stores edges
    as 4-lists so that diffs of saved files stay small and ids stay readable."""
    nodes = doc.get("nodes")
    links = doc.get("links", [])
    if not isinstance(nodes, list) or not isinstance(links, list):
        raise ValueError("version 0 needs 'nodes' and 'links' lists")
    out_nodes = {}
    for n in nodes:
        if not isinstance(n, dict) or not isinstance(n.get("id"), str):
            raise ValueError("a version 0 node needs an 'id'")
        out_nodes[n["id"]] = {k: v for k, v in n.items() if k != "id"}
    edges = []
    for link in links:
        if not isinstance(link, dict) or not isinstance(link.get("from"), str) or not isinstance(link.get("to"), str):
            raise ValueError("a version 0 link needs 'from' and 'to' strings")
        a, _, ap = link["from"].partition(".")
        b, _, bp = link["to"].partition(".")
        edges.append([a, ap, b, bp])
    return {"format": FORMAT, "version": 1, "nodes": out_nodes, "edges": edges, "ui": doc.get("ui", {})}


# {from_version: rule}; each rule turns version N into N+1.
FORMAT_MIGRATIONS: dict[int, Callable[[dict], dict]] = {0: _v0_to_v1}


def migrate_document(doc: dict, name: str, *, fmt: str = FORMAT, current: int = FORMAT_VERSION, rules=None) -> dict:
    rules = FORMAT_MIGRATIONS if rules is None else rules
    if not isinstance(doc, dict):
        raise InputError(f"expected a JSON object, got {type(doc).__name__}", file=name)
    if doc.get("format") != fmt:
        raise InputError(
            f"not a {fmt} file (its 'format' is {str(doc.get('format'))[:40]!r})", file=name, field="format"
        )
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise InputError("'version' must be an integer", file=name, field="version")
    if version > current:
        raise InputError(
            f"written by a newer hairgraph (format version {version}; this one reads up to {current}): upgrade hairgraph",
            file=name,
            field="version",
        )
    while version < current:
        rule = rules.get(version)
        if rule is None:
            raise InputError(f"format version {version} is too old to migrate", file=name, field="version")
        try:
            doc = rule(doc)
        except (ValueError, TypeError, KeyError, AttributeError) as e:
            raise InputError(f"cannot migrate from version {version}: {e}", file=name, field="version") from None
        version = doc["version"]
    return doc


# -- document <-> graph ------------------------------------------------------------------


def graph_from_document(doc: Any, name: str, registry: Registry, *, path=None) -> Graph:
    doc = migrate_document(doc, name)
    unknown = set(doc) - {"format", "version", "nodes", "edges", "ui"}
    if unknown:
        raise InputError(f"unknown top-level field {sorted(unknown)[0]!r}", file=name)
    nodes = doc.get("nodes", {})
    edges = doc.get("edges", [])
    ui = doc.get("ui", {})
    if not isinstance(nodes, dict):
        raise InputError("'nodes' must be an object of id: node", file=name, field="nodes")
    if not isinstance(edges, list):
        raise InputError("'edges' must be a list", file=name, field="edges")
    if not isinstance(ui, dict):
        raise InputError("'ui' must be an object", file=name, field="ui")
    if len(nodes) > MAX_NODES:
        raise InputError(f"{len(nodes)} nodes, more than the {MAX_NODES} allowed", file=name, field="nodes")
    if len(edges) > MAX_EDGES:
        raise InputError(f"{len(edges)} edges, more than the {MAX_EDGES} allowed", file=name, field="edges")

    g = Graph(registry, path=path)
    for nid, spec in nodes.items():
        if not NODE_ID_RE.match(nid):
            raise InputError(f"node id {nid[:80]!r} must be a slug: letters, digits, '_' or '-'", file=name)
        if not isinstance(spec, dict):
            raise InputError("a node must be an object", file=name, node=nid)
        extra = set(spec) - {"type", "type_version", "params", "ui"}
        if extra:
            raise InputError(f"unknown field {sorted(extra)[0]!r}", file=name, node=nid)
        type_id = spec.get("type")
        if not isinstance(type_id, str):
            raise InputError("'type' must be a node type id string", file=name, node=nid, field="type")
        if type_id not in registry:
            raise InputError(f"unknown node type {type_id[:80]!r}", file=name, node=nid, field="type")
        nt = registry.get(type_id)
        params = spec.get("params", {})
        if not isinstance(params, dict):
            raise InputError("'params' must be an object", file=name, node=nid, field="params")
        tv = spec.get("type_version", nt.version)
        if isinstance(tv, bool) or not isinstance(tv, int) or tv < 1:
            raise InputError("'type_version' must be a positive integer", file=name, node=nid, field="type_version")
        if tv > nt.version:
            raise InputError(
                f"saved with {type_id} version {tv}; this hairgraph has version {nt.version}: upgrade hairgraph",
                file=name,
                node=nid,
                field="type_version",
            )
        while tv < nt.version:
            # A version bump that changed only what the node computes (its cache key) keeps
            # its parameters: no rule means the parameters carry over as they are, and any
            # that no longer fit are reported by the validation below.
            rule = nt.migrations.get(tv)
            if rule is not None:
                try:
                    params = rule(dict(params))
                except (KeyError, TypeError, ValueError) as e:
                    raise InputError(
                        f"cannot migrate {type_id} from version {tv}: {e}", file=name, node=nid, field="params"
                    ) from None
            tv += 1
        node_ui = spec.get("ui", {})
        if not isinstance(node_ui, dict):
            raise InputError("'ui' must be an object", file=name, node=nid, field="ui")
        try:
            g.add(type_id, nid, ui=node_ui, **params)
        except ParamError as e:
            raise InputError(e.reason, file=name, node=nid, field=e.field) from None
        except InputError as e:
            raise InputError(e.reason, file=name, node=e.node or nid, field=e.field) from None
    for i, e in enumerate(edges):
        if not (isinstance(e, list) and len(e) == 4 and all(isinstance(x, str) for x in e)):
            raise InputError("an edge must be [src, src_port, dst, dst_port] strings", file=name, field=f"edges[{i}]")
        for nid in (e[0], e[2]):
            if nid not in g.nodes:
                raise InputError(f"edge {i} names no node {nid[:80]!r}", file=name, field=f"edges[{i}]")
        try:
            g.connect(*e)
        except GraphError as err:
            raise InputError(err.reason, file=name, node=err.node, field=err.field) from None
    g.ui = ui
    return g


def graph_to_document(g: Graph) -> dict:
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "nodes": {
            nid: {
                "type": n.type_id,
                "type_version": n.type.version,
                "params": n.params,
                **({"ui": n.ui} if n.ui else {}),
            }
            for nid, n in sorted(g.nodes.items())
        },
        "edges": [e.as_list() for e in g.edges],
        "ui": g.ui,
    }


def dumps(g: Graph) -> str:
    return json.dumps(graph_to_document(g), indent=2, sort_keys=False, allow_nan=False) + "\n"
