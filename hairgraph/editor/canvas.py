"""The node canvas: a QGraphicsScene that mirrors the Document's Graph, and its view.

Nodes are drawn as cards with typed, coloured ports and a state badge; wires are cubic
curves coloured by their type. The scene never edits itself: dragging from a port asks
``Graph.check_edge`` (shown live, with the refusal reason beside the cursor) and pushes
a command to the Document; the Graph's change event then adds the wire. Grabbing a fed
input picks its wire up; dropping it on another input moves it (one undo step), on empty
space removes it, and a refused drop leaves it where it was. Double-clicking a node's
title asks to rename it (``rename_requested``); a rename re-files the item, its wires
and the selection under the new id (``node_renamed``). ``lay_out`` places every node
by ``hairgraph.layout.layered_positions`` (one undo step). The view zooms
about the cursor, pans with the middle button (or Alt+drag), box-selects on empty space,
and frames all with F. Items cache their painting so a few hundred nodes stay fluid.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QLineF, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QFontMetricsF, QPainter, QPainterPath, QPen
from PySide6.QtWidgets import (
    QGraphicsItem,
    QGraphicsObject,
    QGraphicsPathItem,
    QGraphicsScene,
    QGraphicsSimpleTextItem,
    QGraphicsView,
)

from hairgraph.errors import HairgraphError
from hairgraph.graph import Edge
from hairgraph.layout import CARD_FOOTER, CARD_HEADER, CARD_ROW, CARD_WIDTH, card_height, layered_positions, port_offset
from hairgraph.schema import type_name

from . import theme

# The card's geometry is the layout's (hairgraph/layout.py plans with the same numbers).
NODE_W = CARD_WIDTH
HEADER_H = CARD_HEADER
ROW_H = CARD_ROW
FOOTER_H = CARD_FOOTER
PORT_R = 5.5


def _short_seconds(s: float) -> str:
    if s < 1e-3:
        return f"{s * 1e6:.0f} µs"
    if s < 1.0:
        return f"{s * 1e3:.0f} ms"
    return f"{s:.2f} s"


class PortItem(QGraphicsItem):
    """One input or output socket; its scene position is where wires attach."""

    def __init__(self, node: NodeItem, name: str, is_output: bool, tname: str, optional: bool, doc: str):
        super().__init__(node)
        self.node, self.name, self.is_output, self.tname = node, name, is_output, tname
        self.colour = theme.port_colour(tname)
        self.optional = optional
        self.hover = False
        self.setAcceptHoverEvents(True)
        kind = "output" if is_output else ("optional input" if optional else "input")
        self.setToolTip(f"<b>{name}</b> ({kind}, {tname})<br>{doc}" if doc else f"<b>{name}</b> ({kind}, {tname})")
        self.setZValue(2)

    def boundingRect(self) -> QRectF:
        r = PORT_R + 3
        return QRectF(-r, -r, 2 * r, 2 * r)

    def paint(self, p: QPainter, option, widget=None):
        r = PORT_R + (1.5 if self.hover else 0)
        p.setPen(QPen(theme.NODE_BORDER, 1.5))
        p.setBrush(self.colour if not (self.optional and not self.is_output) else self.colour.darker(130))
        p.drawEllipse(QPointF(0, 0), r, r)

    def hoverEnterEvent(self, e):
        self.hover = True
        self.update()

    def hoverLeaveEvent(self, e):
        self.hover = False
        self.update()

    def anchor(self) -> QPointF:
        return self.scenePos()


class NodeItem(QGraphicsObject):
    """A node card. Its position lives in the Graph (``ui["pos"]``); state is set by the
    window from evaluation events."""

    def __init__(self, scene: GraphScene, node_id: str):
        super().__init__()
        self.gscene = scene
        self.node_id = node_id
        n = scene.doc.graph.nodes[node_id]
        self.type_id = n.type_id
        self.category = n.type.category
        self.inputs: dict[str, PortItem] = {}
        self.outputs: dict[str, PortItem] = {}
        self.wires: set[WireItem] = set()
        self.state = "dirty"
        self.state_text = ""
        self.progress = None
        self.reason = ""
        self.setFlags(
            QGraphicsItem.ItemIsMovable | QGraphicsItem.ItemIsSelectable | QGraphicsItem.ItemSendsGeometryChanges
        )
        self.setCacheMode(QGraphicsItem.DeviceCoordinateCache)
        self.setAcceptHoverEvents(True)
        self.setZValue(1)
        self.height = card_height(n.type)
        for i, (name, spec) in enumerate(n.type.inputs.items()):
            port = PortItem(self, name, False, type_name(spec.type), spec.optional, spec.doc)
            port.setPos(0, port_offset(i))
            self.inputs[name] = port
        for i, (name, spec) in enumerate(n.type.outputs.items()):
            port = PortItem(self, name, True, type_name(spec.type), False, spec.doc)
            port.setPos(NODE_W, port_offset(i))
            self.outputs[name] = port
        self._update_tooltip()

    # state -------------------------------------------------------------------------
    def set_state(self, state: str, text: str = "", reason: str = "", progress: float | None = None):
        if (state, text, reason, progress) == (self.state, self.state_text, self.reason, self.progress):
            return
        self.state, self.state_text, self.reason, self.progress = state, text, reason, progress
        self._update_tooltip()
        self.update()

    def _update_tooltip(self):
        n = self.gscene.doc.graph.nodes.get(self.node_id)
        doc = n.type.doc if n else ""
        tip = f"<b>{self.node_id}</b> <i>({self.type_id})</i><br>{doc}<br>state: {self.state}"
        if self.state_text:
            tip += f" · {self.state_text}"
        if self.reason:
            tip += f"<br><span style='color:#eb5046'>{self.reason}</span>"
        self.setToolTip(tip)

    # geometry & paint --------------------------------------------------------------
    def boundingRect(self) -> QRectF:
        return QRectF(-4, -4, NODE_W + 8, self.height + 8)

    def paint(self, p: QPainter, option, widget=None):
        rect = QRectF(0, 0, NODE_W, self.height)
        p.setRenderHint(QPainter.Antialiasing)
        # body
        p.setPen(QPen(theme.NODE_SELECTED, 2.0) if self.isSelected() else QPen(theme.NODE_BORDER, 1.2))
        p.setBrush(theme.NODE_BODY)
        p.drawRoundedRect(rect, 6, 6)
        # header in the category's colour
        head = QPainterPath()
        head.addRoundedRect(QRectF(1, 1, NODE_W - 2, HEADER_H), 5, 5)
        clip = QPainterPath()
        clip.addRect(QRectF(1, 1, NODE_W - 2, HEADER_H - 1))
        p.setPen(Qt.NoPen)
        p.setBrush(theme.category_colour(self.category))
        p.drawPath(head.intersected(clip))
        f = QFont(p.font())
        f.setPointSizeF(9.0)
        f.setBold(True)
        p.setFont(f)
        p.setPen(theme.TEXT)
        fm = QFontMetricsF(f)
        title = fm.elidedText(self.node_id, Qt.ElideRight, NODE_W - 36)
        p.drawText(QRectF(9, 0, NODE_W - 36, HEADER_H), Qt.AlignVCenter | Qt.AlignLeft, title)
        # state badge
        c = theme.STATE_COLOURS.get(self.state, theme.TEXT_DIM)
        p.setPen(QPen(theme.NODE_BORDER, 1))
        p.setBrush(c)
        p.drawEllipse(QPointF(NODE_W - 14, HEADER_H / 2), 5.5, 5.5)
        # port labels
        f.setBold(False)
        f.setPointSizeF(8.0)
        p.setFont(f)
        p.setPen(theme.TEXT)
        for name, port in self.inputs.items():
            y = port.pos().y()
            p.drawText(QRectF(12, y - ROW_H / 2, NODE_W / 2 - 12, ROW_H), Qt.AlignVCenter | Qt.AlignLeft, name)
        for name, port in self.outputs.items():
            y = port.pos().y()
            p.drawText(QRectF(NODE_W / 2, y - ROW_H / 2, NODE_W / 2 - 12, ROW_H), Qt.AlignVCenter | Qt.AlignRight, name)
        # footer: type id and the last compute time / state
        fy = self.height - FOOTER_H
        p.setPen(QPen(QColor(65, 68, 74), 1))
        p.drawLine(QPointF(6, fy), QPointF(NODE_W - 6, fy))
        f.setPointSizeF(7.5)
        p.setFont(f)
        p.setPen(theme.ERROR if self.state == "failed" else theme.TEXT_DIM)
        fm = QFontMetricsF(f)
        right = self.state_text or self.state
        rw = fm.horizontalAdvance(right) + 4
        p.drawText(QRectF(NODE_W - 8 - rw, fy, rw, FOOTER_H), Qt.AlignVCenter | Qt.AlignRight, right)
        p.setPen(theme.TEXT_DIM)
        p.drawText(
            QRectF(8, fy, NODE_W - 20 - rw, FOOTER_H),
            Qt.AlignVCenter | Qt.AlignLeft,
            fm.elidedText(self.type_id, Qt.ElideRight, NODE_W - 20 - rw),
        )
        # progress bar under the header while computing
        if self.state == "computing" and self.progress is not None:
            p.setPen(Qt.NoPen)
            p.setBrush(QColor(30, 32, 35))
            p.drawRect(QRectF(1, HEADER_H, NODE_W - 2, 3))
            p.setBrush(theme.STATE_COLOURS["computing"])
            p.drawRect(QRectF(1, HEADER_H, (NODE_W - 2) * max(0.0, min(1.0, self.progress)), 3))

    def itemChange(self, change, value):
        if change == QGraphicsItem.ItemPositionHasChanged:
            for w in self.wires:
                w.update_path()
        return super().itemChange(change, value)

    def mousePressEvent(self, e):
        super().mousePressEvent(e)
        self.gscene.begin_move()

    def mouseReleaseEvent(self, e):
        super().mouseReleaseEvent(e)
        self.gscene.end_move()

    def title_rect(self) -> QRectF:
        """The header's text area, in item coordinates (where the rename editor opens)."""
        return QRectF(4, 2, NODE_W - 30, HEADER_H - 4)

    def mouseDoubleClickEvent(self, e):
        if e.button() == Qt.LeftButton and e.pos().y() <= HEADER_H:
            self.gscene.rename_requested.emit(self.node_id)
            e.accept()
            return
        self.gscene.node_activated.emit(self.node_id)
        super().mouseDoubleClickEvent(e)


