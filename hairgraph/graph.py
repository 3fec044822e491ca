"""The graph model: node instances with stable readable ids, typed edges, change events.

This module owns a graph's structure and its checks at edit time: a connection between
incompatible port types, one that would close a cycle, a second wire into one input, or
an unknown port is refused with a clear ``GraphError``; a parameter value outside its
declaration is refused with a ``ParamError``. networkx keeps the topology (topological
order, cycles, descendants). Listeners get plain-Python change events an editor can
turn into redraws; the evaluator uses the same events to dirty cache keys downstream.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from .errors import GraphError, InputError, ParamError
from .registry import Registry
from .schema import MISSING, NodeType, type_name, types_compatible

NODE_ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]{0,63}$")


@dataclass
class NodeInstance:
    id: str
    type: NodeType
    params: dict[str, Any]
    ui: dict = field(default_factory=dict)

    @property
    def type_id(self) -> str:
        return self.type.type_id


@dataclass(frozen=True)
class Edge:
    src: str
    src_port: str
    dst: str
    dst_port: str

    def as_list(self) -> list[str]:
        return [self.src, self.src_port, self.dst, self.dst_port]


def _split_ref(ref: str, what: str) -> tuple[str, str]:
    if not isinstance(ref, str) or "." not in ref:
        raise GraphError(f"{what} {ref!r} must look like 'node.port'")
    a, b = ref.split(".", 1)
    return a, b


class Graph:
    """A dataflow graph of node instances. Mutate it through its methods only."""

    def __init__(self, registry: Registry, *, path=None):
        # The node types it is over: ``hairgraph.new()`` gives one over the installed packs
        # and the user's presets (``hairgraph.catalog``); this layer never picks one itself.
        if not isinstance(registry, Registry):
            raise TypeError(
                f"Graph needs a Registry (hairgraph.new() makes a graph over the installed nodes), got {registry!r}"
            )
        self.registry = registry
        self.nodes: dict[str, NodeInstance] = {}
        self._inputs: dict[tuple[str, str], Edge] = {}  # (dst, dst_port) -> edge
        self._topo = nx.DiGraph()
        self.ui: dict = {}
        self.path = path  # the file it was loaded from / saved to: inputs resolve beside it
        self._listeners: list[Callable[[str, dict], None]] = []
        self.revision = 0

    # events ------------------------------------------------------------------------
    def subscribe(self, listener: Callable[[str, dict], None]) -> Callable[[], None]:
        """``listener(event, info)`` on every change; returns an unsubscribe function.
        Events: node_added, node_removed, edge_added, edge_removed, param_changed,
        ui_changed; ``info`` always has ``"dirty"``: the node ids whose outputs changed."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener) if listener in self._listeners else None

    def _emit(self, event: str, **info) -> None:
        self.revision += 1
        for fn in list(self._listeners):
            fn(event, info)

    def downstream(self, node_id: str) -> set[str]:
        """The node and everything that depends on it."""
        return {node_id} | nx.descendants(self._topo, node_id)

    def upstream(self, node_id: str) -> set[str]:
        """Everything the node depends on (not the node itself)."""
        return nx.ancestors(self._topo, node_id)

    # nodes -------------------------------------------------------------------------
    def unique_id(self, base: str) -> str:
        base = re.sub(r"[^A-Za-z0-9_\-]", "_", base)[:56] or "node"
        if not NODE_ID_RE.match(base):
            base = "n_" + base
        if base not in self.nodes:
            return base
        i = 2
        while f"{base}_{i}" in self.nodes:
            i += 1
        return f"{base}_{i}"

    def add(self, type_id: str, id: str | None = None, *, ui: dict | None = None, **params) -> str:
        """Add a node of ``type_id``; returns its id (readable: from the type's name)."""
        nt = self.registry.get(type_id)
        node_id = id if id is not None else self.unique_id(type_id.split(".")[-1])
        if not isinstance(node_id, str) or not NODE_ID_RE.match(node_id):
            raise GraphError(f"node id {str(node_id)[:80]!r} must be a slug: letters, digits, '_' or '-'")
        if node_id in self.nodes:
            raise GraphError(f"there is already a node {node_id!r}")
        values = nt.default_params()
        for name, value in params.items():
            values[name] = self._checked_param(nt, node_id, name, value)
        missing = [n for n, p in nt.params.items() if p.default is MISSING and n not in values]
        if missing:
            raise ParamError("required parameter has no value", node=node_id, field=missing[0])
        self.nodes[node_id] = NodeInstance(node_id, nt, values, dict(ui or {}))
        self._topo.add_node(node_id)
        self._emit("node_added", node=node_id, dirty={node_id})
        return node_id

    def remove(self, node_id: str) -> None:
        self._node(node_id)
        dirty = self.downstream(node_id)
        for e in [e for e in self._inputs.values() if node_id in (e.src, e.dst)]:
            self.disconnect(e)
        del self.nodes[node_id]
        self._topo.remove_node(node_id)
        self._emit("node_removed", node=node_id, dirty=dirty)

    def rename(self, node_id: str, new_id: str) -> None:
        """Give a node another readable id; its wires follow. A node's id is not part of
        any cache key, so nothing is dirtied: only references to the old id move."""
        n = self._node(node_id)
        if new_id == node_id:
            return
        if not isinstance(new_id, str) or not NODE_ID_RE.match(new_id):
            raise GraphError(f"node id {str(new_id)[:80]!r} must be a slug: letters, digits, '_' or '-'")
        if new_id in self.nodes:
            raise GraphError(f"there is already a node {new_id!r}")

        def moved(e: Edge) -> Edge:
            return Edge(
                new_id if e.src == node_id else e.src, e.src_port, new_id if e.dst == node_id else e.dst, e.dst_port
            )

        self._inputs = {(moved(e).dst, e.dst_port): moved(e) for e in self._inputs.values()}
        self.nodes = {(new_id if k == node_id else k): v for k, v in self.nodes.items()}
        n.id = new_id
        nx.relabel_nodes(self._topo, {node_id: new_id}, copy=False)
        self._emit("node_renamed", node=new_id, old=node_id, dirty=set())

    def _node(self, node_id: str) -> NodeInstance:
        try:
            return self.nodes[node_id]
        except (KeyError, TypeError):
            raise GraphError(f"no node {str(node_id)[:80]!r}") from None

    # parameters --------------------------------------------------------------------
    def _checked_param(self, nt: NodeType, node_id: str, name: str, value: Any) -> Any:
        p = nt.params.get(name)
        if p is None:
            raise ParamError(f"{nt.type_id} has no parameter {name!r}", node=node_id, field=name)
        try:
            return p.validate(value)
        except ParamError as e:
            raise ParamError(e.reason, node=node_id, field=name) from None

    def set(self, ref: str, value: Any) -> None:
        """``g.set("node.param", value)``: validated against the declaration."""
        node_id, name = _split_ref(ref, "parameter")
        n = self._node(node_id)
        value = self._checked_param(n.type, node_id, name, value)
        if n.params.get(name, MISSING) == value and type(n.params.get(name)) is type(value):
            return
        old = n.params.get(name, MISSING)
        n.params[name] = value
        self._emit("param_changed", node=node_id, param=name, old=old, value=value, dirty=self.downstream(node_id))

    def get(self, ref: str) -> Any:
        node_id, name = _split_ref(ref, "parameter")
        n = self._node(node_id)
        if name not in n.params:
            raise ParamError(f"{n.type_id} has no parameter {name!r}", node=node_id, field=name)
        return n.params[name]

    def apply_preset(self, node_id: str, preset_name: str) -> None:
        """Apply a parameter preset (a ``.hgpreset`` of kind "params") to a node."""
        n = self._node(node_id)
        presets = self.registry.param_presets.get(n.type_id, {})
        if preset_name not in presets:
            raise InputError(f"no parameter preset {preset_name!r} for {n.type_id}", node=node_id)
        for name, value in presets[preset_name].items():
            self.set(f"{node_id}.{name}", value)

    def set_ui(self, node_id: str, **ui) -> None:
        self._node(node_id).ui.update(ui)
        self._emit("ui_changed", node=node_id, dirty=set())

    # edges -------------------------------------------------------------------------
    def connect(self, src: str, dst: str, dst_ref: str | None = None, dst_port: str | None = None) -> Edge:
        """``g.connect("a.out", "b.in")`` (or ``connect(a, out, b, in)``)."""
        if dst_port is not None:
            s, sp, d, dp = src, dst, dst_ref, dst_port
        else:
            (s, sp), (d, dp) = _split_ref(src, "output"), _split_ref(dst, "input")
        edge = Edge(s, sp, d, dp)
        self.check_edge(edge)
        self._inputs[(d, dp)] = edge
        self._topo.add_edge(s, d)
        self._emit("edge_added", edge=edge, dirty=self.downstream(d))
        return edge

    def check_edge(self, edge: Edge) -> None:
        """Why ``edge`` cannot be added, as a GraphError; nothing if it can."""
        s, d = self._node(edge.src), self._node(edge.dst)
        out = s.type.outputs.get(edge.src_port)
        if out is None:
            raise GraphError(f"{s.type_id} has no output {edge.src_port!r}", node=edge.src, field=edge.src_port)
        inp = d.type.inputs.get(edge.dst_port)
        if inp is None:
            raise GraphError(f"{d.type_id} has no input {edge.dst_port!r}", node=edge.dst, field=edge.dst_port)
        if not types_compatible(out.type, inp.type):
            raise GraphError(
                f"cannot connect {edge.src}.{edge.src_port} ({type_name(out.type)}) to an input of type "
                f"{type_name(inp.type)}",
                node=edge.dst,
                field=edge.dst_port,
            )
        if (edge.dst, edge.dst_port) in self._inputs:
            raise GraphError("input is already connected", node=edge.dst, field=edge.dst_port)
        if edge.src == edge.dst or nx.has_path(self._topo, edge.dst, edge.src):
            raise GraphError(
                f"connecting {edge.src} to {edge.dst} would make a cycle", node=edge.dst, field=edge.dst_port
            )

    def disconnect(self, edge_or_input) -> None:
        """Remove an edge (an Edge, or the input "node.port" it feeds)."""
        if isinstance(edge_or_input, str):
            key = _split_ref(edge_or_input, "input")
        else:
            key = (edge_or_input.dst, edge_or_input.dst_port)
        edge = self._inputs.pop(key, None)
        if edge is None:
            raise GraphError(f"input {key[0]}.{key[1]} is not connected")
        if not any(e.src == edge.src and e.dst == edge.dst for e in self._inputs.values()):
            self._topo.remove_edge(edge.src, edge.dst)
        self._emit("edge_removed", edge=edge, dirty=self.downstream(edge.dst))

    @property
    def edges(self) -> list[Edge]:
        return sorted(self._inputs.values(), key=lambda e: (e.dst, e.dst_port))

    def input_edge(self, node_id: str, port: str) -> Edge | None:
        return self._inputs.get((node_id, port))

    def input_edges(self, node_id: str) -> list[Edge]:
        nt = self.nodes[node_id].type
        return [self._inputs[(node_id, p)] for p in nt.inputs if (node_id, p) in self._inputs]

    # whole-graph views -------------------------------------------------------------
    def topological_order(self) -> list[str]:
        return list(nx.lexicographical_topological_sort(self._topo))

    def sinks(self) -> list[str]:
        cached = getattr(self, "_sinks", None)
        if cached is None or cached[0] != self.revision:
            succ = self._topo.succ
            cached = (self.revision, sorted(n for n in self.nodes if not succ[n]))
            self._sinks = cached
        return list(cached[1])

    def missing_inputs(self) -> list[tuple[str, str]]:
        return [
            (nid, p)
            for nid, n in self.nodes.items()
            for p, spec in n.type.inputs.items()
            if not spec.optional and (nid, p) not in self._inputs
        ]

    def validate(self) -> None:
        """Raise the first problem that would stop a run (a missing required input)."""
        for nid, port in self.missing_inputs():
            raise GraphError("required input is not connected", node=nid, field=port)

    def copy(self) -> Graph:
        g = Graph(self.registry, path=self.path)
        g.nodes = {k: NodeInstance(v.id, v.type, copy.deepcopy(v.params), dict(v.ui)) for k, v in self.nodes.items()}
        g._inputs = dict(self._inputs)
        g._topo = self._topo.copy()
        g.ui = copy.deepcopy(self.ui)
        return g

    # scripting conveniences ------------------------------------------------------------
    def evaluate(self, *refs: str, **kwargs):
        """Pull outputs: ``g.evaluate("node.port")`` returns the value (several refs: a
        tuple); raises NodeFailed if a needed node failed. Uses the graph's evaluator,
        so repeated calls are served from its cache."""
        from .evaluate import Evaluator

        if getattr(self, "_evaluator", None) is None:
            self._evaluator = Evaluator(self, **kwargs)
        return self._evaluator.pull(*refs)

    def __repr__(self) -> str:
        return f"<Graph {len(self.nodes)} nodes, {len(self._inputs)} edges>"
