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
    # back to a cached state: the viewers see fresh values upstream too, nothing stale or dirty
    assert w.outputs[src2]["out"] == 1.0 and w.scene.items_by_id[src2].state != "dirty"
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
    assert str(path.resolve()) in w2.documents.recent_files()


def test_windows_sharing_a_disk_cache_reuse_each_others_results(make_window, test_registry, qtbot, tmp_path):
    """As ``hairgraph editor`` shares ``hairgraph run``'s cache: a graph opened again, in
    another window (another process, for a user), computes nothing."""
    from hairgraph.cache import DiskCache

    w = make_window(test_registry, disk=DiskCache(tmp_path / "cache"))
    src, add, src2 = _build(qtbot, w)
    assert w.wait_for_evaluation(20) == "ok"
    assert w.outputs[add]["out"] == 2.0  # computed over the jobs the building started
    path = tmp_path / "g.hgraph"
    assert w.save_to(path)
    w.worker.disk.flush()  # stored behind the evaluation: on disk once flushed (or the window closed)

    again = make_window(test_registry, disk=DiskCache(tmp_path / "cache"), auto_eval=False)  # one job: ours
    assert again.open_file(path, confirm=False, offer_recovery=False)
    again.evaluate_now()
    assert again.wait_for_evaluation(20) == "ok"
    assert again.last_computed == [] and again.outputs[add]["out"] == 2.0

    alone = make_window(test_registry, auto_eval=False)  # memory only: computes its own
    assert alone.open_file(path, confirm=False, offer_recovery=False)
    alone.evaluate_now()
    assert alone.wait_for_evaluation(20) == "ok"
    assert sorted(alone.last_computed) == sorted([src, add, src2])


def test_a_node_served_from_the_cache_still_shows_its_warning(make_window, test_registry, qtbot, tmp_path):
    """A warning describes a node's result (a stroke the lock cannot follow): opened
    again over a shared cache, where nothing is computed, the node still shows it, both
    where its result is read from the cache and where it is not even needed."""
    import hairgraph
    from hairgraph.cache import DiskCache
    from hairgraph.graph import Graph

    g = Graph(test_registry)
    g.add("test.source", "s", value=2.0)
    g.add("test.warn", "warned", message="key frame 95, lock 'side_r2': the stroke is 30 px too long")
    g.add("test.add", "after", k=1.0)
    g.connect("s.out", "warned.a")
    g.connect("warned.out", "after.a")
    path = tmp_path / "g.hgraph"
    hairgraph.save(g, path)
    for want in (["warned", "after"], []):  # computed, then all from the cache
        w = make_window(test_registry, disk=DiskCache(tmp_path / "cache"), auto_eval=False)
        assert w.open_file(path, confirm=False, offer_recovery=False)
        w.evaluate_now()
        assert w.wait_for_evaluation(20) == "ok"
        assert sorted(w.last_computed) == sorted(want + (["s"] if want else []))
        state, _, reason = w.states["warned"]
        assert state == "ok" and "lock 'side_r2': the stroke is 30 px too long" in reason, w.states["warned"]
        w.worker.disk.flush()
        w.close()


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
    w.documents.mark_clean()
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


def _title_pos(w, nid):
    from hairgraph.editor.canvas import HEADER_H

    item = w.scene.items_by_id[nid]
    return w.view.mapFromScene(item.mapToScene(QPointF(40, HEADER_H / 2)))


