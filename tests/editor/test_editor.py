"""The editor driven as a user would (offscreen): add and connect nodes, edit a
parameter and see only what is downstream recompute, undo/redo, save and reopen,
cancel a long evaluation, recover an autosave, trace and save a sketch."""

from __future__ import annotations

import json

from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtWidgets import QMessageBox

from hairgraph.fileformat import dumps, load
from hairgraph.graph import Edge


def _port_pos(w, nid, port, output):
    item = w.scene.items_by_id[nid]
    p = (item.outputs if output else item.inputs)[port]
    return w.view.mapFromScene(p.scenePos())


def _drag(qtbot, w, a: QPoint, b: QPoint):
    vp = w.view.viewport()
    qtbot.mousePress(vp, Qt.LeftButton, pos=a)
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    for t in (0.5, 1.0):
        p = QPointF(a) + (QPointF(b) - QPointF(a)) * t
        ev = QMouseEvent(QMouseEvent.MouseMove, p, vp.mapToGlobal(p), Qt.NoButton, Qt.LeftButton, Qt.NoModifier)
        QApplication.sendEvent(vp, ev)
    qtbot.mouseRelease(vp, Qt.LeftButton, pos=b)


def _add_by_search(qtbot, w, query):
    pop = w.open_search(w.view.scene_centre())
    qtbot.keyClicks(pop.edit, query)
    qtbot.keyClick(pop.edit, Qt.Key_Return)
    return w.selected_node()


def _build(qtbot, w):
    src = _add_by_search(qtbot, w, "test.source")
    w.doc.move_nodes({src: ((0, 0), (-300, 0))})
    add = _add_by_search(qtbot, w, "a + b")  # found by its doc line
    w.doc.move_nodes({add: ((0, 0), (0, 0))})
    src2 = _add_by_search(qtbot, w, "test source")
    w.doc.move_nodes({src2: ((0, 0), (-300, 200))})
    qtbot.wait(10)
    w.view.frame_all()
    _drag(qtbot, w, _port_pos(w, src, "out", True), _port_pos(w, add, "a", False))
    _drag(qtbot, w, _port_pos(w, src2, "out", True), _port_pos(w, add, "b", False))
    return src, add, src2