def wire_path(a: QPointF, b: QPointF) -> QPainterPath:
    path = QPainterPath(a)
    dx = max(abs(b.x() - a.x()) * 0.5, 40.0)
    path.cubicTo(QPointF(a.x() + dx, a.y()), QPointF(b.x() - dx, b.y()), b)
    return path


class WireItem(QGraphicsPathItem):
    def __init__(self, src: PortItem, dst: PortItem, edge: Edge):
        super().__init__()
        self.src, self.dst, self.edge = src, dst, edge
        self.setZValue(0)
        self.setFlag(QGraphicsItem.ItemIsSelectable)
        self.colour = src.colour
        self.set_edge(edge)
        self.update_path()

    def set_edge(self, edge: Edge):
        self.edge = edge
        self.setToolTip(f"{edge.src}.{edge.src_port} → {edge.dst}.{edge.dst_port} ({self.src.tname})")

    def update_path(self):
        self.setPath(wire_path(self.src.anchor(), self.dst.anchor()))

    def shape(self):
        # A wider hit area than the 2-px line: wires must be easy to click.
        from PySide6.QtGui import QPainterPathStroker

        s = QPainterPathStroker()
        s.setWidth(10)
        return s.createStroke(self.path())

    def paint(self, p: QPainter, option, widget=None):
        p.setRenderHint(QPainter.Antialiasing)
        c = theme.NODE_SELECTED if self.isSelected() else self.colour
        p.setPen(QPen(c, 3.0 if self.isSelected() else 2.2))
        p.setBrush(Qt.NoBrush)
        p.drawPath(self.path())


