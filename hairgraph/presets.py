"""Presets, the way users share work: ``.hgpreset`` JSON files of two kinds.

``{"format": "hgpreset", "version": 1, "kind": "params", "name": SLUG, "node_type": ID,
"params": {...}}`` is a named set of parameter values for one node type.
``{"format": "hgpreset", "version": 1, "kind": "subgraph", "name": SLUG, "type_id":
"preset.NAME", "doc": ..., "nodes": {...}, "edges": [...], "inputs": {NAME: [NODE,
PORT]}, "outputs": {NAME: [NODE, PORT]}, "params": {NAME: [NODE, PARAM]}}`` is a group of
nodes usable as one node in any graph: its ports and parameters are the inner ones it
exposes, with their declared types, ranges and docs. This module owns reading both
kinds (with the same safety rules as ``.hgraph``: no code, no imports, no pickles),
turning a subgraph preset into a ``NodeType``, and writing presets atomically.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from .cache import atomic_write_bytes
from .document import graph_from_document, migrate_document, read_document
from .errors import InputError
from .graph import NODE_ID_RE, Graph
from .registry import Registry
from .schema import TYPE_ID_RE, In, NodeType, Out, Param

PRESET_FORMAT = "hgpreset"
PRESET_VERSION = 1
PRESET_MIGRATIONS: dict = {}


def read_preset(path: Path) -> dict:
    doc = read_document(path, max_bytes=4 << 20)
    return migrate_document(doc, str(path), fmt=PRESET_FORMAT, current=PRESET_VERSION, rules=PRESET_MIGRATIONS)


def load_presets_into(registry: Registry, folder: Path) -> None:
    """Every ``*.hgpreset`` in ``folder`` (sorted, so the order is stable): a bad one is
    an InputError naming its file."""
    for p in sorted(folder.glob("*.hgpreset")):
        add_preset(registry, read_preset(p), str(p))


def add_preset(registry: Registry, doc: dict, name: str) -> None:
    kind = doc.get("kind")
    pname = doc.get("name")
    if not isinstance(pname, str) or not NODE_ID_RE.match(pname):
        raise InputError("'name' must be a slug", file=name, field="name")
    if kind == "params":
        type_id = doc.get("node_type")
        if not isinstance(type_id, str) or type_id not in registry:
            raise InputError(f"unknown node type {str(type_id)[:80]!r}", file=name, field="node_type")
        nt = registry.get(type_id)
        params = doc.get("params")
        if not isinstance(params, dict):
            raise InputError("'params' must be an object", file=name, field="params")
        checked = {}
        for k, v in params.items():
            if k not in nt.params:
                raise InputError(f"{type_id} has no parameter {k!r}", file=name, field=f"params.{k}")
            try:
                checked[k] = nt.params[k].validate(v)
            except InputError as e:
                raise InputError(e.reason, file=name, field=f"params.{k}") from None
        registry.param_presets.setdefault(type_id, {})[pname] = checked
    elif kind == "subgraph":
        registry.register(subgraph_node_type(doc, name, registry), source=f"preset:{Path(name).name}", replace=True)
    else:
        raise InputError("'kind' must be 'params' or 'subgraph'", file=name, field="kind")


def _pair(v: Any, name: str, field: str) -> tuple[str, str]:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, str) for x in v)):
        raise InputError("must be [node, name]", file=name, field=field)
    return v[0], v[1]


def subgraph_node_type(doc: dict, name: str, registry: Registry) -> NodeType:
    type_id = doc.get("type_id")
    if not isinstance(type_id, str) or not TYPE_ID_RE.match(type_id) or not type_id.startswith("preset."):
        raise InputError("'type_id' must look like 'preset.name'", file=name, field="type_id")
    if type_id in registry and not registry.get(type_id).source.startswith("preset:"):
        raise InputError(f"{type_id!r} is a built-in node type", file=name, field="type_id")
    inner_doc = {"format": "hgraph", "version": 1, "nodes": doc.get("nodes", {}), "edges": doc.get("edges", [])}
    inner = graph_from_document(inner_doc, name, registry)  # validates the inner nodes and wiring
    sections = {k: doc.get(k, {}) for k in ("inputs", "outputs", "params")}
    for k, v in sections.items():
        if not isinstance(v, dict):
            raise InputError(f"'{k}' must be an object", file=name, field=k)

    inputs: dict[str, In] = {}
    input_map: dict[str, tuple[str, str]] = {}
    for pname, ref in sections["inputs"].items():
        nid, port = _pair(ref, name, f"inputs.{pname}")
        spec = inner.nodes.get(nid).type.inputs.get(port) if nid in inner.nodes else None
        if spec is None or inner.input_edge(nid, port) is not None:
            raise InputError(f"{nid}.{port} is not a free input of the subgraph", file=name, field=f"inputs.{pname}")
        inputs[pname] = In(spec.type, spec.doc, spec.optional, pname)
        input_map[pname] = (nid, port)
    outputs: dict[str, Out] = {}
    output_map: dict[str, tuple[str, str]] = {}
    for pname, ref in sections["outputs"].items():
        nid, port = _pair(ref, name, f"outputs.{pname}")
        spec = inner.nodes.get(nid).type.outputs.get(port) if nid in inner.nodes else None
        if spec is None:
            raise InputError(f"{nid}.{port} is not an output of the subgraph", file=name, field=f"outputs.{pname}")
        outputs[pname] = Out(spec.type, spec.doc, pname)
        output_map[pname] = (nid, port)
    if not outputs:
        raise InputError("a subgraph preset must expose at least one output", file=name, field="outputs")
    params: dict[str, Param] = {}
    param_map: dict[str, tuple[str, str]] = {}
    for pname, ref in sections["params"].items():
        nid, prm = _pair(ref, name, f"params.{pname}")
        spec = inner.nodes.get(nid).type.params.get(prm) if nid in inner.nodes else None
        if spec is None:
            raise InputError(f"{nid}.{prm} is not a parameter of the subgraph", file=name, field=f"params.{pname}")
        params[pname] = Param(**{**spec.__dict__, "name": pname, "default": inner.nodes[nid].params[prm]})
    for pname, ref in sections["params"].items():
        param_map[pname] = tuple(ref)
    missing = [f"{nid}.{p}" for nid, p in inner.missing_inputs() if (nid, p) not in set(input_map.values())]
    if missing:
        raise InputError(f"inner input {missing[0]} is neither connected nor exposed", file=name, field="inputs")

    canonical = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    content_hash = hashlib.sha256(canonical.encode()).hexdigest()[:16]

    class SubgraphNode:
        def compute(self, ctx=None, **kwargs):
            return run_subgraph(inner, input_map, output_map, param_map, kwargs, ctx)

    SubgraphNode.__name__ = f"Subgraph_{type_id.split('.', 1)[1]}"
    nt = NodeType(
        type_id=type_id,
        version=int(doc.get("type_version", 1)) if isinstance(doc.get("type_version", 1), int) else 1,
        cls=SubgraphNode,
        category=str(doc.get("category", "Presets"))[:64],
        doc=str(doc.get("doc", ""))[:500],
        inputs=inputs,
        outputs=outputs,
        params=params,
        wants_context=True,
        source=f"preset:{Path(name).name}",
        content_hash=content_hash,  # part of the cache key: editing the preset dirties its nodes
        preset_document=doc,
    )
    return nt


def run_subgraph(inner: Graph, input_map, output_map, param_map, kwargs, ctx) -> dict:
    from .evaluate import Evaluator

    g = inner.copy()
    for pname, (nid, prm) in param_map.items():
        if pname in kwargs:
            g.set(f"{nid}.{prm}", kwargs[pname])
    feeds = {input_map[p]: kwargs.get(p) for p in input_map}
    ev = Evaluator(g, disk=None, base_dir=ctx.base_dir if ctx else None, out_dir=ctx.out_dir if ctx else None)
    ev.feeds = feeds
    if ctx is not None:
        ev.cancel_event = ctx._cancel
        ev.subscribe(
            lambda event, info: (
                ctx.progress(info["fraction"], f"{info['node']}: {info['message']}")
                if event == "node_progress"
                else None
            )
        )
    refs = [f"{nid}.{port}" for nid, port in output_map.values()]
    values = ev.pull(*refs)
    if len(refs) == 1:
        values = (values,)
    return dict(zip(output_map, values))


def save_preset(doc: dict, path: str | Path) -> None:
    atomic_write_bytes(Path(path), (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode())


def subgraph_preset_from(graph: Graph, node_ids: list[str], name: str, *, doc: str = "") -> dict:
    """A subgraph preset document from a selection: edges into the selection become
    exposed inputs, outputs that leave it (or every output of its sinks) exposed outputs."""
    sel = set(node_ids)
    from .document import graph_to_document

    full = graph_to_document(graph)
    nodes = {k: v for k, v in full["nodes"].items() if k in sel}
    edges = [e for e in full["edges"] if e[0] in sel and e[2] in sel]
    inputs, outputs = {}, {}
    for e in full["edges"]:
        if e[2] in sel and e[0] not in sel:
            inputs[f"{e[2]}_{e[3]}"] = [e[2], e[3]]
        if e[0] in sel and e[2] not in sel:
            outputs[f"{e[0]}_{e[1]}"] = [e[0], e[1]]
    for nid in sel:
        for port, spec in graph.nodes[nid].type.inputs.items():
            if graph.input_edge(nid, port) is None and not spec.optional:
                inputs.setdefault(f"{nid}_{port}", [nid, port])
    if not outputs:
        internal_src = {e[0] for e in edges}
        for nid in sorted(sel - internal_src):
            for port in graph.nodes[nid].type.outputs:
                outputs[f"{nid}_{port}"] = [nid, port]
    return {
        "format": PRESET_FORMAT,
        "version": PRESET_VERSION,
        "kind": "subgraph",
        "name": name,
        "type_id": f"preset.{name}",
        "doc": doc,
        "nodes": nodes,
        "edges": edges,
        "inputs": inputs,
        "outputs": outputs,
        "params": {},
    }
