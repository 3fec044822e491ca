"""A readable editor: "Lay out graph" (wires left to right, one undo step, framed), the
key-frame view at image scale over the rendered key frame, the parameter panel folded
away with nothing selected, and no Qt warnings on the console while a shipped graph is
opened, shown and evaluated."""

from __future__ import annotations

import gc
import json

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QtMsgType, qInstallMessageHandler
from PySide6.QtWidgets import QApplication

from hairgraph.editor.app import install_qt_message_filter
from hairgraph.editor.canvas import NODE_W
from hairgraph.types import Camera
from hairgraph.types.render import Frames
from hairgraph.types.sketch import Sketch, Sketches
from tests.conftest import ROOT
from tests.support.small_graphs import shrink

GRAPHS = sorted((ROOT / "graphs").glob("*.hgraph"))


def _open(w, path):
    assert w.open_file(path, confirm=False, offer_recovery=False)


def _backward_wires(w) -> list:
    items = w.scene.items_by_id
    return [e for e in w.graph.edges if not items[e.src].pos().x() + NODE_W < items[e.dst].pos().x()]


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_lay_out_graph_runs_every_wire_forward_in_one_undo_step(make_window, qtbot, path):
    w = make_window(auto_eval=False)
    _open(w, path)
    # Scramble first: a shipped graph is saved laid out already.
    ids = sorted(w.graph.nodes)
    w.doc.move_nodes({nid: (w.graph.nodes[nid].ui["pos"], (-80.0 * i, 37.0 * (i % 3))) for i, nid in enumerate(ids)})
    scrambled = {nid: tuple(w.graph.nodes[nid].ui["pos"]) for nid in ids}
    assert _backward_wires(w)
    steps = w.doc.undo.count()

    w.a_lay_out.trigger()
    qtbot.wait(10)
    assert w.doc.undo.count() == steps + 1
    assert w.doc.undo.undoText() == "lay out graph"
    assert not _backward_wires(w)
    laid_out = {nid: tuple(w.graph.nodes[nid].ui["pos"]) for nid in ids}
    shown = w.view.mapToScene(w.view.viewport().rect()).boundingRect()
    for item in w.scene.items_by_id.values():  # framed: every card in view
        assert shown.contains(item.sceneBoundingRect())

    w.doc.undo.undo()
    assert {nid: tuple(w.graph.nodes[nid].ui["pos"]) for nid in ids} == scrambled
    w.doc.undo.redo()
    assert {nid: tuple(w.graph.nodes[nid].ui["pos"]) for nid in ids} == laid_out
    saved = {nid: tuple(n["ui"]["pos"]) for nid, n in json.loads(path.read_text())["nodes"].items()}
    assert laid_out == saved  # the files are saved as the command lays them out


