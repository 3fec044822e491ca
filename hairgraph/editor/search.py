"""The add-node search: a popup with a filter box over node types and presets.

Every registered node type (subgraph presets included, they are node types too) and
every parameter preset is one entry; typing filters by every word against the type
id, its category, its doc line and the preset name, so "wind" finds impulse.design by
its doc. Enter (or a double click) adds the highlighted entry where the popup opened.
"""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QFrame, QLineEdit, QListWidget, QListWidgetItem, QVBoxLayout


def entries(registry) -> list[dict]:
    out = []
    for nt in registry.types():
        out.append({"type": nt.type_id, "params": {}, "label": nt.type_id, "category": nt.category, "doc": nt.doc})
    for type_id, presets in sorted(registry.param_presets.items()):
        if type_id not in registry:
            continue
        nt = registry.get(type_id)
        for name, values in sorted(presets.items()):
            out.append(
                {
                    "type": type_id,
                    "params": dict(values),
                    "label": f"{type_id} · {name}",
                    "category": "Parameter presets",
                    "doc": f"{nt.doc} (preset {name})",
                }
            )
    return out


def matches(entry: dict, query: str) -> bool:
    hay = " ".join((entry["label"], entry["category"], entry["doc"])).lower()
    return all(w in hay for w in query.lower().split())


class NodeSearch(QFrame):
    chosen = Signal(dict)

    def __init__(self, registry, parent=None):
        super().__init__(parent, Qt.Popup)
        self.setFrameShape(QFrame.StyledPanel)
        self.setStyleSheet("NodeSearch { border: 1px solid #5a86c0; background: #26282b; }")
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        self.edit = QLineEdit()
        self.edit.setPlaceholderText("search nodes: name, category, doc…")
        self.list = QListWidget()
        lay.addWidget(self.edit)
        lay.addWidget(self.list)
        self.resize(420, 340)
        self.entries = entries(registry)
        self.edit.textChanged.connect(self.refilter)
        self.edit.returnPressed.connect(self.accept)
        self.list.itemActivated.connect(lambda _i: self.accept())
        self.edit.installEventFilter(self)
        self.refilter("")

    def refilter(self, text: str):
        self.list.clear()
        for e in self.entries:
            if matches(e, text):
                it = QListWidgetItem(f"{e['label']}    —  {e['category']}")
                it.setToolTip(e["doc"])
                it.setData(Qt.UserRole, e)
                self.list.addItem(it)
        if self.list.count():
            self.list.setCurrentRow(0)

    def eventFilter(self, obj, ev):
        from PySide6.QtCore import QEvent

        if obj is self.edit and ev.type() == QEvent.KeyPress and ev.key() in (Qt.Key_Down, Qt.Key_Up):
            r = self.list.currentRow() + (1 if ev.key() == Qt.Key_Down else -1)
            self.list.setCurrentRow(max(0, min(self.list.count() - 1, r)))
            return True
        return False

    def accept(self):
        it = self.list.currentItem()
        if it is not None:
            self.chosen.emit(it.data(Qt.UserRole))
        self.close()