def test_rename_from_the_title_follows_everywhere_and_recomputes_nothing(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    src, add, src2 = _build(qtbot, w)
    assert w.wait_for_evaluation(20) == "ok"
    w.scene.select_nodes([src])
    item = w.scene.items_by_id[src]
    n_undo = w.doc.undo.count()

    # double-click the title, type the new id, Enter
    qtbot.mouseDClick(w.view.viewport(), Qt.LeftButton, pos=_title_pos(w, src))
    ed = w.rename_editor
    assert ed is not None and ed.isVisible() and ed.text() == src and ed.selectedText() == src
    qtbot.keyClicks(ed, "hair_source")
    qtbot.keyClick(ed, Qt.Key_Return)
    assert w.rename_editor is None
    new = "hair_source"
    assert new in w.graph.nodes and src not in w.graph.nodes
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == {(new, add, "a"), (src2, add, "b")}
    # the same item, re-filed: title, wires, selection, panel, outputs and states follow
    assert w.scene.items_by_id[new] is item and item.node_id == new and src not in w.scene.items_by_id
    assert f"<b>{new}</b>" in item.toolTip()
    wire = w.scene.wires[(add, "a")]
    assert wire.edge == Edge(new, "out", add, "a") and wire.src.node is item and new in wire.toolTip()
    assert w.scene.selected_node_ids() == [new] and w.selected_node() == new
    assert w.panel.node_id == new and w.panel.header.text() == new
    assert "up to date" in w.panel.status.text()
    assert src not in w.outputs and w.outputs[new]["out"] == 1.0
    assert w.states[new][0] == "ok" and item.state == "ok"
    assert w.doc.undo.count() == n_undo + 1
    # nothing was dirtied, nothing is scheduled, and an evaluation serves everything cached
    assert not w.live.is_scheduled()
    w.evaluate_now()
    assert w.wait_for_evaluation(20) == "ok"
    assert w.last_computed == []
    assert "evaluated: 0 computed, 3 cached" in w.status_label.text()  # every node, from memory
    assert w.outputs[add]["out"] == 2.0

    # the panel edits the renamed node
    w.panel.widgets["value"].spin.setValue(4.0)
    assert w.graph.get(f"{new}.value") == 4.0
    assert w.wait_for_evaluation(20) == "ok"
    assert sorted(w.last_computed) == sorted([new, add]) and w.outputs[add]["out"] == 5.0
    w.doc.undo.undo()
    assert w.graph.get(f"{new}.value") == 1.0
    assert w.wait_for_evaluation(20) == "ok"

    # undo / redo the rename: the old and the new id come back, wires and panel follow
    w.doc.undo.undo()
    assert src in w.graph.nodes and new not in w.graph.nodes
    assert w.scene.items_by_id[src] is item and item.node_id == src
    assert w.scene.wires[(add, "a")].edge.src == src and w.panel.node_id == src
    assert src in w.outputs and new not in w.outputs and src in w.states and new not in w.states
    w.doc.undo.redo()
    assert new in w.graph.nodes and w.scene.wires[(add, "a")].edge.src == new and w.panel.header.text() == new
    assert w.wait_for_evaluation(20) in ("ok", "idle")
    w.evaluate_now()
    assert w.wait_for_evaluation(20) == "ok" and w.last_computed == []


def test_rename_refused_or_cancelled_changes_nothing(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    src, add, src2 = _build(qtbot, w)
    before = dumps(w.graph)
    n_undo = w.doc.undo.count()
    w.scene.select_nodes([src])

    # Edit > Rename… (F2, on the canvas) opens the same editor
    w.view.setFocus()
    w.a_rename.trigger()
    ed = w.rename_editor
    assert ed is not None and ed.text() == src
    qtbot.keyClicks(ed, src2)  # taken
    qtbot.keyClick(ed, Qt.Key_Return)
    assert "cannot rename" in w.statusBar().currentMessage()
    assert f"already a node '{src2}'" in w.statusBar().currentMessage()
    assert dumps(w.graph) == before and w.doc.undo.count() == n_undo

    ed = w.start_rename(src)
    qtbot.keyClicks(ed, "not ok")  # not a slug
    qtbot.keyClick(ed, Qt.Key_Return)
    assert "must be a slug" in w.statusBar().currentMessage()
    assert dumps(w.graph) == before and w.doc.undo.count() == n_undo
    assert w.scene.items_by_id[src].node_id == src

    ed = w.start_rename(src)
    qtbot.keyClicks(ed, "other")
    qtbot.keyClick(ed, Qt.Key_Escape)  # cancelled
    assert w.rename_editor is None
    ed = w.start_rename(src)
    qtbot.keyClick(ed, Qt.Key_Return)  # the same name: nothing to do
    assert dumps(w.graph) == before and w.doc.undo.count() == n_undo

    w.scene.clearSelection()
    assert w.start_rename() is None and "select one node" in w.statusBar().currentMessage()


def test_rename_while_evaluating_keeps_the_result(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    src = w.add_node("test.source", (-300, 0))
    slow = w.add_node("test.slow", (0, 0), {"seconds": 0.6})
    assert w.scene.try_connect(f"{src}.out", f"{slow}.a") is None
    qtbot.waitUntil(lambda: w.scene.items_by_id[slow].state == "computing", timeout=5000)
    assert w.rename_node(slow, "slowpoke")
    assert w.wait_for_evaluation(10) == "ok"
    # the job ran on the old id: its events and outputs land on the renamed node
    assert w.states["slowpoke"][0] == "ok" and w.scene.items_by_id["slowpoke"].state == "ok"
    assert "slowpoke" in w.outputs and slow not in w.outputs and slow not in w.states


def test_moving_a_wire_to_another_input_is_one_undo_step(make_window, test_registry, qtbot):
    w = make_window(test_registry)
    src, add, src2 = _build(qtbot, w)
    add2 = w.add_node("test.add", (300, 250))
    qtbot.wait(10)
    w.view.frame_all()
    start = {(e.src, e.dst, e.dst_port) for e in w.graph.edges}
    n = w.doc.undo.count()

    # pick the wire up at add.a and drop it on add2.a: one step
    _drag(qtbot, w, _port_pos(w, add, "a", False), _port_pos(w, add2, "a", False))
    moved = {(src, add2, "a"), (src2, add, "b")}
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == moved
    assert set(w.scene.wires) == {(add2, "a"), (add, "b")} and all(x.isVisible() for x in w.scene.wires.values())
    assert w.doc.undo.count() == n + 1
    w.doc.undo.undo()
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == start
    w.doc.undo.redo()
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == moved
    w.doc.undo.undo()

    # onto an input fed by another wire: it replaces that wire, still one step
    _drag(qtbot, w, _port_pos(w, add, "a", False), _port_pos(w, add, "b", False))
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == {(src, add, "b")}
    assert w.doc.undo.count() == n + 1
    w.doc.undo.undo()
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == start

    # dropped back on its own input: nothing happens; on empty space: removed (one step)
    _drag(qtbot, w, _port_pos(w, add, "a", False), _port_pos(w, add, "a", False))
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == start and w.doc.undo.index() == n
    assert w.scene.wires[(add, "a")].isVisible()
    far = _port_pos(w, add2, "a", False) + QPoint(0, 120)
    _drag(qtbot, w, _port_pos(w, add, "a", False), far)
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == {(src2, add, "b")}
    assert w.doc.undo.index() == n + 1
    w.doc.undo.undo()
    assert {(e.src, e.dst, e.dst_port) for e in w.graph.edges} == start