def test_build_edit_undo_redo_only_downstream(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    src, add, src2 = _build(qtbot, w)
    assert {(e.src, e.dst_port) for e in w.graph.edges} == {(src, "a"), (src2, "b")}
    assert w.wait_for_evaluation(20) == "ok"
    assert w.outputs[add]["out"] == 2.0
    assert w.scene.items_by_id[add].state == "ok"

    # Edit src2.value in the panel: only src2 and add recompute, src is served cached.
    w.scene.select_nodes([src2])
    spin = w.panel.widgets["value"].spin
    spin.setValue(5.0)
    assert w.graph.get(f"{src2}.value") == 5.0
    assert w.wait_for_evaluation(20) == "ok"
    assert sorted(w.last_computed) == sorted([src2, add])
    assert src not in w.last_computed
    assert w.outputs[add]["out"] == 6.0

    w.doc.undo.undo()
    assert w.graph.get(f"{src2}.value") == 1.0
    assert spin.value() == 1.0  # the panel follows undo
    assert w.wait_for_evaluation(20) == "ok"
    assert w.outputs[add]["out"] == 2.0
    w.doc.undo.redo()
    assert w.wait_for_evaluation(20) == "ok"
    assert w.outputs[add]["out"] == 6.0

    # undo everything back to an empty graph, then redo it all
    while w.doc.undo.canUndo():
        w.doc.undo.undo()
    assert not w.graph.nodes and not w.scene.items_by_id
    while w.doc.undo.canRedo():
        w.doc.undo.redo()
    assert len(w.graph.nodes) == 3 and len(w.graph.edges) == 2 and len(w.scene.wires) == 2


def test_wrong_type_is_refused_with_reason(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    arr = w.add_node("test.array", (0, 0))
    add = w.add_node("test.add", (300, 0))
    reason = w.scene.refusal(Edge(arr, "out", add, "a"))
    assert "cannot connect" in reason and "ndarray" in reason
    messages = []
    w.scene.message.connect(messages.append)
    _drag(qtbot, w, _port_pos(w, arr, "out", True), _port_pos(w, add, "a", False))
    assert not w.graph.edges
    assert messages and "ndarray" in messages[-1]


def test_delete_copy_paste_and_move_undo(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    src, add, src2 = _build(qtbot, w)
    w.scene.select_nodes([src, add])
    w.copy()
    w.paste()
    assert len(w.graph.nodes) == 5
    pasted = w.scene.selected_node_ids()
    assert len(pasted) == 2 and len(w.graph.edges) == 3  # the internal wire came along
    w.delete_selection()
    assert len(w.graph.nodes) == 3
    w.doc.undo.undo()
    assert len(w.graph.nodes) == 5
    w.doc.move_nodes({src: (w.graph.nodes[src].ui["pos"], [500.0, 500.0])})
    assert w.scene.items_by_id[src].pos().x() == 500.0
    w.doc.undo.undo()
    assert w.scene.items_by_id[src].pos().x() != 500.0


def test_save_and_reopen_identical(make_window, test_registry, qtbot, tmp_path):
    w = make_window(test_registry)
    _build(qtbot, w)
    w.scene.select_nodes([w.selected_node() or next(iter(w.graph.nodes))])
    path = tmp_path / "g.hgraph"
    assert w.save_to(path)
    assert not w.is_dirty()
    text = path.read_text()
    w2 = make_window(test_registry)
    assert w2.open_file(path, confirm=False)
    assert dumps(w2.graph) == text
    assert dumps(load(path, test_registry)) == text
    assert str(path.resolve()) in w2.recent_files()


def test_cancel_long_evaluation(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    slow = w.add_node("test.slow", (0, 0), {"seconds": 30.0})
    qtbot.waitUntil(lambda: w.scene.items_by_id[slow].state == "computing", timeout=5000)
    qtbot.waitUntil(lambda: (w.scene.items_by_id[slow].progress or 0) > 0, timeout=5000)
    w.cancel_eval()
    assert w.wait_for_evaluation(5) == "cancelled"
    assert w.scene.items_by_id[slow].state == "dirty"
    assert not w.worker.busy()
    # the UI stayed live: an edit starts a new evaluation that finishes
    w.doc.set_param(slow, "seconds", 0.05)
    assert w.wait_for_evaluation(10) == "ok"
    assert w.scene.items_by_id[slow].state == "ok"


def test_autosave_and_recover(make_window, test_registry, qtbot, tmp_path):
    w = make_window(test_registry)
    path = tmp_path / "r.hgraph"
    w.add_node("test.source", (0, 0))
    w.save_to(path)
    w.add_node("test.add", (200, 0))
    rp = w.autosave()
    assert rp is not None and rp.exists()
    # "crash": a new editor opens the same file and is offered the recovery
    w.force_dirty = False
    w.doc.undo.setClean()
    w2 = make_window(test_registry)
    asked = []
    w2.ask = lambda title, text, buttons, default: asked.append(title) or QMessageBox.Yes
    assert w2.open_file(path, confirm=False)
    assert asked and "Recover" in asked[0]
    assert set(w2.graph.nodes) == {"source", "add"}
    assert w2.is_dirty()
    w2.save_to(path)
    assert not rp.exists()  # a real save drops the recovery file


def test_close_prompts_when_dirty(make_window, test_registry):
    w = make_window(test_registry)
    w.add_node("test.source", (0, 0))
    asked = []
    w.ask = lambda title, text, buttons, default: asked.append(title) or QMessageBox.Cancel
    assert not w.close()
    assert asked == ["Save changes?"]
    w.ask = lambda *a: QMessageBox.Discard
    assert w.close()


def test_param_panel_widgets_from_declarations(make_window, qtbot):
    w = make_window()  # the real node library
    nid = w.add_node("hair.build_strands", (0, 0))
    panel = w.panel
    assert panel.node_id == nid
    links = panel.widgets["links"]
    assert links.slider is not None and links.spin.maximum() == 64
    assert "rigid links" in links.toolTip()
    assert panel.widgets["density"].spin.suffix().strip() == "kg/m"
    head = w.add_node("mesh.load_head", (-300, 0))
    assert panel.widgets["unit"].combo.count() >= 2  # a choice
    assert hasattr(panel.widgets["path"], "line")  # a path picker
    assert w.scene.try_connect(f"{head}.head", f"{nid}.head") is None
    assert w.wait_for_evaluation(60) == "ok"
    w.scene.select_nodes([nid])
    assert w.frame_viewer.motion is not None and w.frame_viewer.motion.kind == "HairModel"
    img = w.grab()
    assert not img.isNull()


def test_sketch_tool_trace_and_save(make_window, test_registry, qtbot, tmp_path):
    w = make_window(test_registry)
    tool = w.open_sketch_tool()
    qtbot.addWidget(tool)
    tool.lock.setCurrentText("bang_c")
    view = tool.view
    fr = view.frame_rect()
    pts = [(0.5, 0.2), (0.52, 0.35), (0.55, 0.5)]
    for fx, fy in pts:
        qtbot.mouseClick(
            view, Qt.LeftButton, pos=QPoint(int(fr.left() + fx * fr.width()), int(fr.top() + fy * fr.height()))
        )
    assert len(tool.strands["bang_c"]) == 3
    # right click deletes the last point, a click adds it back
    last = QPoint(int(fr.left() + 0.55 * fr.width()), int(fr.top() + 0.5 * fr.height()))
    qtbot.mouseClick(view, Qt.RightButton, pos=last)
    assert len(tool.strands["bang_c"]) == 2
    qtbot.mouseClick(view, Qt.LeftButton, pos=last)
    out = tool.save_to(tmp_path / "key.sketch.json")
    doc = json.loads(out.read_text())
    assert doc["format"] == "hgsketch" and doc["version"] == 1
    assert doc["width"] == 960 and doc["height"] == 540
    assert set(doc["camera"]) == {"position", "target", "up", "fov_deg"}
    line = doc["strands"]["bang_c"]
    assert len(line) == 3 and line[0][1] < line[-1][1]  # root first, v grows downwards
    assert abs(line[0][0] - 480) < 4 and abs(line[0][1] - 108) < 4
    tool2 = w.open_sketch_tool()
    qtbot.addWidget(tool2)
    assert tool2.open(out) and tool2.strands == {"bang_c": line}


def test_lock_editor_adds_mirrors_and_deletes_locks_and_the_strands_rebuild(make_window, qtbot, tmp_path):
    import hairgraph

    g = hairgraph.new()
    g.add("mesh.load_head", "head")
    g.add("hair.build_strands", "strands", links=4)
    g.connect("head.head", "strands.head")
    hairgraph.save(g, tmp_path / "hair.hgraph")
    w = make_window()
    assert w.open_file(tmp_path / "hair.hgraph", confirm=False, offer_recovery=False)
    assert w.wait_for_evaluation(60) == "ok"
    n0 = w.outputs["strands"]["model"].n_locks
    ed = w.open_lock_editor()
    qtbot.addWidget(ed)
    assert len(ed.locks) == n0  # the built-in layout, read
    ed.add_lock()
    # the first edit copies the built-in layout beside the graph and points the node at it
    layout = tmp_path / "strands.layout.json"
    assert layout.exists() and w.graph.get("strands.layout") == "strands.layout.json"
    ed.mirror()
    ids = [lk["id"] for lk in json.loads(layout.read_text())["locks"]]
    assert len(ids) == n0 + 2 and len(set(ids)) == len(ids)
    assert w.wait_for_evaluation(60) == "ok"
    model = w.outputs["strands"]["model"]
    assert model.n_locks == n0 + 2 and set(ids) == set(model.lock_ids)  # rebuilt from the file
    ed.delete()
    assert len(json.loads(layout.read_text())["locks"]) == n0 + 1
    w.doc.undo.undo()  # the layout change is one undoable parameter edit
    assert w.graph.get("strands.layout") == "builtin:default"
