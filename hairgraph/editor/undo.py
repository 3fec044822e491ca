"""The editor's document: one Graph, its undo stack, and every edit as an undoable command.

Every change the user makes goes through a ``QUndoCommand`` here that calls the
Graph's own methods (add/remove/rename/connect/disconnect/set/set_ui), so the Graph stays the
single source of truth: the canvas and the panels never change themselves, they redraw
from the Graph's change events, and undo is simply the inverse Graph call. Consecutive
edits of one parameter (a slider drag) merge into one step; a move of many nodes (a
drag, or "Lay out graph") is one step; paste, "replace a wire" and "move a wire to
another input" are macros.
"""

from __future__ import annotations

import copy
import json
import time

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from hairgraph.graph import Edge, Graph
from hairgraph.schema import MISSING

CLIPBOARD_FORMAT = "hgclip"


class Document(QObject):
    """The open graph plus its undo stack; relays Graph events as a Qt signal."""

    changed = Signal(str, dict)  # (event, info) from Graph.subscribe
    reset = Signal()  # a different Graph object is now open

    def __init__(self, graph: Graph, parent=None):
        super().__init__(parent)
        self.undo = QUndoStack(self)
        self.graph = graph
        self._unsub = graph.subscribe(self._relay)

    def _relay(self, event: str, info: dict) -> None:
        self.changed.emit(event, info)

    def set_graph(self, graph: Graph) -> None:
        self._unsub()
        self.graph = graph
        self._unsub = graph.subscribe(self._relay)
        self.undo.clear()
        self.reset.emit()

    # edits -------------------------------------------------------------------------
    def add_node(self, type_id: str, pos=(0.0, 0.0), params: dict | None = None) -> str:
        cmd = AddNodeCommand(self, type_id, pos, params or {})
        self.undo.push(cmd)
        return cmd.node_id

    def remove_nodes(self, node_ids) -> None:
        ids = [n for n in node_ids if n in self.graph.nodes]
        if ids:
            self.undo.push(RemoveNodesCommand(self, ids))

    def connect(self, edge: Edge) -> None:
        """Connect, replacing whatever already feeds that input (one undo step)."""
        old = self.graph.input_edge(edge.dst, edge.dst_port)
        if old is None:
            self.undo.push(ConnectCommand(self, edge, connect=True))
            return
        self.undo.beginMacro(f"reconnect {edge.dst}.{edge.dst_port}")
        self.undo.push(ConnectCommand(self, old, connect=False))
        self.undo.push(ConnectCommand(self, edge, connect=True))
        self.undo.endMacro()

    def disconnect(self, edge: Edge) -> None:
        self.undo.push(ConnectCommand(self, edge, connect=False))

    def rewire(self, old: Edge, new: Edge) -> None:
        """Move the wire ``old`` to ``new`` (a wire picked up from a fed input and dropped
        on another one): one undo step, whatever ``new``'s input was fed by before."""
        if old == new:
            return
        self.undo.beginMacro(f"rewire {old.src}.{old.src_port} -> {new.dst}.{new.dst_port}")
        try:
            if self.graph.input_edge(old.dst, old.dst_port) == old:
                self.undo.push(ConnectCommand(self, old, connect=False))
            self.connect(new)
        finally:
            self.undo.endMacro()

    def rename(self, node_id: str, new_id: str) -> bool:
        """Give a node another id (one undo step). Raises GraphError with the reason for
        a refused name (not a slug, taken, no such node) and changes nothing then; False
        when the name is the same."""
        if new_id == node_id and node_id in self.graph.nodes:
            return False
        # The Graph's own check decides: apply first (it raises, nothing pushed), then
        # push a command whose first redo is the rename already done.
        self.graph.rename(node_id, new_id)
        self.undo.push(RenameCommand(self, node_id, new_id, applied=True))
        return True

    def set_param(self, node_id: str, name: str, value) -> None:
        """Validated first (raises ParamError with the reason), then pushed."""
        n = self.graph.nodes[node_id]
        value = n.type.params[name].validate(value)
        old = n.params.get(name, MISSING)
        if old == value and type(old) is type(value):
            return
        self.undo.push(SetParamCommand(self, node_id, name, old, value))

    def move_nodes(self, moves: dict, text: str | None = None) -> None:
        """``moves``: {node id: (old (x, y), new (x, y))}, one undo step (named ``text``,
        else "move N nodes")."""
        moves = {k: v for k, v in moves.items() if list(v[0]) != list(v[1])}
        if moves:
            self.undo.push(MoveCommand(self, moves, text))

    # clipboard ---------------------------------------------------------------------
    def copy_text(self, node_ids) -> str:
        sel = set(node_ids)
        g = self.graph
        nodes = {
            nid: {
                "type": g.nodes[nid].type_id,
                "params": copy.deepcopy(g.nodes[nid].params),
                "ui": dict(g.nodes[nid].ui),
            }
            for nid in sorted(sel)
            if nid in g.nodes
        }
        edges = [e.as_list() for e in g.edges if e.src in sel and e.dst in sel]
        return json.dumps({"format": CLIPBOARD_FORMAT, "nodes": nodes, "edges": edges})

    def paste_text(self, text: str, offset=(40.0, 40.0)) -> list[str]:
        """Paste nodes copied by ``copy_text``: fresh ids, moved by ``offset``, one undo
        step. Unknown types or bad data are skipped (the clipboard is outside input)."""
        try:
            doc = json.loads(text)
        except ValueError:
            return []
        if not isinstance(doc, dict) or doc.get("format") != CLIPBOARD_FORMAT:
            return []
        g = self.graph
        new_ids: dict[str, str] = {}
        self.undo.beginMacro("paste")
        try:
            for old_id, spec in doc.get("nodes", {}).items():
                if not isinstance(spec, dict) or spec.get("type") not in g.registry:
                    continue
                pos = (spec.get("ui") or {}).get("pos", [0.0, 0.0])
                try:
                    pos = (float(pos[0]) + offset[0], float(pos[1]) + offset[1])
                    cmd = AddNodeCommand(self, spec["type"], pos, dict(spec.get("params") or {}), base_id=old_id)
                    self.undo.push(cmd)
                except Exception:  # a param the declaration refuses: skip that node
                    continue
                new_ids[old_id] = cmd.node_id
            for e in doc.get("edges", []):
                if len(e) == 4 and e[0] in new_ids and e[2] in new_ids:
                    edge = Edge(new_ids[e[0]], e[1], new_ids[e[2]], e[3])
                    try:
                        g.check_edge(edge)
                    except Exception:
                        continue
                    self.undo.push(ConnectCommand(self, edge, connect=True))
        finally:
            self.undo.endMacro()
        return list(new_ids.values())


