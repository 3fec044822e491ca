"""The editor's document and its files: new, open, save, save as, autosave and recovery.

``DocumentController`` owns the ``Document`` (the Graph and its undo stack) and its
life on disk: opening and saving (atomic), the dirty state and the window title that
shows it, the recent-files list (in the editor's QSettings), an autosave to a
recovery file every minute while there are unsaved changes, the offer to recover
such a file when one is left from a crash, and the save/discard/cancel prompt before
unsaved changes are dropped. Prompts go through the window's ``ask`` (tests answer
them there); messages, the title and the recent files leave as signals, for the
window to show.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

from PySide6.QtCore import QObject, QStandardPaths, QTimer, Signal, Slot
from PySide6.QtWidgets import QFileDialog, QMessageBox

from hairgraph.cache import atomic_write_bytes
from hairgraph.errors import HairgraphError
from hairgraph.fileformat import dumps, graph_from_document, graph_registry_for, load, read_document, save
from hairgraph.graph import Graph

from .undo import Document

AUTOSAVE_MS = 60_000
MAX_RECENT = 10
FILE_FILTER = "hairgraph graphs (*.hgraph);;All files (*)"


def default_recovery_dir() -> Path:
    base = QStandardPaths.writableLocation(QStandardPaths.AppLocalDataLocation) or str(Path.home() / ".hairgraph")
    return Path(base) / "recovery"


class DocumentController(QObject):
    title_changed = Signal(str)  # the window title: file name, " *" while unsaved
    message = Signal(str, int)  # text, milliseconds, for the status bar
    recent_files_changed = Signal(list)  # the recent files, newest first

    def __init__(self, window, registry, settings, recovery_dir: Path | None = None):
        super().__init__(window)
        self.window = window  # parents the dialogs and answers ``ask``
        self.base_registry = registry
        self.settings = settings
        self.recovery_dir = Path(recovery_dir) if recovery_dir else default_recovery_dir()
        self.doc = Document(Graph(registry), self)
        self.force_dirty = False  # a recovered document is unsaved although its stack is clean
        self.open_error: str | None = None  # why the last open_file failed
        self._autosaved_revision = -1
        self._autosave_timer = QTimer(self, interval=AUTOSAVE_MS)
        self._autosave_timer.timeout.connect(self.autosave)
        self._autosave_timer.start()
        self.doc.changed.connect(self._on_graph_change)
        self.doc.reset.connect(self._on_reset)
        self.doc.undo.cleanChanged.connect(self._on_clean_changed)

    @property
    def graph(self) -> Graph:
        return self.doc.graph

    # dirty state and title ------------------------------------------------------------
    def is_dirty(self) -> bool:
        try:
            return self.force_dirty or not self.doc.undo.isClean()
        except RuntimeError:  # the stack emits cleanChanged while it is being destroyed
            return self.force_dirty

    def mark_clean(self) -> None:
        """Count the document as saved: closing asks nothing (a screenshot run, say)."""
        self.force_dirty = False
        self.doc.undo.setClean()

    def title(self) -> str:
        name = Path(self.graph.path).name if self.graph.path else "untitled"
        return f"{name}{' *' if self.is_dirty() else ''} — hairgraph"

    def _update_title(self):
        self.title_changed.emit(self.title())

    def _on_graph_change(self, _event: str, _info: dict):
        self._update_title()  # an edit may be the first unsaved one, or undo back to the saved state

    @Slot(bool)
    def _on_clean_changed(self, _clean: bool):
        # A bound slot (not a lambda): Qt drops it when the controller dies, while the
        # stack may still emit this during its own destruction.
        self._update_title()

    def _on_reset(self):
        self._autosaved_revision = -1
        self._update_title()

    def _show(self, text: str, ms: int = 6000):
        self.message.emit(text, ms)

    # autosave and recovery ------------------------------------------------------------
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
            self._show(f"autosave failed: {e}")
            return None
        self._autosaved_revision = self.graph.revision
        self._show(f"autosaved to {rp}", 3000)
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
        answer = self.window.ask(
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
            self._show(f"cannot recover: {e}")
            return False
        self.doc.set_graph(g)
        self.force_dirty = True
        self._update_title()
        self._show(f"recovered unsaved changes from {rp}")
        return True

    def confirm_discard(self) -> bool:
        """True when the unsaved changes, if any, may go: saved, or discarded on purpose."""
        if not self.is_dirty():
            return True
        answer = self.window.ask(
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

    # files ------------------------------------------------------------------------------
    def file_new(self):
        if self.confirm_discard():
            self.doc.set_graph(Graph(self.base_registry))
            self.force_dirty = False
            self._update_title()

    def file_open(self):
        if not self.confirm_discard():
            return
        name, _ = QFileDialog.getOpenFileName(self.window, "Open graph", str(self.last_dir()), FILE_FILTER)
        if name:
            self.open_file(name, confirm=False)

    def open_file(self, path, confirm=True, offer_recovery=True) -> bool:
        if confirm and not self.confirm_discard():
            return False
        if offer_recovery and self.maybe_recover(path):
            self._add_recent(path)
            return True
        self.open_error = None
        try:
            g = load(path, self.base_registry)
        except (HairgraphError, OSError) as e:
            self.open_error = str(e)  # for the command line's one line
            self._show(f"cannot open: {e}")
            if not os.environ.get("HAIRGRAPH_EDITOR_QUIET"):
                QMessageBox.warning(self.window, "Cannot open", str(e))
            return False
        self.doc.set_graph(g)
        self.force_dirty = False
        self._add_recent(path)
        self._update_title()
        self._show(f"opened {path}")
        return True

    def file_save(self) -> bool:
        if self.graph.path is None:
            return self.file_save_as()
        return self.save_to(self.graph.path)

    def file_save_as(self) -> bool:
        name, _ = QFileDialog.getSaveFileName(self.window, "Save graph as", str(self.last_dir()), FILE_FILTER)
        if not name:
            return False
        if not name.endswith(".hgraph"):
            name += ".hgraph"
        return self.save_to(name)

    def save_to(self, path) -> bool:
        old_recovery = self.recovery_path()  # an untitled document's, when this names it
        try:
            save(self.graph, path)  # atomic: temporary file, then rename
        except OSError as e:
            self._show(f"cannot save: {e}")
            return False
        old_recovery.unlink(missing_ok=True)
        self._drop_recovery()
        self.doc.undo.setClean()
        self.force_dirty = False
        self._add_recent(path)
        self._update_title()
        self._show(f"saved {path}")
        return True

    def last_dir(self) -> Path:
        """Where a file dialog starts: the document's folder, else the newest recent file's."""
        if self.graph.path:
            return Path(self.graph.path).parent
        recent = self.recent_files()
        return Path(recent[0]).parent if recent else Path.cwd()

    # recent files -----------------------------------------------------------------------
    def recent_files(self) -> list[str]:
        v = self.settings.value("recent_files", [])
        if isinstance(v, str):  # QSettings gives a one-item list back as a string
            v = [v]
        return [str(x) for x in (v or [])]

    def _add_recent(self, path):
        p = str(Path(path).resolve())
        files = [p] + [f for f in self.recent_files() if f != p]
        self.settings.setValue("recent_files", files[:MAX_RECENT])
        self.recent_files_changed.emit(self.recent_files())