class GraphScene(QGraphicsScene):
    """Mirrors ``doc.graph``: one NodeItem per node, one WireItem per edge."""

    node_activated = Signal(str)
    rename_requested = Signal(str)  # double-click on a node's title
    message = Signal(str)

    def __init__(self, doc, parent=None):
        super().__init__(parent)
        self.doc = doc
        self.items_by_id: dict[str, NodeItem] = {}
        self.wires: dict[tuple[str, str], WireItem] = {}
        self._drag_src: PortItem | None = None
        self._pickup: Edge | None = None  # the wire picked up from a fed input while dragging
        self._drag_wire: QGraphicsPathItem | None = None
        self._drag_label: QGraphicsSimpleTextItem | None = None
        self._move_start: dict[str, tuple[float, float]] | None = None
        self.setSceneRect(-20000, -20000, 40000, 40000)
        self.setBackgroundBrush(theme.BG)
        doc.changed.connect(self._on_change)
        doc.reset.connect(self.rebuild)
        self.rebuild()

    # mirror ------------------------------------------------------------------------
    def rebuild(self):
        self.clear()
        self.items_by_id.clear()
        self.wires.clear()
        self._drag_wire = self._drag_label = self._drag_src = None
        self._pickup = None
        g = self.doc.graph
        auto = self._auto_layout()
        for nid in g.nodes:
            self._add_item(nid, auto.get(nid))
        for e in g.edges:
            self._add_wire(e)

    def _auto_layout(self) -> dict:
        """Positions for nodes saved without one: the "Lay out graph" layout."""
        g = self.doc.graph
        if all("pos" in n.ui for n in g.nodes.values()):
            return {}
        return layered_positions(g)

    def _add_item(self, nid: str, fallback=None):
        item = NodeItem(self, nid)
        pos = self.doc.graph.nodes[nid].ui.get("pos") or fallback or (0.0, 0.0)
        try:
            item.setPos(float(pos[0]), float(pos[1]))
        except (TypeError, ValueError, IndexError):
            item.setPos(0.0, 0.0)
        self.addItem(item)
        self.items_by_id[nid] = item
        return item

    def _add_wire(self, e: Edge):
        s, d = self.items_by_id.get(e.src), self.items_by_id.get(e.dst)
        if s is None or d is None or e.src_port not in s.outputs or e.dst_port not in d.inputs:
            return
        w = WireItem(s.outputs[e.src_port], d.inputs[e.dst_port], e)
        self.addItem(w)
        s.wires.add(w)
        d.wires.add(w)
        self.wires[(e.dst, e.dst_port)] = w

    def _remove_wire(self, e: Edge):
        w = self.wires.pop((e.dst, e.dst_port), None)
        if w is None:
            return
        for nid in (e.src, e.dst):
            item = self.items_by_id.get(nid)
            if item:
                item.wires.discard(w)
        self.removeItem(w)

    def _on_change(self, event: str, info: dict):
        nid = info.get("node")
        if event == "node_added":
            self._add_item(nid)
        elif event == "node_removed":
            item = self.items_by_id.pop(nid, None)
            if item is not None:
                self.removeItem(item)
        elif event == "node_renamed":
            self._rename_item(info["old"], nid)
        elif event == "edge_added":
            self._add_wire(info["edge"])
        elif event == "edge_removed":
            self._remove_wire(info["edge"])
        elif event == "ui_changed":
            item = self.items_by_id.get(nid)
            pos = self.doc.graph.nodes[nid].ui.get("pos") if nid in self.doc.graph.nodes else None
            if item is not None and pos and (item.pos().x(), item.pos().y()) != (pos[0], pos[1]):
                item.setPos(pos[0], pos[1])

    def _rename_item(self, old: str, new: str):
        """Re-file a node's item and its wires under the new id (the item, so its
        selection and position, stays)."""
        item = self.items_by_id.pop(old, None)
        if item is None:
            return
        item.node_id = new
        self.items_by_id[new] = item
        for key in [k for k in self.wires if k[0] == old or self.wires[k].edge.src == old]:
            w = self.wires.pop(key)
            e = w.edge
            w.set_edge(Edge(new if e.src == old else e.src, e.src_port, new if e.dst == old else e.dst, e.dst_port))
            self.wires[(w.edge.dst, w.edge.dst_port)] = w
        if self._pickup is not None and old in (self._pickup.src, self._pickup.dst):
            p = self._pickup
            self._pickup = Edge(new if p.src == old else p.src, p.src_port, new if p.dst == old else p.dst, p.dst_port)
        if self._move_start and old in self._move_start:
            self._move_start[new] = self._move_start.pop(old)
        item._update_tooltip()
        item.update()

    # selection helpers ------------------------------------------------------------
    def selected_node_ids(self) -> list[str]:
        return sorted(i.node_id for i in self.selectedItems() if isinstance(i, NodeItem))

    def selected_edges(self) -> list[Edge]:
        return [i.edge for i in self.selectedItems() if isinstance(i, WireItem)]

    def select_nodes(self, ids):
        self.clearSelection()
        for nid in ids:
            if nid in self.items_by_id:
                self.items_by_id[nid].setSelected(True)

    # moving: one undo step for everything dragged together ------------------------
    def begin_move(self):
        self._move_start = {
            i.node_id: (i.pos().x(), i.pos().y()) for i in self.selectedItems() if isinstance(i, NodeItem)
        }

    def end_move(self):
        if not self._move_start:
            return
        moves = {}
        for nid, old in self._move_start.items():
            item = self.items_by_id.get(nid)
            if item is not None:
                moves[nid] = (old, (item.pos().x(), item.pos().y()))
        self._move_start = None
        self.doc.move_nodes(moves)

    def lay_out(self) -> None:
        """Every node where ``layered_positions`` puts it, wires left to right: one undo step."""
        target = layered_positions(self.doc.graph)
        moves = {
            nid: ((item.pos().x(), item.pos().y()), target[nid])
            for nid, item in self.items_by_id.items()
            if nid in target
        }
        self.doc.move_nodes(moves, text="lay out graph")

    # connecting -------------------------------------------------------------------
    def port_at(self, pos: QPointF) -> PortItem | None:
        for it in self.items(QRectF(pos.x() - 7, pos.y() - 7, 14, 14)):
            if isinstance(it, PortItem):
                return it
        return None

    def candidate_edge(self, a: PortItem, b: PortItem) -> Edge | None:
        if a.is_output == b.is_output:
            return None
        out, inp = (a, b) if a.is_output else (b, a)
        return Edge(out.node.node_id, out.name, inp.node.node_id, inp.name)

    def refusal(self, edge: Edge, without: Edge | None = None) -> str | None:
        """Why ``edge`` cannot be made (Graph.check_edge's reason), or None. An input that
        is already fed is not a reason: dropping there replaces the wire; ``without`` is a
        wire being moved, judged as if it were gone."""
        g = self.doc.graph
        drop = [e for e in (without, g.input_edge(edge.dst, edge.dst_port)) if e is not None]
        if drop:
            g = g.copy()
            for e in drop:
                if g.input_edge(e.dst, e.dst_port) == e:
                    g.disconnect(e)
        try:
            g.check_edge(edge)
        except HairgraphError as e:
            return e.reason if hasattr(e, "reason") else str(e)
        return None

    def mousePressEvent(self, e):
        if e.button() == Qt.LeftButton:
            port = self.port_at(e.scenePos())
            if port is not None:
                pickup = None
                if not port.is_output and (port.node.node_id, port.name) in self.wires:
                    # Grabbing a fed input picks its wire up from the output end. The Graph
                    # keeps the wire until the drop decides (move, remove or leave it), so a
                    # move is one undo step.
                    w = self.wires[(port.node.node_id, port.name)]
                    if w.src.scene() is not self:
                        return
                    pickup, port = w.edge, w.src
                    w.setVisible(False)
                self._start_drag(port)
                self._pickup = pickup
                e.accept()
                return
        super().mousePressEvent(e)

    def _start_drag(self, port: PortItem):
        self._drag_src = port
        self._drag_wire = QGraphicsPathItem()
        self._drag_wire.setPen(QPen(port.colour, 2.2, Qt.DashLine))
        self._drag_wire.setZValue(5)
        self.addItem(self._drag_wire)
        self._drag_label = QGraphicsSimpleTextItem()
        self._drag_label.setZValue(6)
        self._drag_label.setBrush(theme.ERROR)
        self.addItem(self._drag_label)

    def mouseMoveEvent(self, e):
        if self._drag_src is not None:
            pos = e.scenePos()
            a = self._drag_src.anchor()
            target = self.port_at(pos)
            reason = None
            if target is not None and target is not self._drag_src:
                edge = self.candidate_edge(self._drag_src, target)
                reason = "connect an output to an input" if edge is None else self.refusal(edge, self._pickup)
                pos = target.anchor()
            path = wire_path(a, pos) if self._drag_src.is_output else wire_path(pos, a)
            self._drag_wire.setPath(path)
            colour = theme.ERROR if reason else self._drag_src.colour
            self._drag_wire.setPen(QPen(colour, 2.2, Qt.DashLine if reason or target is None else Qt.SolidLine))
            self._drag_label.setText(reason or "")
            self._drag_label.setPos(e.scenePos() + QPointF(14, 10))
            e.accept()
            return
        super().mouseMoveEvent(e)

    def mouseReleaseEvent(self, e):
        if self._drag_src is not None:
            target = self.port_at(e.scenePos())
            src, pickup = self._drag_src, self._pickup
            self.removeItem(self._drag_wire)
            self.removeItem(self._drag_label)
            self._drag_src = self._drag_wire = self._drag_label = self._pickup = None
            if pickup is not None and (pickup.dst, pickup.dst_port) in self.wires:
                self.wires[(pickup.dst, pickup.dst_port)].setVisible(True)
            if pickup is not None and self.doc.graph.input_edge(pickup.dst, pickup.dst_port) != pickup:
                pickup = None  # the wire went meanwhile (an undo during the drag)
            if target is not None and target is not src:
                edge = self.candidate_edge(src, target)
                reason = "connect an output to an input" if edge is None else self.refusal(edge, pickup)
                if reason:
                    self.message.emit(f"cannot connect: {reason}")
                elif pickup is not None:
                    self.doc.rewire(pickup, edge)
                else:
                    self.doc.connect(edge)
            elif pickup is not None and target is None:
                self.doc.disconnect(pickup)  # a picked-up wire dropped on empty space: removed
            e.accept()
            return
        super().mouseReleaseEvent(e)

    def try_connect(self, src_ref: str, dst_ref: str) -> str | None:
        """Connect as a drag would (for scripts and tests); returns the refusal or None."""
        (s, sp), (d, dp) = src_ref.split(".", 1), dst_ref.split(".", 1)
        edge = Edge(s, sp, d, dp)
        reason = self.refusal(edge)
        if reason:
            self.message.emit(f"cannot connect: {reason}")
            return reason
        self.doc.connect(edge)
        return None

    def drawBackground(self, p: QPainter, rect: QRectF):
        p.fillRect(rect, theme.BG)
        scale = p.worldTransform().m11()
        for step, colour in ((24.0, theme.GRID_MINOR), (120.0, theme.GRID_MAJOR)):
            if step * scale < 7:  # too dense to read: skip the minor grid when zoomed out
                continue
            p.setPen(QPen(colour, 0))
            left = math.floor(rect.left() / step) * step
            top = math.floor(rect.top() / step) * step
            x = left
            lines = []
            while x < rect.right():
                lines.append(QLineF(x, rect.top(), x, rect.bottom()))
                x += step
            y = top
            while y < rect.bottom():
                lines.append(QLineF(rect.left(), y, rect.right(), y))
                y += step
            p.drawLines(lines)