class AddNodeCommand(QUndoCommand):
    def __init__(self, doc: Document, type_id: str, pos, params: dict, base_id: str | None = None):
        super().__init__(f"add {type_id}")
        self.doc = doc
        g = doc.graph
        nt = g.registry.get(type_id)
        self.type_id = type_id
        # Validate before the first redo so a bad value fails the push, not the stack.
        self.params = {k: nt.params[k].validate(v) for k, v in params.items() if k in nt.params}
        self.node_id = g.unique_id(base_id or type_id.split(".")[-1])
        self.ui = {"pos": [round(float(pos[0]), 1), round(float(pos[1]), 1)]}

    def redo(self):
        self.doc.graph.add(self.type_id, self.node_id, ui=dict(self.ui), **self.params)

    def undo(self):
        self.doc.graph.remove(self.node_id)


class RemoveNodesCommand(QUndoCommand):
    def __init__(self, doc: Document, node_ids: list[str]):
        super().__init__(f"delete {', '.join(node_ids[:3])}{'...' if len(node_ids) > 3 else ''}")
        self.doc = doc
        g = doc.graph
        sel = set(node_ids)
        self.nodes = [
            (nid, g.nodes[nid].type_id, copy.deepcopy(g.nodes[nid].params), dict(g.nodes[nid].ui)) for nid in node_ids
        ]
        self.edges = [e for e in g.edges if e.src in sel or e.dst in sel]

    def redo(self):
        for nid, *_ in self.nodes:
            self.doc.graph.remove(nid)

    def undo(self):
        g = self.doc.graph
        for nid, type_id, params, ui in self.nodes:
            g.add(type_id, nid, ui=dict(ui), **copy.deepcopy(params))
        for e in self.edges:
            g.connect(e.src, e.src_port, e.dst, e.dst_port)


class ConnectCommand(QUndoCommand):
    def __init__(self, doc: Document, edge: Edge, *, connect: bool):
        super().__init__(
            f"{'connect' if connect else 'disconnect'} {edge.src}.{edge.src_port} -> {edge.dst}.{edge.dst_port}"
        )
        self.doc, self.edge, self.forward = doc, edge, connect

    def _do(self, connect: bool):
        e = self.edge
        if connect:
            self.doc.graph.connect(e.src, e.src_port, e.dst, e.dst_port)
        else:
            self.doc.graph.disconnect(e)

    def redo(self):
        self._do(self.forward)

    def undo(self):
        self._do(not self.forward)


class RenameCommand(QUndoCommand):
    def __init__(self, doc: Document, old: str, new: str, *, applied: bool = False):
        super().__init__(f"rename {old} -> {new}")
        self.doc, self.old, self.new = doc, old, new
        self._applied = applied  # the rename was done before the push: skip the first redo

    def redo(self):
        if self._applied:
            self._applied = False
            return
        self.doc.graph.rename(self.old, self.new)

    def undo(self):
        self.doc.graph.rename(self.new, self.old)


class SetParamCommand(QUndoCommand):
    MERGE_ID = 0x4867
    MERGE_SECONDS = 1.5  # a slider drag is one step; two edits a minute apart are two

    def __init__(self, doc: Document, node_id: str, name: str, old, new):
        super().__init__(f"set {node_id}.{name}")
        self.doc, self.node_id, self.name, self.old, self.new = doc, node_id, name, old, new
        self.stamp = time.monotonic()

    def id(self):
        return self.MERGE_ID

    def mergeWith(self, other) -> bool:
        if not isinstance(other, SetParamCommand) or (other.node_id, other.name) != (self.node_id, self.name):
            return False
        if other.stamp - self.stamp > self.MERGE_SECONDS:
            return False
        self.new, self.stamp = other.new, other.stamp
        return True

    def redo(self):
        self.doc.graph.set(f"{self.node_id}.{self.name}", copy.deepcopy(self.new))

    def undo(self):
        if self.old is MISSING:
            return
        self.doc.graph.set(f"{self.node_id}.{self.name}", copy.deepcopy(self.old))


class MoveCommand(QUndoCommand):
    def __init__(self, doc: Document, moves: dict, text: str | None = None):
        super().__init__(text or f"move {len(moves)} node{'s' if len(moves) > 1 else ''}")
        self.doc, self.moves = doc, moves

    def _apply(self, which: int):
        for nid, pair in self.moves.items():
            if nid in self.doc.graph.nodes:
                x, y = pair[which]
                self.doc.graph.set_ui(nid, pos=[round(float(x), 1), round(float(y), 1)])

    def redo(self):
        self._apply(1)

    def undo(self):
        self._apply(0)
