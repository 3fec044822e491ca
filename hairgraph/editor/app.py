"""The editor's main window: canvas, parameter panel, viewers, files, live evaluation.

This module owns the document lifecycle (new, open, save, save as, recent files,
autosave to a recovery file every minute and the recovery offer when one is left from
a crash, the dirty-document prompt on close) and live evaluation: every change that
dirties nodes schedules a job on the ``EvalThread`` (debounced, and cancelling a
running one, so a slider drag never queues work), and the worker's events become node
badges, the panel's status line and the viewers' data. A node rename (double-click its
title, or Edit > Rename…, F2) re-files everything the window keeps by node id and
evaluates nothing: ids are not part of cache keys. Prompts go through ``ask`` so tests
can answer them.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

from PySide6.QtCore import QEvent, QEventLoop, QPointF, QSettings, QStandardPaths, Qt, QTimer, Signal, Slot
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

from hairgraph.cache import atomic_write_bytes
from hairgraph.errors import HairgraphError
from hairgraph.fileformat import dumps, graph_from_document, graph_registry_for, load, read_document, save
from hairgraph.graph import Graph
from hairgraph.registry import default_registry

from . import theme
from .canvas import GraphScene, GraphView, _short_seconds
from .params import ParamPanel
from .search import NodeSearch
from .undo import Document
from .viewers import FrameViewer, KeyFrameViewer, MatchViewer, TransitionViewer, View3D
from .worker import EvalThread

AUTOSAVE_MS = 60_000
MAX_RECENT = 10
FILE_FILTER = "hairgraph graphs (*.hgraph);;All files (*)"


def default_recovery_dir() -> Path:
    base = QStandardPaths.writableLocation(QStandardPaths.AppLocalDataLocation) or str(Path.home() / ".hairgraph")
    return Path(base) / "recovery"


class MainWindow(QMainWindow):
    evaluated = Signal(str)  # "ok" | "cancelled" | error: a job of the current generation ended

    def __init__(
        self, registry=None, settings: QSettings | None = None, recovery_dir: Path | None = None, auto_eval=True
    ):
        super().__init__()
        self.base_registry = registry or default_registry()
        self.settings = settings or QSettings("hairgraph", "editor")
        self.recovery_dir = Path(recovery_dir) if recovery_dir else default_recovery_dir()
        self.doc = Document(Graph(self.base_registry), self)
        self.force_dirty = False  # a recovered document is unsaved although its stack is clean
        self.outputs: dict[str, dict] = {}
        self.states: dict[str, tuple] = {}
        self.last_seconds: dict[str, float] = {}
        self.last_computed: list[str] = []
        self.last_cached: list[str] = []
        self.gen = 0
        self._job_ids: dict[str, str] = {}  # renames since the current job was submitted: job id -> id now
        self.rename_editor: QLineEdit | None = None
        self._autosaved_revision = -1
        self.auto_eval = auto_eval

        self.scene = GraphScene(self.doc, self)
        self.view = GraphView(self.scene)
        self.setCentralWidget(self.view)
        self.panel = ParamPanel(self.doc)
        self._docks()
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

        self.worker = EvalThread(self)
        self.worker.node_event.connect(self._on_node_event)
        self.worker.job_done.connect(self._on_job_done)
        self.worker.start()
        self._eval_timer = QTimer(self, singleShot=True, interval=40)
        self._eval_timer.timeout.connect(self.evaluate_now)
        self._autosave_timer = QTimer(self, interval=AUTOSAVE_MS)
        self._autosave_timer.timeout.connect(self.autosave)
        self._autosave_timer.start()

        self.doc.changed.connect(self._on_graph_change)
        self.doc.reset.connect(self._on_reset)
        self.doc.undo.cleanChanged.connect(self._on_clean_changed)
        self.scene.selectionChanged.connect(self._on_selection)
        self.scene.message.connect(self.show_message)
        self.scene.rename_requested.connect(self.start_rename)
        self.panel.message.connect(self.show_message)
        self.view.request_add.connect(self.open_search)
        self.view.node_menu_requested = self._node_menu
        self.resize(1600, 960)
        self._update_title()
        self._on_reset()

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
        self.d_frames = self._dock("Frame viewer", self.frame_viewer, Qt.RightDockWidgetArea, "frames")
        self.d_3d = self._dock("3D view", self.view3d, Qt.RightDockWidgetArea, "view3d")
        self.splitDockWidget(self.d_params, self.d_frames, Qt.Horizontal)
        self.splitDockWidget(self.d_frames, self.d_3d, Qt.Vertical)
        self.d_curve = self._dock("Transition S(t)", self.transition, Qt.BottomDockWidgetArea, "curve")
        self.d_match = self._dock("Match errors", self.match_viewer, Qt.BottomDockWidgetArea, "match")
        self.splitDockWidget(self.d_curve, self.d_match, Qt.Horizontal)
        self.viewer_docks = [self.d_frames, self.d_3d, self.d_curve, self.d_match]
        self.d_key = self._dock("Key frame", self.keyframe_viewer, Qt.BottomDockWidgetArea, "keyframe")
        self.tabifyDockWidget(self.d_match, self.d_key)
        self.viewer_docks.append(self.d_key)
        self.resizeDocks([self.d_params, self.d_frames], [390, 470], Qt.Horizontal)
        self.resizeDocks([self.d_curve], [230], Qt.Vertical)

    def _act(self, text, slot, shortcut=None, tip=""):
        a = QAction(text, self)
        if shortcut:
            a.setShortcut(QKeySequence(shortcut))
        a.setStatusTip(tip)
        a.triggered.connect(slot)
        return a

    def _actions(self):
        A = self._act
        self.a_new = A("&New", self.file_new, QKeySequence.New)
        self.a_open = A("&Open…", self.file_open, QKeySequence.Open)
        self.a_save = A("&Save", self.file_save, QKeySequence.Save)
        self.a_save_as = A("Save &As…", self.file_save_as, QKeySequence.SaveAs)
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
        self.a_preset = A("Save Selection as &Subgraph Preset…", self.save_selection_preset)
        self.a_search = A("&Add Node…", lambda: self.open_search(self.view.scene_centre()), "Ctrl+Space")
        self.a_eval = A("&Evaluate", self.evaluate_now, "F5")
        self.a_cancel = A("&Cancel Evaluation", self.cancel_eval, "Esc")
        self.a_auto = A("&Live Evaluation", self._toggle_auto)
        self.a_auto.setCheckable(True)
        self.a_auto.setChecked(self.auto_eval)
        self.a_locks = A("&Lock Editor…", self.open_lock_editor)
        self.a_sketch = A("&Sketch Tool…", self.open_sketch_tool)
        for a in (
            self.a_copy,
            self.a_paste,
            self.a_dup,
            self.a_delete,
            self.a_rename,
            self.a_select_all,
            self.a_cancel,
        ):
            a.setShortcutContext(Qt.WidgetWithChildrenShortcut)
            self.view.addAction(a)

    def _menus(self):
        mb = self.menuBar()
        f = mb.addMenu("&File")
        for a in (self.a_new, self.a_open):
            f.addAction(a)
        self.recent_menu = f.addMenu("Open &Recent")
        f.addSeparator()
        for a in (self.a_save, self.a_save_as):
            f.addAction(a)
        f.addSeparator()
        f.addAction(self.a_template)
        f.addSeparator()
        f.addAction(self.a_quit)
        e = mb.addMenu("&Edit")
        for a in (
            self.a_undo,
            self.a_redo,
            None,
            self.a_copy,
            self.a_paste,
            self.a_dup,
            self.a_delete,
            self.a_rename,
            None,
            self.a_select_all,
            self.a_frame,
            None,
            self.a_preset,
        ):
            e.addSeparator() if a is None else e.addAction(a)
        self.add_menu = mb.addMenu("&Add")
        ev = mb.addMenu("E&valuate")
        for a in (self.a_eval, self.a_cancel, self.a_auto):
            ev.addAction(a)
        t = mb.addMenu("&Tools")
        t.addAction(self.a_locks)
        t.addAction(self.a_sketch)
        w = mb.addMenu("&Window")
        for d in [self.d_params, *self.viewer_docks]:
            w.addAction(d.toggleViewAction())
        tb = self.addToolBar("main")
        tb.setObjectName("toolbar")
        tb.setMovable(False)
        for a in (
            self.a_new,
            self.a_open,
            self.a_save,
            None,
            self.a_undo,
            self.a_redo,
            None,
            self.a_search,
            self.a_frame,
            None,
            self.a_eval,
            self.a_cancel,
            self.a_auto,
        ):
            tb.addSeparator() if a is None else tb.addAction(a)
        self._rebuild_recent()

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

    # document -------------------------------------------------------------------------
    @property
    def graph(self) -> Graph:
        return self.doc.graph

    def is_dirty(self) -> bool:
        try:
            return self.force_dirty or not self.doc.undo.isClean()
        except RuntimeError:  # the stack emits cleanChanged while it is being destroyed
            return self.force_dirty

    @Slot(bool)
    def _on_clean_changed(self, _clean: bool):
        # A bound slot (not a lambda): Qt drops it when the window dies, while the stack
        # may still emit this during its own destruction.
        self._update_title()

    def _update_title(self):
        name = Path(self.graph.path).name if self.graph.path else "untitled"
        self.setWindowTitle(f"{name}{' *' if self.is_dirty() else ''} — hairgraph")

    def show_message(self, text: str, ms: int = 6000):
        self.statusBar().showMessage(text, ms)

    def ask(self, title: str, text: str, buttons, default):
        """A modal question (tests replace this to answer it)."""
        return QMessageBox.question(self, title, text, buttons, default)

    def recovery_path(self, path=None) -> Path:
        p = path if path is not None else self.graph.path
        if p is None:
            return self.recovery_dir / "untitled.autosave.hgraph"
        p = Path(p).resolve()
        tag = hashlib.sha1(str(p).encode()).hexdigest()[:10]
        return self.recovery_dir / f"{p.stem}-{tag}.autosave.hgraph"

    def autosave(self) -> Path | None:
        """Write the document to its recovery file if it changed since the last one."""
        if not self.is_dirty() or self.graph.revision == self._autosaved_revision:
            return None
        rp = self.recovery_path()
        try:
            rp.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(rp, dumps(self.graph).encode())
        except OSError as e:
            self.show_message(f"autosave failed: {e}")
            return None
        self._autosaved_revision = self.graph.revision
        self.show_message(f"autosaved to {rp}", 3000)
        return rp

    def _drop_recovery(self):
        try:
            self.recovery_path().unlink()
        except OSError:
            pass

    def maybe_recover(self, path=None) -> bool:
        """Offer the recovery file left for ``path`` (a crash); True if it was loaded."""
        rp = self.recovery_path(path)
        if not rp.exists():
            return False
        if path is not None and Path(path).exists() and Path(path).stat().st_mtime > rp.stat().st_mtime:
            return False  # saved after the autosave: the recovery file is stale
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(rp.stat().st_mtime))
        answer = self.ask(
            "Recover unsaved changes?",
            f"hairgraph found changes to {Path(path).name if path else 'an untitled graph'} autosaved at {when} "
            "that were never saved (the editor may have crashed).\n\nRecover them?",
            QMessageBox.Yes | QMessageBox.No,
            QMessageBox.Yes,
        )
        if answer != QMessageBox.Yes:
            rp.unlink(missing_ok=True)
            return False
        try:
            reg = graph_registry_for(Path(path), self.base_registry) if path else self.base_registry
            g = graph_from_document(read_document(rp), str(rp), reg, path=Path(path) if path else None)
        except HairgraphError as e:
            self.show_message(f"cannot recover: {e}")
            return False
        self.doc.set_graph(g)
        self.force_dirty = True
        self._update_title()
        self.show_message(f"recovered unsaved changes from {rp}")
        return True

    def confirm_discard(self) -> bool:
        if not self.is_dirty():
            return True
        answer = self.ask(
            "Save changes?",
            f"{Path(self.graph.path).name if self.graph.path else 'The untitled graph'} has unsaved changes.",
            QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel,
            QMessageBox.Save,
        )
        if answer == QMessageBox.Save:
            return self.file_save()
        if answer == QMessageBox.Discard:
            self._drop_recovery()
            return True
        return False

    def file_new(self):
        if self.confirm_discard():
            self.doc.set_graph(Graph(self.base_registry))
            self.force_dirty = False
            self._update_title()

    def file_open(self):
        if not self.confirm_discard():
            return
        name, _ = QFileDialog.getOpenFileName(self, "Open graph", str(self._last_dir()), FILE_FILTER)
        if name:
            self.open_file(name, confirm=False)

    def open_file(self, path, confirm=True, offer_recovery=True) -> bool:
        if confirm and not self.confirm_discard():
            return False
        if offer_recovery and self.maybe_recover(path):
            self._add_recent(path)
            return True
        try:
            g = load(path, self.base_registry)
        except (HairgraphError, OSError) as e:
            self.show_message(f"cannot open: {e}")
            QMessageBox.warning(self, "Cannot open", str(e)) if not os.environ.get("HAIRGRAPH_EDITOR_QUIET") else None
            return False
        self.doc.set_graph(g)
        self.force_dirty = False
        self._add_recent(path)
        self._update_title()
        self.show_message(f"opened {path}")
        return True

    def file_save(self) -> bool:
        if self.graph.path is None:
            return self.file_save_as()
        return self.save_to(self.graph.path)

    def file_save_as(self) -> bool:
        name, _ = QFileDialog.getSaveFileName(self, "Save graph as", str(self._last_dir()), FILE_FILTER)
        if not name:
            return False
        if not name.endswith(".hgraph"):
            name += ".hgraph"
        return self.save_to(name)

    def save_to(self, path) -> bool:
        old_recovery = self.recovery_path()
        try:
            save(self.graph, path)  # atomic: temporary file, then rename
        except OSError as e:
            self.show_message(f"cannot save: {e}")
            return False
        old_recovery.unlink(missing_ok=True)
        self._drop_recovery()
        self.doc.undo.setClean()
        self.force_dirty = False
        self._add_recent(path)
        self._update_title()
        self.show_message(f"saved {path}")
        return True

    def _last_dir(self) -> Path:
        if self.graph.path:
            return Path(self.graph.path).parent
        recent = self.recent_files()
        return Path(recent[0]).parent if recent else Path.cwd()

    def recent_files(self) -> list[str]:
        v = self.settings.value("recent_files", [])
        if isinstance(v, str):
            v = [v]
        return [str(x) for x in (v or [])]

    def _add_recent(self, path):
        p = str(Path(path).resolve())
        files = [p] + [f for f in self.recent_files() if f != p]
        self.settings.setValue("recent_files", files[:MAX_RECENT])
        self._rebuild_recent()

    def _rebuild_recent(self):
        self.recent_menu.clear()
        files = self.recent_files()
        for f in files:
            a = self.recent_menu.addAction(f)
            a.triggered.connect(lambda _=False, f=f: self.open_file(f))
        self.recent_menu.setEnabled(bool(files))

    def closeEvent(self, e):
        if not self.confirm_discard():
            e.ignore()
            return
        self.worker.stop()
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

    def save_selection_preset(self):
        from hairgraph.presets import add_preset, save_preset, subgraph_preset_from
        from hairgraph.registry import user_preset_dirs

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

    # live evaluation ------------------------------------------------------------------
    def _on_reset(self):
        self.outputs.clear()
        self.states.clear()
        for nid in self.graph.nodes:
            self._set_state(nid, "dirty")
        self._rebuild_add_menu()
        self._update_title()
        self._autosaved_revision = -1
        QTimer.singleShot(0, self.view.frame_all)
        self.refresh_viewers()
        self.schedule_eval()

    def _on_rename(self, old: str, new: str):
        """Everything kept by node id follows; nothing is dirtied or evaluated."""
        for d in (self.outputs, self.states, self.last_seconds):
            if old in d:
                d[new] = d.pop(old)
        self.last_computed = [new if n == old else n for n in self.last_computed]
        self.last_cached = [new if n == old else n for n in self.last_cached]
        # Events and results of a job already submitted still carry the old id.
        for k, v in self._job_ids.items():
            if v == old:
                self._job_ids[k] = new
        if old not in self._job_ids and old not in self._job_ids.values():
            self._job_ids[old] = new
        # The worker keeps nothing by node id (its memory cache is keyed by content).
        if self.panel.node_id == new:
            self.panel.set_status(self._status_text(new))
        ed = getattr(self, "lock_editor", None)
        if ed is not None and getattr(ed, "node_id", None) == old:
            ed.node_id = new
            ed.setWindowTitle(f"Lock editor — {new}")
        self.transition.set_node(self.graph, self.selected_node())
        self.refresh_viewers()

    def _job_id(self, nid: str) -> str:
        """A node id in the current job's events, as it is called now."""
        return self._job_ids.get(nid, nid)

    def _on_graph_change(self, event: str, info: dict):
        if event == "node_renamed":
            self._on_rename(info["old"], info["node"])
        if event == "node_removed":
            self.outputs.pop(info["node"], None)
            self.states.pop(info["node"], None)
        dirty = [n for n in info.get("dirty", ()) if n in self.graph.nodes]
        for nid in dirty:
            self._set_state(nid, "dirty")
        self._update_title()
        if event == "param_changed" and info.get("param") == "c":
            self.transition.set_node(self.graph, self.panel.node_id)
        if dirty or event == "node_removed":
            self.schedule_eval()

    def _toggle_auto(self, on: bool):
        self.auto_eval = on
        if on:
            self.schedule_eval()

    def schedule_eval(self):
        if self.auto_eval:
            self._eval_timer.start()

    def targets(self) -> list[str]:
        """What the viewers can show: every node that is not an export (exports write
        files: they run from the command line). Every one of them, not only the last: a
        pull stops at the first cached node, and an upstream node the viewers show (after
        an undo back to a cached state, say) must not keep a stale value. A node already
        in the memory cache costs a dictionary lookup."""
        g = self.graph
        return sorted(nid for nid, n in g.nodes.items() if not n.type.side_effect)

    def evaluate_now(self):
        self._eval_timer.stop()
        if self.worker.busy():
            self.worker.cancel()  # superseded: the worker runs only the newest job next
        self.gen += 1
        self._job_ids = {}
        self.last_computed, self.last_cached = [], []
        targets = self.targets()
        if not targets:
            return
        self.worker.submit(self.graph.copy(), targets, self.gen)
        self.progress.setRange(0, 0)
        self.progress.show()
        self.status_label.setText("evaluating…")

    def cancel_eval(self):
        if self.worker.busy():
            self.worker.cancel()
            self.show_message("cancelling the evaluation…")

    def wait_for_evaluation(self, timeout_s: float = 300.0) -> str:
        """Block (running the event loop) until the current job ends; its status."""
        if not self._eval_timer.isActive() and not self.worker.busy() and self.worker._jobs.empty():
            return "idle"
        result = {"status": "timeout"}
        loop = QEventLoop()

        def done(status):
            result["status"] = status
            loop.quit()

        self.evaluated.connect(done)
        QTimer.singleShot(int(timeout_s * 1000), loop.quit)
        loop.exec()
        self.evaluated.disconnect(done)
        return result["status"]

    def _set_state(self, nid, state, text="", reason="", progress=None):
        self.states[nid] = (state, text, reason)
        item = self.scene.items_by_id.get(nid)
        if item is not None:
            if state == "dirty" and nid in self.last_seconds:
                text = f"dirty · {_short_seconds(self.last_seconds[nid])}"
            item.set_state(state, text, reason, progress)
        if nid == self.panel.node_id:
            self.panel.set_status(self._status_text(nid))

    def _status_text(self, nid) -> str:
        st = self.states.get(nid)
        if not st:
            return ""
        state, text, reason = st
        s = {"ok": "up to date", "dirty": "dirty (not evaluated yet)", "computing": "computing…"}.get(state, state)
        if text and state != "dirty":
            s += f" · {text}"
        if reason:
            s += f": {reason}"
        return s

    def _on_node_event(self, gen, event, nid, info):
        nid = self._job_id(nid) if gen == self.gen else nid
        if gen != self.gen or nid not in self.graph.nodes:
            return
        if event == "node_started":
            self._set_state(nid, "computing", "computing", progress=0.0)
        elif event == "node_progress":
            f = info.get("fraction", 0.0)
            self._set_state(nid, "computing", f"{f * 100:.0f}%", progress=f)
            self.status_label.setText(f"{nid}: {f * 100:.0f}% {info.get('message', '')}")
        elif event == "node_finished":
            st = info["stats"]
            self.last_seconds[nid] = st.seconds
            self.last_computed.append(nid)
            warn = "; ".join(st.warnings)
            self._set_state(nid, "ok", _short_seconds(st.seconds), reason=warn)
        elif event == "node_cached":
            self.last_cached.append(nid)
            t = self.last_seconds.get(nid)
            self._set_state(nid, "ok", f"cached{f' · {_short_seconds(t)}' if t is not None else ''}")
        elif event == "node_failed":
            reason = info["stats"].error or "failed"
            if reason.startswith("required input"):
                self._set_state(nid, "incomplete", "needs input", reason)
            elif reason.startswith("not computed"):
                self._set_state(nid, "blocked", "upstream failed", reason)
            else:
                self._set_state(nid, "failed", "failed", reason)

    def _on_job_done(self, gen, result, status):
        if gen != self.gen:
            return
        self.progress.hide()
        if result is not None:
            for nid, outs in result.outputs.items():
                nid = self._job_id(nid)
                if nid in self.graph.nodes:
                    self.outputs[nid] = outs
            for nid, st in result.stats.items():
                nid = self._job_id(nid)
                # Memory hits emit no event (the engine keeps that path bare): mark them here.
                if st.cached and self.states.get(nid, ("",))[0] != "ok" and nid in self.graph.nodes:
                    t = self.last_seconds.get(nid)
                    self._set_state(nid, "ok", f"cached{f' · {_short_seconds(t)}' if t is not None else ''}")
            n_err = len([e for e in result.errors.values() if not e.startswith(("required input", "not computed"))])
            self.status_label.setText(
                f"evaluated: {len(self.last_computed)} computed, {len(result.stats) - len(self.last_computed)} cached"
                + (f", {n_err} failed" if n_err else "")
            )
            self.refresh_viewers()
        elif status == "cancelled":
            for nid, (state, *_r) in list(self.states.items()):
                if state == "computing":
                    self._set_state(nid, "dirty", "cancelled")
            self.status_label.setText("evaluation cancelled")
        else:
            self.status_label.setText(f"evaluation error: {status}")
        if not self._eval_timer.isActive():  # else a newer job is about to start: wait for it
            self.evaluated.emit(status)

    # selection & viewers ------------------------------------------------------------
    def selected_node(self) -> str | None:
        ids = self.scene.selected_node_ids()
        return ids[0] if len(ids) == 1 else None

    def _on_selection(self):
        nid = self.selected_node()
        if nid != self.panel.node_id:
            self.panel.show_node(nid, self._status_text(nid) if nid else "")
        self.transition.set_node(self.graph, nid)
        self.refresh_viewers()

    def refresh_viewers(self):
        order = [n for n in self.graph.topological_order() if n in self.outputs]
        sel = self.selected_node()
        for v in (self.frame_viewer, self.view3d, self.match_viewer, self.keyframe_viewer):
            if v is None:
                continue
            try:
                v.set_data(self.outputs, order, sel)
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
            start = str(self._last_dir() / f"sketch_{frame:04d}.svg")
            path, _ = QFileDialog.getSaveFileName(self, "Sketch Template", start, "SVG (*.svg)")
            if not path:
                return None
        QApplication.setOverrideCursor(Qt.WaitCursor)
        try:
            write_sketch_template(self.graph.copy(), frame, path, memory=self.worker.memory, disk=self.worker.disk)
        except HairgraphError as e:
            self.show_message(f"sketch template: {e}")
            return None
        finally:
            QApplication.restoreOverrideCursor()
        self.show_message(f"wrote {path} (frame {frame}): draw over it, then add it to sketch.load's paths")
        return str(path)

    # screenshots --------------------------------------------------------------------
    def screenshot(self, png: str, timeout_s: float = 300.0) -> bool:
        self.evaluate_now()
        self.wait_for_evaluation(timeout_s)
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
    win = MainWindow()
    if shot:
        win.resize(1920, 1200)  # room for the canvas and every viewer in one picture
    if args.file:
        if not Path(args.file).exists():
            import sys

            sys.stderr.write(f"hairgraph: {args.file}: no such file\n")
            return 2
        if not win.open_file(args.file, confirm=False, offer_recovery=not shot):
            import sys

            sys.stderr.write(f"hairgraph: cannot open {args.file}\n")
            return 2
    elif not shot:
        win.maybe_recover(None)
    win.show()
    if shot:
        QApplication.processEvents()
        ok = win.screenshot(shot)
        import sys

        for nid, (state, _text, reason) in sorted(win.states.items()):
            if state == "failed":  # a bug report wants to know what the picture is missing
                sys.stderr.write(f"hairgraph: node {nid!r} failed: {reason}\n")
        win.force_dirty = False
        win.doc.undo.setClean()
        win.close()
        return 0 if ok else 1
    rc = app.exec()
    return int(rc)
