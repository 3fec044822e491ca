"""The editor's main window: canvas, parameter panel and viewers, composed with the
document and live evaluation.

``MainWindow`` builds the docks, actions, menus and toolbar and wires them to two
controllers: ``documents`` (``DocumentController``: files, autosave, recovery, recent
files, the title) and ``live`` (``LiveEvaluation``: the background evaluation and what
it made). Their signals become node badges, the panel's status line, the status bar
and the viewers' data. The window keeps the editing on the canvas: add, delete,
copy/paste, rename in place (double-click a title, or Edit > Rename…, F2; the scene
and the controllers re-file what they keep by id), Edit > Lay Out Graph (one undo
step), subgraph presets, the tools, Evaluate > Write Outputs (the whole graph and its
exports into an output folder, as ``hairgraph run --out``) and screenshots. The parameter dock folds away
while no node is selected. Prompts go through ``ask`` so tests can answer them; the
offscreen platform plugin's warnings about itself are kept off the console
(``install_qt_message_filter``). What moved to a controller is still reachable from
the window (``open_file``, ``outputs``, ``evaluated``…): the tools, the benchmark and
the tests use it there.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from PySide6.QtCore import QEvent, QPointF, QSettings, Qt, QTimer, qFormatLogMessage, qInstallMessageHandler
from PySide6.QtGui import QAction, QGuiApplication, QKeySequence
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QInputDialog,
    QLabel,
    QLineEdit,
    QMainWindow,
    QMenu,
    QMessageBox,
    QProgressBar,
)

from hairgraph.catalog import default_registry
from hairgraph.errors import HairgraphError
from hairgraph.graph import Graph

from . import theme
from .canvas import GraphScene, GraphView
from .documents import DocumentController
from .live_eval import LiveEvaluation
from .params import ParamPanel
from .search import NodeSearch
from .viewers import FrameViewer, KeyFrameViewer, MatchViewer, TransitionViewer, View3D

OUTPUT_FOLDERS_KEY = "write_outputs/folders"  # JSON {graph file: the folder its outputs were last written to}

# Warnings the offscreen platform plugin prints about itself, never about the editor:
# QPlatformWindow's default propagateSizeHints() warns whenever a window's size limits
# change (a dock shown or hidden, a layout's minimum growing), and the offscreen plugin
# (used for --screenshot and the tests) does not override it; a real windowing system does.
OFFSCREEN_PLUGIN_NOISE = frozenset({"This plugin does not support propagateSizeHints()"})


def install_qt_message_filter() -> None:
    """Drop exactly ``OFFSCREEN_PLUGIN_NOISE`` on the offscreen platform and pass every
    other Qt message on to the handler that was there (Qt's own output by default).
    Installing it twice keeps one filter."""
    previous = None

    def handler(mode, context, message):
        if message in OFFSCREEN_PLUGIN_NOISE and QGuiApplication.platformName() == "offscreen":
            return
        if previous is not None:
            previous(mode, context, message)
        else:
            sys.stderr.write(qFormatLogMessage(mode, context, message) + "\n")

    handler.hairgraph_filter = True
    previous = qInstallMessageHandler(handler)
    if getattr(previous, "hairgraph_filter", False):
        qInstallMessageHandler(previous)  # already filtering: keep that one


def _delegated(controller: str, name: str, settable: bool = False) -> property:
    """``window.<name>`` read (and, if ``settable``, written) as ``window.<controller>.<name>``."""

    def get(self):
        return getattr(getattr(self, controller), name)

    def set_(self, value):
        setattr(getattr(self, controller), name, value)

    return property(get, set_ if settable else None, doc=f"``self.{controller}.{name}``")


def _add_actions(target, actions) -> None:
    """Fill a menu or a toolbar; None is a separator."""
    for a in actions:
        target.addSeparator() if a is None else target.addAction(a)


class MainWindow(QMainWindow):
    # What lives on a controller, as the tools, the benchmark and the tests reach it.
    open_file = _delegated("documents", "open_file")
    save_to = _delegated("documents", "save_to")
    autosave = _delegated("documents", "autosave")
    maybe_recover = _delegated("documents", "maybe_recover")
    is_dirty = _delegated("documents", "is_dirty")
    evaluate_now = _delegated("live", "evaluate_now")
    wait_for_evaluation = _delegated("live", "wait_for_evaluation")
    evaluated = _delegated("live", "evaluated")  # signal: "ok" | "cancelled" | error, a current job ended
    frames_shown = _delegated("live", "frames_shown")  # signal: the frames evaluated first and shown
    worker = _delegated("live", "worker")
    outputs = _delegated("live", "outputs")
    states = _delegated("live", "states")
    gen = _delegated("live", "gen")
    last_computed = _delegated("live", "last_computed")
    auto_eval = _delegated("live", "auto_eval", settable=True)

    def __init__(
        self,
        registry=None,
        settings: QSettings | None = None,
        recovery_dir: Path | None = None,
        auto_eval=True,
        disk=None,
    ):
        """disk: a ``DiskCache`` the evaluations read and fill, as ``hairgraph run``
        does (``hairgraph editor`` passes the user's); None: results in memory only."""
        super().__init__()
        install_qt_message_filter()
        settings = settings or QSettings("hairgraph", "editor")
        self.documents = DocumentController(self, registry or default_registry(), settings, recovery_dir)
        self.doc = self.documents.doc
        self.rename_editor: QLineEdit | None = None

        # The scene connects to the document first: the controllers' node events find
        # its items already added, re-filed or rebuilt.
        self.scene = GraphScene(self.doc, self)
        self.view = GraphView(self.scene)
        self.setCentralWidget(self.view)
        self.panel = ParamPanel(self.doc)
        self._docks()
        self.live = LiveEvaluation(self.doc, self.frame_viewer, auto_eval, self, disk=disk)
        # the key frame under the sketch in the key-frame view is drawn first too
        self.live.also_shown = lambda: self.keyframe_viewer.shown_frames() if self.d_key.isVisible() else ()
        self._actions()
        self._menus()
        self.status_label = QLabel("")
        self.progress = QProgressBar()
        self.progress.setMaximumWidth(180)
        self.progress.setMaximumHeight(14)
        self.progress.setTextVisible(False)
        self.progress.hide()
        self.statusBar().addWidget(self.status_label, 1)
        self.statusBar().addPermanentWidget(self.progress)
        # Qt hides the status line under a passing message only if it is on screen when
        # the message comes: a file opened before the window shows had the two drawn over
        # each other. The line follows the message instead, whenever it comes and goes.
        self.statusBar().messageChanged.connect(lambda text: self.status_label.setVisible(not text))

        self.documents.title_changed.connect(self.setWindowTitle)
        self.documents.message.connect(self.show_message)
        self.documents.recent_files_changed.connect(self._rebuild_recent)
        self.live.node_state_changed.connect(self._show_node_state)
        self.live.outputs_changed.connect(self.refresh_viewers)
        self.live.status.connect(self.status_label.setText)
        self.live.running.connect(self._show_running)
        self.doc.changed.connect(self._on_graph_change)
        self.doc.reset.connect(self._on_reset)
        self.scene.selectionChanged.connect(self._on_selection)
        self.scene.message.connect(self.show_message)
        self.scene.rename_requested.connect(self.start_rename)
        self.panel.message.connect(self.show_message)
        self.view.request_add.connect(self.open_search)
        self.view.node_menu_requested = self._node_menu
        self.resize(1600, 960)
        self.setWindowTitle(self.documents.title())
        self._on_reset()
        self.refresh_viewers()  # the viewers say what they wait for

    @property
    def graph(self) -> Graph:
        return self.doc.graph

    # layout ---------------------------------------------------------------------------
    def _dock(self, title: str, widget, area, name: str) -> QDockWidget:
        d = QDockWidget(title, self)
        d.setObjectName(name)
        d.setWidget(widget)
        d.setFeatures(QDockWidget.DockWidgetMovable | QDockWidget.DockWidgetFloatable | QDockWidget.DockWidgetClosable)
        self.addDockWidget(area, d)
        return d

    def _docks(self):
        self.frame_viewer = FrameViewer()
        self.view3d = View3D()
        self.transition = TransitionViewer()
        self.match_viewer = MatchViewer()
        self.keyframe_viewer = KeyFrameViewer()
        self.d_params = self._dock("Parameters", self.panel, Qt.RightDockWidgetArea, "params")
        # An empty panel only takes room: it folds away while nothing is selected.
        self.panel.showing_node.connect(self._fold_params)
        self.d_frames = self._dock("Frame viewer", self.frame_viewer, Qt.RightDockWidgetArea, "frames")
        self.d_3d = self._dock("3D view", self.view3d, Qt.RightDockWidgetArea, "view3d")
        self.splitDockWidget(self.d_params, self.d_frames, Qt.Horizontal)
        self.splitDockWidget(self.d_frames, self.d_3d, Qt.Vertical)
        self.d_curve = self._dock("Transition S(t)", self.transition, Qt.BottomDockWidgetArea, "curve")
        self.d_match = self._dock("Match errors", self.match_viewer, Qt.BottomDockWidgetArea, "match")
        self.splitDockWidget(self.d_curve, self.d_match, Qt.Horizontal)
        self.viewer_docks = [self.d_frames, self.d_3d, self.d_curve, self.d_match]
        self.d_key = self._dock("Key frame", self.keyframe_viewer, Qt.BottomDockWidgetArea, "keyframe")
        # Beside the others, not behind a tab: a key frame is read at image scale, and a
        # 16:9 frame needs the height it gets here to show the sketch at a readable size.
        self.splitDockWidget(self.d_match, self.d_key, Qt.Horizontal)
        self.viewer_docks.append(self.d_key)
        self.resizeDocks([self.d_curve], [290], Qt.Vertical)
        self.resizeDocks([self.d_curve, self.d_match, self.d_key], [5, 4, 6], Qt.Horizontal)
        self._params_width = 390
        self.d_params.hide()  # nothing is selected yet: its room is the canvas's
        self.resizeDocks([self.d_frames], [470], Qt.Horizontal)

    def _fold_params(self, showing: bool):
        """The parameter dock is there while a node is selected. The viewers beside it
        keep their width either way: the room comes from, and goes back to, the canvas."""
        if showing != self.d_params.isHidden():
            return
        viewers_width = self.d_frames.width()
        if not showing:
            self._params_width = self.d_params.width()  # a width the user gave it comes back
        self.d_params.setVisible(showing)
        if not self.isVisible():
            return
        if showing:
            self.resizeDocks([self.d_params, self.d_frames], [self._params_width, viewers_width], Qt.Horizontal)
        else:
            self.resizeDocks([self.d_frames], [viewers_width], Qt.Horizontal)

    def _act(self, text, slot, shortcut=None, tip=""):
        a = QAction(text, self)
        if shortcut:
            a.setShortcut(QKeySequence(shortcut))
        a.setStatusTip(tip)
        a.triggered.connect(slot)
        return a

    def _actions(self):
        A = self._act
        docs = self.documents
        self.a_new = A("&New", docs.file_new, QKeySequence.New)
        self.a_open = A("&Open…", docs.file_open, QKeySequence.Open)
        self.a_save = A("&Save", docs.file_save, QKeySequence.Save)
        self.a_save_as = A("Save &As…", docs.file_save_as, QKeySequence.SaveAs)
        self.a_quit = A("&Quit", self.close, QKeySequence.Quit)
        self.a_template = A(
            "Sketch &Template…", lambda: self.sketch_template(), tip="the current frame as an SVG to draw a sketch over"
        )
        self.a_undo = self.doc.undo.createUndoAction(self, "&Undo")
        self.a_undo.setShortcut(QKeySequence.Undo)
        self.a_redo = self.doc.undo.createRedoAction(self, "&Redo")
        self.a_redo.setShortcut(QKeySequence.Redo)
        # The stack renames these to "Undo connect a.b -> c.d": right for the menu, too
        # wide for the toolbar, which shows the short icon text.
        self.a_undo.setIconText("Undo")
        self.a_redo.setIconText("Redo")
        self.a_copy = A("&Copy", self.copy, QKeySequence.Copy)
        self.a_paste = A("&Paste", self.paste, QKeySequence.Paste)
        self.a_dup = A("&Duplicate", self.duplicate, "Ctrl+D")
        self.a_delete = A("&Delete", self.delete_selection, QKeySequence.Delete)
        self.a_delete.setShortcuts([QKeySequence.Delete, QKeySequence(Qt.Key_Backspace)])
        self.a_rename = A("&Rename…", lambda: self.start_rename(), "F2", "give the selected node another id")
        self.a_select_all = A("Select &All", self.select_all, QKeySequence.SelectAll)
        self.a_frame = A("&Frame All", lambda: self.view.frame_all(), "Home")
        self.a_lay_out = A(
            "&Lay Out Graph", self.lay_out_graph, "Ctrl+L", "place the nodes in columns, wires left to right"
        )
        self.a_preset = A("Save Selection as &Subgraph Preset…", self.save_selection_preset)
        self.a_search = A("&Add Node…", lambda: self.open_search(self.view.scene_centre()), "Ctrl+Space")
        self.a_eval = A("&Evaluate", self.live.evaluate_now, "F5")
        self.a_cancel = A("&Cancel Evaluation", self.cancel_eval, "Esc")
        self.a_auto = A("&Live Evaluation", self.live.set_auto_eval)
        self.a_auto.setCheckable(True)
        self.a_auto.setChecked(self.live.auto_eval)
        self.a_write = A(
            "&Write Outputs",
            lambda: self.write_outputs(),
            "Ctrl+Shift+R",
            "run the whole graph, its exports too, into the output folder (as hairgraph run --out)",
        )
        self.a_write_to = A("Write Outputs &To…", lambda: self.write_outputs(ask=True), tip="choose the output folder")
        self.a_locks = A("&Lock Editor…", self.open_lock_editor)
        self.a_sketch = A("&Sketch Tool…", self.open_sketch_tool)
        # Shortcuts a text field also uses (copy, delete, Esc…) belong to the canvas only.
        canvas_only = (self.a_copy, self.a_paste, self.a_dup, self.a_delete, self.a_rename, self.a_select_all)
        for a in (*canvas_only, self.a_cancel):
            a.setShortcutContext(Qt.WidgetWithChildrenShortcut)
            self.view.addAction(a)

    def _menus(self):
        mb = self.menuBar()
        f = mb.addMenu("&File")
        _add_actions(f, (self.a_new, self.a_open))
        self.recent_menu = f.addMenu("Open &Recent")
        _add_actions(f, (None, self.a_save, self.a_save_as, None, self.a_template, None, self.a_quit))
        _add_actions(
            mb.addMenu("&Edit"),
            (self.a_undo, self.a_redo, None, self.a_copy, self.a_paste, self.a_dup, self.a_delete, self.a_rename)
            + (None, self.a_select_all, self.a_frame, self.a_lay_out, None, self.a_preset),
        )
        self.add_menu = mb.addMenu("&Add")
        _add_actions(
            mb.addMenu("E&valuate"), (self.a_eval, self.a_cancel, self.a_auto, None, self.a_write, self.a_write_to)
        )
        _add_actions(mb.addMenu("&Tools"), (self.a_locks, self.a_sketch))
        _add_actions(mb.addMenu("&Window"), [d.toggleViewAction() for d in [self.d_params, *self.viewer_docks]])
        tb = self.addToolBar("main")
        tb.setObjectName("toolbar")
        tb.setMovable(False)
        _add_actions(
            tb,
            (self.a_new, self.a_open, self.a_save, None, self.a_undo, self.a_redo, None, self.a_search, self.a_frame)
            + (self.a_lay_out, None, self.a_eval, self.a_cancel, self.a_auto, None, self.a_write),
        )
        self._rebuild_recent()

    def _rebuild_recent(self, files: list[str] | None = None):
        files = self.documents.recent_files() if files is None else files
        self.recent_menu.clear()
        for f in files:
            self.recent_menu.addAction(f).triggered.connect(lambda _=False, f=f: self.documents.open_file(f))
        self.recent_menu.setEnabled(bool(files))

    def _rebuild_add_menu(self):
        m = self.add_menu
        m.clear()
        m.addAction(self.a_search)
        m.addSeparator()
        reg = self.doc.graph.registry
        cats: dict[str, list] = {}
        for nt in reg.types():
            cats.setdefault(nt.category, []).append(nt)
        for cat in sorted(cats):
            sub = m.addMenu(cat)
            for nt in cats[cat]:
                a = sub.addAction(nt.type_id)
                a.setToolTip(nt.doc)
                a.triggered.connect(lambda _=False, t=nt.type_id: self.add_node(t, self.view.scene_centre()))
            sub.setToolTipsVisible(True)
        if reg.param_presets:
            sub = m.addMenu("Parameter presets")
            for type_id, presets in sorted(reg.param_presets.items()):
                for name, values in sorted(presets.items()):
                    a = sub.addAction(f"{type_id} · {name}")
                    a.triggered.connect(
                        lambda _=False, t=type_id, v=values: self.add_node(t, self.view.scene_centre(), v)
                    )

    # what the controllers report --------------------------------------------------------
    def show_message(self, text: str, ms: int = 6000):
        self.statusBar().showMessage(text, ms)

    def ask(self, title: str, text: str, buttons, default):
        """A modal question (tests replace this to answer it)."""
        return QMessageBox.question(self, title, text, buttons, default)

    def _show_node_state(self, nid: str, state: str, badge: str, reason: str, progress):
        item = self.scene.items_by_id.get(nid)
        if item is not None:
            item.set_state(state, badge, reason, progress)
        if nid == self.panel.node_id:
            self.panel.set_status(self.live.status_text(nid))

    def _show_running(self, running: bool):
        if running:
            self.progress.setRange(0, 0)  # busy: a job's length is not known ahead
        self.progress.setVisible(running)

    def _on_reset(self):
        self._rebuild_add_menu()  # another graph may bring its own node types and presets
        QTimer.singleShot(0, self.view.frame_all)

    def _on_graph_change(self, event: str, info: dict):
        if event == "node_renamed":
            self._follow_rename(info["old"], info["node"])
        elif event == "param_changed" and info.get("param") == "c":
            self.transition.set_node(self.graph, self.panel.node_id)

    def _follow_rename(self, old: str, new: str):
        """The views follow a rename (the controllers and the scene re-file their own)."""
        if self.panel.node_id == new:
            self.panel.set_status(self.live.status_text(new))
        ed = getattr(self, "lock_editor", None)
        if ed is not None and getattr(ed, "node_id", None) == old:
            ed.node_id = new
            ed.setWindowTitle(f"Lock editor — {new}")
        self.transition.set_node(self.graph, self.selected_node())

    def cancel_eval(self):
        if self.live.cancel_eval():
            self.show_message("cancelling the evaluation…")

    def closeEvent(self, e):
        if not self.documents.confirm_discard():
            e.ignore()
            return
        if self.worker.writing():  # closing stops the write: the files so far are whole, report.json not
            answer = self.ask(
                "Writing outputs",
                "Outputs are still being written. Stop writing and close? The files written so far are whole; "
                "report.json is not written.",
                QMessageBox.Discard | QMessageBox.Cancel,
                QMessageBox.Cancel,
            )
            if answer != QMessageBox.Discard:
                e.ignore()
                return
        self.live.stop()
        e.accept()

    # editing --------------------------------------------------------------------------
    def add_node(self, type_id: str, pos=None, params=None) -> str | None:
        if pos is None:
            pos = self.view.scene_centre()
        if isinstance(pos, QPointF):
            pos = (pos.x() - 95, pos.y() - 40)
        # Never drop a node exactly on another one: step down-right until the spot is free.
        taken = {(round(i.pos().x()), round(i.pos().y())) for i in self.scene.items_by_id.values()}
        while (round(pos[0]), round(pos[1])) in taken:
            pos = (pos[0] + 40, pos[1] + 40)
        try:
            nid = self.doc.add_node(type_id, pos, params or {})
        except HairgraphError as e:
            self.show_message(f"cannot add {type_id}: {e}")
            return None
        self.scene.select_nodes([nid])
        return nid

    def open_search(self, scene_pos: QPointF):
        pop = NodeSearch(self.graph.registry, self)
        pop.chosen.connect(lambda e: self.add_node(e["type"], scene_pos, e["params"]))
        gp = self.view.mapToGlobal(self.view.mapFromScene(scene_pos))
        pop.move(gp)
        pop.show()
        pop.edit.setFocus()
        self.search_popup = pop
        return pop

    def _node_menu(self, node_id: str, global_pos):
        if node_id not in self.scene.selected_node_ids():
            self.scene.select_nodes([node_id])
        m = QMenu(self)
        m.addAction(self.a_copy)
        m.addAction(self.a_dup)
        m.addAction(self.a_delete)
        m.addAction(self.a_rename)
        m.addSeparator()
        m.addAction(self.a_preset)
        n = self.graph.nodes[node_id]
        presets = self.graph.registry.param_presets.get(n.type_id, {})
        if presets:
            sub = m.addMenu("Apply preset")
            for name in sorted(presets):
                sub.addAction(name).triggered.connect(lambda _=False, nm=name: self.panel._apply_preset(nm))
        if "layout" in n.params:
            m.addAction(self.a_locks)
        m.exec(global_pos)

    def delete_selection(self):
        ids = self.scene.selected_node_ids()
        edges = [e for e in self.scene.selected_edges() if e.src not in ids and e.dst not in ids]
        if not ids and not edges:
            return
        self.doc.undo.beginMacro("delete")
        for e in edges:
            self.doc.disconnect(e)
        self.doc.remove_nodes(ids)
        self.doc.undo.endMacro()

    def start_rename(self, node_id: str | None = None) -> QLineEdit | None:
        """Open the inline editor over a node's title (the selected node by default):
        Enter renames, Escape or leaving it cancels."""
        node_id = node_id or self.selected_node()
        item = self.scene.items_by_id.get(node_id) if node_id else None
        if item is None:
            self.show_message("select one node to rename it")
            return None
        self.cancel_rename()
        self.scene.select_nodes([node_id])
        self.view.ensureVisible(item, 20, 20)
        rect = self.view.mapFromScene(item.mapToScene(item.title_rect())).boundingRect()
        ed = QLineEdit(node_id, self.view.viewport())
        ed.setObjectName("renameEditor")
        ed.setToolTip("a slug: letters, digits, '_' or '-' · Enter renames, Esc cancels")
        ed.setGeometry(rect.x(), rect.y(), max(rect.width(), 120), max(rect.height(), ed.sizeHint().height()))
        ed.selectAll()
        done = {"v": False}

        def finish(apply: bool):
            if done["v"]:
                return
            done["v"] = True
            text = ed.text().strip()
            if self.rename_editor is ed:
                self.rename_editor = None
            ed.hide()
            ed.deleteLater()
            self.view.setFocus()
            if apply:
                self.rename_node(node_id, text)

        ed.returnPressed.connect(lambda: finish(True))
        ed.editingFinished.connect(lambda: finish(False))  # focus left without Enter: cancel
        ed.cancel = lambda: finish(False)
        ed.installEventFilter(self)
        ed.show()
        ed.setFocus()
        self.rename_editor = ed
        return ed

    def cancel_rename(self):
        if self.rename_editor is not None:
            self.rename_editor.cancel()

    def eventFilter(self, obj, e):
        if obj is self.rename_editor and e.type() == QEvent.KeyPress and e.key() == Qt.Key_Escape:
            self.cancel_rename()
            return True
        return super().eventFilter(obj, e)

    def rename_node(self, node_id: str, new_id: str) -> bool:
        """Rename through the undo stack; a refused name shows the reason and changes
        nothing. True when the node was renamed."""
        if node_id not in self.graph.nodes:
            return False
        try:
            renamed = self.doc.rename(node_id, new_id)
        except HairgraphError as e:
            self.show_message(f"cannot rename {node_id}: {getattr(e, 'reason', None) or e}")
            return False
        if renamed:
            self.show_message(f"renamed {node_id} to {new_id}", 3000)
        return renamed

    def copy(self):
        ids = self.scene.selected_node_ids()
        if ids:
            QGuiApplication.clipboard().setText(self.doc.copy_text(ids))

    def paste(self):
        new = self.doc.paste_text(QGuiApplication.clipboard().text())
        if new:
            self.scene.select_nodes(new)

    def duplicate(self):
        ids = self.scene.selected_node_ids()
        if ids:
            self.scene.select_nodes(self.doc.paste_text(self.doc.copy_text(ids)))

    def select_all(self):
        for it in self.scene.items_by_id.values():
            it.setSelected(True)

    def lay_out_graph(self):
        """Edit > Lay Out Graph: every node placed by the layered layout (one undo step),
        then the view frames them."""
        self.scene.lay_out()
        self.view.frame_all()

    def save_selection_preset(self):
        from hairgraph.catalog import user_preset_dirs
        from hairgraph.presets import add_preset, save_preset, subgraph_preset_from

        ids = self.scene.selected_node_ids()
        if not ids:
            self.show_message("select the nodes to save as a preset first")
            return
        name, ok = QInputDialog.getText(self, "Save subgraph preset", "Preset name (a slug):")
        if not ok or not name:
            return
        try:
            doc = subgraph_preset_from(self.graph, ids, name)
            folder = user_preset_dirs()[0]
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"{name}.hgpreset"
            save_preset(doc, path)
            add_preset(self.graph.registry, doc, str(path))
        except (HairgraphError, OSError) as e:
            self.show_message(f"cannot save the preset: {e}")
            return
        self._rebuild_add_menu()
        self.show_message(f"saved preset.{name} to {path}")

    # selection & viewers ------------------------------------------------------------
    def selected_node(self) -> str | None:
        ids = self.scene.selected_node_ids()
        return ids[0] if len(ids) == 1 else None

    def _on_selection(self):
        nid = self.selected_node()
        if nid != self.panel.node_id:
            self.panel.show_node(nid, self.live.status_text(nid) if nid else "")
        self.transition.set_node(self.graph, nid)
        self.refresh_viewers()

    def refresh_viewers(self):
        order = [n for n in self.graph.topological_order() if n in self.live.outputs]
        sel = self.selected_node()
        for v in (self.frame_viewer, self.view3d, self.match_viewer, self.keyframe_viewer):
            if v is None:
                continue
            try:
                v.set_data(self.live.outputs, order, sel)
            except Exception as e:  # a viewer must never take the editor down
                self.show_message(f"{type(v).__name__}: {type(e).__name__}: {e}")

    # tools ----------------------------------------------------------------------------
    def open_lock_editor(self):
        from .lock_editor import LockEditor

        nid = self.selected_node()
        if nid is None or "layout" not in self.graph.nodes[nid].params:
            cands = [n for n, x in self.graph.nodes.items() if "layout" in x.params]
            nid = cands[0] if cands else None
        self.lock_editor = LockEditor(self, nid)
        self.lock_editor.show()
        return self.lock_editor

    def open_sketch_tool(self):
        from .sketch_tool import SketchTool

        self.sketch_tool = SketchTool(self)
        self.sketch_tool.show()
        return self.sketch_tool

    def sketch_template(self, path=None, frame: int | None = None) -> str | None:
        """Write the frame viewer's current frame as a sketch template SVG (asks where
        unless ``path`` is given); returns the path, or None (cancelled or refused)."""
        from hairgraph.sketch_template import write_sketch_template

        frame = self.frame_viewer.slider.value() if frame is None else int(frame)
        if path is None:
            start = str(self.documents.last_dir() / f"sketch_{frame:04d}.svg")
            path, _ = QFileDialog.getSaveFileName(self, "Sketch Template", start, "SVG (*.svg)")
            if not path:
                return None
        QApplication.setOverrideCursor(Qt.WaitCursor)
        try:
            write_sketch_template(
                self.graph.copy(), frame, path, memory=self.live.worker.memory, disk=self.live.worker.disk
            )
        except HairgraphError as e:
            self.show_message(f"sketch template: {e}")
            return None
        finally:
            QApplication.restoreOverrideCursor()
        self.show_message(f"wrote {path} (frame {frame}): draw over it, then add it to sketch.load's paths")
        return str(path)

    # writing outputs ------------------------------------------------------------------
    def _output_folders(self) -> dict:
        """{graph file: the folder its outputs were last written to}, from the settings
        ({} where they hold none, or something else)."""
        try:
            folders = json.loads(str(self.documents.settings.value(OUTPUT_FOLDERS_KEY, "{}")))
        except ValueError:
            return {}
        return folders if isinstance(folders, dict) else {}

    def output_folder(self) -> str | None:
        """The folder this graph's outputs were last written to from the editor, or None."""
        folder = self._output_folders().get(str(self.graph.path or ""))
        return folder if isinstance(folder, str) and folder else None

    def write_outputs(self, folder=None, ask: bool = False) -> str | None:
        """Write the graph's files (its exports') and report.json into ``folder``: by
        default the one this graph last wrote to, asked for the first time (or always,
        ``ask``; the dialog opens beside the graph). Returns the folder, or None when the
        user cancelled the choice or the folder cannot be made (said in the status
        line); the write itself runs in the background and ends with the status line
        (and ``live.written``). A folder is remembered once a write starts there."""
        if folder is None:
            folder = None if ask else self.output_folder()
            if folder is None:
                stem = Path(self.graph.path).stem if self.graph.path else "untitled"
                start = str(self.documents.last_dir() / f"{stem}_out")
                folder = QFileDialog.getExistingDirectory(self, "Write Outputs To", start)
                if not folder:
                    return None
        folder = str(folder)
        if not self.live.write_outputs(folder):
            return None
        folders = self._output_folders()
        folders[str(self.graph.path or "")] = folder
        self.documents.settings.setValue(OUTPUT_FOLDERS_KEY, json.dumps(folders))
        return folder

    # screenshots --------------------------------------------------------------------
    def screenshot(self, png: str, timeout_s: float = 300.0) -> bool:
        self.live.evaluate_now()
        self.live.wait_for_evaluation(timeout_s)
        self.refresh_viewers()
        for _ in range(3):
            QApplication.processEvents()
        self.view.frame_all()
        QApplication.processEvents()
        return self.grab().save(str(png))


def run(args) -> int:
    """``hairgraph editor [FILE] [--screenshot PNG]``."""
    if getattr(args, "screenshot", None) and not os.environ.get("QT_QPA_PLATFORM") and not os.environ.get("DISPLAY"):
        os.environ["QT_QPA_PLATFORM"] = "offscreen"  # a screenshot needs no screen
    app = QApplication.instance() or QApplication([])
    app.setApplicationName("hairgraph")
    app.setOrganizationName("hairgraph")
    theme.apply(app)
    shot = getattr(args, "screenshot", None)
    if shot:
        os.environ.setdefault("HAIRGRAPH_EDITOR_QUIET", "1")
    if args.file and not Path(args.file).is_file():
        # before the window (and its evaluation thread) exists: nothing to take down
        why = "is a folder, not a file" if Path(args.file).is_dir() else "no such file"
        sys.stderr.write(f"hairgraph: {args.file}: {why}\n")
        return 2
    win = MainWindow(disk=getattr(args, "disk_cache", None))
    if shot:
        win.resize(1920, 1200)  # room for the canvas and every viewer in one picture
    if args.file:
        if not win.documents.open_file(args.file, confirm=False, offer_recovery=not shot):
            why = win.documents.open_error or f"cannot open {args.file}"
            sys.stderr.write(f"hairgraph: {why}\n")
            win.live.stop()  # the evaluation thread ends before the process does
            return 2
    elif not shot:
        win.documents.maybe_recover(None)
    win.show()
    if shot:
        QApplication.processEvents()
        ok = win.screenshot(shot)
        for nid, (state, _text, reason) in sorted(win.live.states.items()):
            if state == "failed":  # a bug report wants to know what the picture is missing
                sys.stderr.write(f"hairgraph: node {nid!r} failed: {reason}\n")
        win.documents.mark_clean()
        win.close()
        return 0 if ok else 1
    rc = app.exec()
    return int(rc)