def _key_data(width=640, height=360, crowded=8):
    """One key sketch whose strokes all end close together, and frames whose key frame
    is a flat colour."""
    cam = Camera(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]), 30.0, width, height)
    raw = tuple(np.array([[300.0 + 4 * j, 100.0], [305.0 + 3 * j, 200.0 + j]]) for j in range(crowded))
    ids = tuple(f"lock_{j}" for j in range(crowded))
    sk = Sketch(
        frame=3,
        camera=cam,
        lock_ids=ids,
        lock_index=np.arange(crowded),
        points=np.stack([np.linspace(r[0], r[1], 5) for r in raw]),
        raw=raw,
    )
    sketches = Sketches(sketches=(sk,), lock_ids=ids, n_links=4)
    images = np.zeros((2, height // 2, width // 2, 3), np.uint8)  # rendered at half size
    images[1] = (10, 200, 30)
    frames = Frames(images=images, frame_image=np.array([0, 0, 0, 1, 1], np.int32))
    return sketches, frames


def test_key_frame_view_is_the_image_with_the_rendered_key_frame_under_it(make_window, qtbot):
    w = make_window(auto_eval=False)
    kv = w.keyframe_viewer
    sketches, frames = _key_data()
    kv.set_data({"sketches": {"sketches": sketches}}, ["sketches"], None)
    assert kv.image_item is None  # nothing rendered yet: no background
    kv.set_data({"sketches": {"sketches": sketches}, "toon": {"frames": frames}}, ["sketches", "toon"], None)
    qtbot.wait(20)

    vb = kv.view
    assert vb.targetRange() == [[0.0, 640.0], [0.0, 360.0]]
    (x0, x1), (y0, y1) = vb.viewRange()
    assert x0 <= 0.5 and x1 >= 639.5 and y0 <= 0.5 and y1 >= 359.5  # the whole image in view
    assert vb.yInverted() and vb.state["aspectLocked"] == 1.0  # y down, square pixels
    assert kv.image_item is not None
    assert np.array_equal(kv.image_item.image, frames.frame(3))
    rect = kv.image_item.mapRectToParent(kv.image_item.boundingRect())
    assert (rect.x(), rect.y(), rect.width(), rect.height()) == (0.0, 0.0, 640.0, 360.0)

    # lock ids: every one shown, none covering another
    boxes = [t.sceneBoundingRect() for t, _ in kv.labels]
    assert [t.toPlainText() for t, _ in kv.labels] == list(sketches.lock_ids)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.intersects(b)


def test_param_panel_folds_away_with_nothing_selected(make_window, test_registry, qtbot):
    w = make_window(test_registry, auto_eval=False)
    assert w.d_params.isHidden()
    a = w.add_node("test.source")  # selects it
    qtbot.waitUntil(lambda: w.d_params.isVisible())
    assert w.panel.node_id == a
    canvas_with_panel = w.view.width()
    w.scene.clearSelection()
    qtbot.waitUntil(lambda: w.d_params.isHidden())
    qtbot.waitUntil(lambda: w.view.width() > canvas_with_panel)  # the room goes to the canvas
    w.scene.select_nodes([a])
    qtbot.waitUntil(lambda: w.d_params.isVisible())


def test_param_panel_stacks_its_rows_at_the_top_list_fields_included(make_window, qtbot):
    """A list parameter's text field (timeline.transition's c_per_transition) keeps its
    own height: it took the panel's spare height, its box floating in the middle of a
    gap and the parameters after it pushed to the panel's foot."""
    w = make_window(auto_eval=False)
    w.resize(1920, 1200)
    _open(w, ROOT / "graphs" / "wind_demo.hgraph")
    w.show()
    w.scene.select_nodes(["transition"])
    qtbot.waitUntil(lambda: w.panel.node_id == "transition" and w.d_params.isVisible())
    QApplication.processEvents()
    rows = [w.panel.widgets[name] for name in w.graph.nodes["transition"].type.params]
    assert max(r.height() for r in rows) <= 80, [(r.p.name, r.height()) for r in rows]
    bottoms = [r.geometry().bottom() for r in rows]
    assert bottoms == sorted(bottoms) and bottoms[-1] < 80 * len(rows)  # one after another, from the top


def test_a_passing_message_never_lies_over_the_status_line(make_window, qtbot):
    """As ``hairgraph editor FILE`` opens the file before it shows the window: the
    "opened" message and the evaluation's status line were drawn over each other."""
    w = make_window(auto_eval=False)
    w.hide()  # as the editor is before it opens the file it was given
    _open(w, ROOT / "graphs" / "wind_demo.hgraph")  # "opened ..." while the window is hidden
    w.status_label.setText("evaluated: 5 computed, 9 cached")
    w.show()
    qtbot.waitExposed(w)
    assert w.statusBar().currentMessage()
    assert not w.status_label.isVisible()  # under the message, not beside it
    w.statusBar().clearMessage()
    assert w.status_label.isVisible()


def test_no_qt_warnings_opening_showing_and_evaluating_a_shipped_graph(make_window, qtbot):
    messages = []

    def record(mode, context, text):
        if mode in (QtMsgType.QtWarningMsg, QtMsgType.QtCriticalMsg, QtMsgType.QtFatalMsg):
            messages.append(text)

    # Earlier tests' windows are closed, and deleted later: once deleted, their Python
    # side is cycles only the garbage collector frees, and if it runs on the evaluation
    # thread mid-job, Qt warns about the timers their pyqtgraph items' teardown starts
    # there. Delete and free them here, on this thread (an editor has one window).
    QApplication.sendPostedEvents(None, QEvent.DeferredDelete)
    gc.collect()
    before = qInstallMessageHandler(record)
    try:
        w = make_window()  # installs the editor's filter over ``record``
        path = ROOT / "graphs" / "wind_demo.hgraph"
        w.auto_eval = False
        _open(w, path)
        shrink(w.graph, path)  # the suite's small settings
        for dock in [w.d_params, *w.viewer_docks]:
            dock.show()
        w.scene.select_nodes(["toon"])
        qtbot.wait(20)
        w.scene.clearSelection()
        w.lay_out_graph()
        w.evaluate_now()
        assert w.wait_for_evaluation(300) == "ok"
        qtbot.wait(50)
        assert not w.grab().isNull()
        # the key-frame view shows the rendered key frame under the sketch
        kv = w.keyframe_viewer
        assert kv.image_item is not None
        assert kv.view.targetRange() == [[0.0, 1280.0], [0.0, 720.0]]
    finally:
        qInstallMessageHandler(before)
        install_qt_message_filter()  # the windows' teardown still runs offscreen
    assert messages == []


def test_key_frame_view_says_a_key_pose_is_not_fitted_yet(make_window, qtbot):
    """A frame-first pass fits only the key frames the viewed frame shows: the others'
    poses are NaN until the background pass and are never drawn as lines."""
    from hairgraph.types.sketch import DeformedUnits

    w = make_window(auto_eval=False)
    kv = w.keyframe_viewer
    sketches, _ = _key_data()
    F, K, P = 2, len(sketches.lock_ids), 5
    points = np.zeros((1, F, K, P, 3))
    points[..., 1] = np.linspace(0.0, 0.05, P)  # straight down the view, in front of the camera
    units = DeformedUnits(
        key_frames=np.array([3]),
        points=np.full_like(points, np.nan),
        boundary=np.full((1, F, K, P, 2, 3), np.nan),
        head_pose=np.tile(np.eye(4), (1, F, 1, 1)),
        key_offset=np.zeros((1, K), np.int64),
        sequence=np.zeros((1, K), np.int64),
        angle_offsets=np.full((1, K, P - 1), np.nan),
        lock_ids=sketches.lock_ids,
    )
    outputs = {"sketches": {"sketches": sketches}, "deform": {"units": units}}
    kv.set_data(outputs, ["sketches", "deform"], None)
    assert not units.fitted(0) and "key pose (computing)" in kv.info.text()
    assert "deformed key pose" not in [label.text for _, label in kv.legend.items]

    fitted = DeformedUnits(**{**units.__dict__, "points": points, "boundary": np.repeat(points[..., None, :], 2, -2)})
    kv.set_data({**outputs, "deform": {"units": fitted}}, ["sketches", "deform"], None)
    assert fitted.fitted(0) and "computing" not in kv.info.text()
    assert "deformed key pose" in [label.text for _, label in kv.legend.items]


def test_key_frame_view_is_redrawn_only_when_what_it_shows_changes(make_window, qtbot):
    w = make_window(auto_eval=False)
    kv = w.keyframe_viewer
    sketches, frames = _key_data()
    kv.set_data({"sketches": {"sketches": sketches}, "toon": {"frames": frames}}, ["sketches", "toon"], None)
    item = kv.image_item
    assert item is not None
    # another render of the shot (a new c) whose key frame looks the same: nothing redrawn
    again = Frames(images=frames.images.copy(), frame_image=frames.frame_image.copy())
    kv.set_data({"sketches": {"sketches": sketches}, "toon": {"frames": again}}, ["sketches", "toon"], None)
    assert kv.image_item is item
    # a key frame that looks different is drawn again, with its new pixels
    changed = Frames(images=frames.images.copy(), frame_image=frames.frame_image.copy())
    changed.images[1] = (200, 10, 30)
    kv.set_data({"sketches": {"sketches": sketches}, "toon": {"frames": changed}}, ["sketches", "toon"], None)
    assert kv.image_item is not item and np.array_equal(kv.image_item.image, changed.frame(3))