class GraphView(QGraphicsView):
    """Zoom about the cursor, middle-button / Alt pan, rubber-band select, F to frame."""

    request_add = Signal(QPointF)  # Tab / right-click on empty space: open the add-node search

    def __init__(self, scene: GraphScene, parent=None):
        super().__init__(scene, parent)
        self.setRenderHints(QPainter.Antialiasing | QPainter.TextAntialiasing)
        self.setViewportUpdateMode(QGraphicsView.SmartViewportUpdate)
        self.setTransformationAnchor(QGraphicsView.AnchorUnderMouse)
        self.setDragMode(QGraphicsView.RubberBandDrag)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.setFrameShape(QGraphicsView.NoFrame)
        self._pan_from = None
        self.node_menu_requested = None  # callable(node id, global pos), set by the window
        self.setFocusPolicy(Qt.StrongFocus)

    def zoom(self, factor: float):
        s = self.transform().m11() * factor
        if 0.1 < s < 4.0:
            self.scale(factor, factor)

    def wheelEvent(self, e):
        self.zoom(1.0015 ** e.angleDelta().y())

    def mousePressEvent(self, e):
        if e.button() == Qt.MiddleButton or (e.button() == Qt.LeftButton and e.modifiers() & Qt.AltModifier):
            self._pan_from = e.position()
            self.setCursor(Qt.ClosedHandCursor)
            e.accept()
            return
        super().mousePressEvent(e)

    def mouseMoveEvent(self, e):
        if self._pan_from is not None:
            d = e.position() - self._pan_from
            self._pan_from = e.position()
            self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() - int(d.x()))
            self.verticalScrollBar().setValue(self.verticalScrollBar().value() - int(d.y()))
            e.accept()
            return
        super().mouseMoveEvent(e)

    def mouseReleaseEvent(self, e):
        if self._pan_from is not None:
            self._pan_from = None
            self.unsetCursor()
            e.accept()
            return
        super().mouseReleaseEvent(e)

    def contextMenuEvent(self, e):
        item = self.itemAt(e.pos())
        while item is not None and not isinstance(item, NodeItem):
            item = item.parentItem()
        if isinstance(item, NodeItem) and self.node_menu_requested is not None:
            self.node_menu_requested(item.node_id, e.globalPos())
        elif item is None:
            self.request_add.emit(self.mapToScene(e.pos()))
        e.accept()

    def keyPressEvent(self, e):
        if e.key() == Qt.Key_F and not e.modifiers():
            self.frame_all()
            return
        if e.key() == Qt.Key_Tab:
            pos = self.mapToScene(self.mapFromGlobal(self.cursor().pos()))
            if not self.viewport().rect().contains(self.mapFromGlobal(self.cursor().pos())):
                pos = self.mapToScene(self.viewport().rect().center())
            self.request_add.emit(pos)
            return
        super().keyPressEvent(e)

    def focusNextPrevChild(self, nxt: bool) -> bool:
        return False  # Tab opens the node search here, it does not move the focus

    def frame_all(self):
        items = [i for i in self.scene().items() if isinstance(i, NodeItem)]
        if not items:
            self.resetTransform()
            self.centerOn(0, 0)
            return
        rect = items[0].sceneBoundingRect()
        for i in items[1:]:
            rect = rect.united(i.sceneBoundingRect())
        rect.adjust(-60, -60, 60, 60)
        self.fitInView(rect, Qt.KeepAspectRatio)
        s = self.transform().m11()
        if s > 1.2:  # a lone node should not fill the screen
            self.scale(1.2 / s, 1.2 / s)
        elif s < 0.1:
            self.scale(0.1 / s, 0.1 / s)

    def scene_centre(self) -> QPointF:
        return self.mapToScene(self.viewport().rect().center())
