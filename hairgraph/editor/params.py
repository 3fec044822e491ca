"""The parameter panel: widgets built from a node type's parameter declarations.

Each ``Param`` kind gets its widget (spin box plus slider for bounded numbers, with the
unit as suffix and a log slider where the declaration says ``scale="log"``; check box;
combo for choices; file picker for paths; colour picker; one spin box per vector
component; JSON text for lists). The doc line, range and default are the tooltip. Edits
go through ``Document.set_param`` (validated, undoable, merged while dragging) so values
never live in widgets: the panel re-reads the Graph on every change event, which is
also how undo shows up here. With no node selected the panel has nothing to say: it
tells the window (``showing_node``), which folds its dock away until a node is selected.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QCheckBox,
    QColorDialog,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPlainTextEdit,
    QPushButton,
    QScrollArea,
    QSizePolicy,
    QSlider,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from hairgraph.errors import HairgraphError
from hairgraph.schema import MISSING, Param

SLIDER_STEPS = 1000
INT_LIMIT = 2**31 - 1


def _decimals(p: Param) -> int:
    """Enough decimals for three significant digits of the default (or the step)."""
    ref = p.step or (abs(p.default) if isinstance(p.default, (int, float)) and p.default else 1.0)
    return max(2, min(8, 2 + int(math.ceil(-math.log10(ref))))) if ref < 1 else 3


class ParamWidget(QWidget):
    """One parameter's editor; ``edited(value)`` when the user changes it."""

    edited = Signal(object)

    def __init__(self, p: Param, parent=None):
        super().__init__(parent)
        self.p = p
        self.kind = p.resolved_kind()
        self._updating = False
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(4)
        self.lay = lay
        getattr(self, f"_build_{self.kind}", self._build_json)()

    # builders ---------------------------------------------------------------------
    def _spin(self, integer: bool):
        p = self.p
        if integer:
            w = QSpinBox()
            w.setRange(
                int(max(p.min if p.min is not None else -INT_LIMIT, -INT_LIMIT)),
                int(min(p.max if p.max is not None else INT_LIMIT, INT_LIMIT)),
            )
            if p.step:
                w.setSingleStep(int(p.step))
        else:
            w = QDoubleSpinBox()
            w.setDecimals(_decimals(p))
            w.setRange(p.min if p.min is not None else -1e12, p.max if p.max is not None else 1e12)
            w.setSingleStep(p.step or self._float_step())
        w.setKeyboardTracking(False)  # apply when a typed number is complete, not per key
        if p.unit:
            w.setSuffix(f" {p.unit}")
        w.setMinimumWidth(110)
        return w

    def _float_step(self) -> float:
        p = self.p
        if p.min is not None and p.max is not None and p.scale != "log":
            return (p.max - p.min) / 100.0
        d = p.default if isinstance(p.default, (int, float)) and p.default else 1.0
        return 10 ** math.floor(math.log10(abs(d))) / 10.0

    def _has_slider(self) -> bool:
        p = self.p
        if p.min is None or p.max is None or p.max <= p.min:
            return False
        return not (p.scale == "log" and p.min <= 0)

    def _to_slider(self, v: float) -> int:
        p = self.p
        if p.scale == "log":
            t = (math.log(max(v, p.min)) - math.log(p.min)) / (math.log(p.max) - math.log(p.min))
        else:
            t = (v - p.min) / (p.max - p.min)
        return int(round(max(0.0, min(1.0, t)) * SLIDER_STEPS))

    def _from_slider(self, i: int) -> float:
        p = self.p
        t = i / SLIDER_STEPS
        if p.scale == "log":
            return math.exp(math.log(p.min) + t * (math.log(p.max) - math.log(p.min)))
        return p.min + t * (p.max - p.min)

    def _build_number(self, integer: bool):
        self.spin = self._spin(integer)
        self.slider = None
        if self._has_slider() and (not integer or self.p.max - self.p.min <= 100_000):
            self.slider = QSlider(Qt.Horizontal)
            self.slider.setRange(0, SLIDER_STEPS)
            self.slider.valueChanged.connect(self._slider_moved)
            self.lay.addWidget(self.slider, 3)
        self.lay.addWidget(self.spin, 2)
        self.spin.valueChanged.connect(self._spin_changed)

    def _build_float(self):
        self._build_number(False)

    def _build_int(self):
        self._build_number(True)

    def _slider_moved(self, i):
        if self._updating:
            return
        v = self._from_slider(i)
        v = int(round(v)) if self.kind == "int" else float(f"{v:.6g}")
        self.edited.emit(v)

    def _spin_changed(self, v):
        if not self._updating:
            self.edited.emit(int(v) if self.kind == "int" else float(v))

    def _build_bool(self):
        self.check = QCheckBox()
        self.check.toggled.connect(lambda b: None if self._updating else self.edited.emit(bool(b)))
        self.lay.addWidget(self.check)
        self.lay.addStretch(1)

    def _build_choice(self):
        self.combo = QComboBox()
        for c in self.p.choices:
            self.combo.addItem(str(c), c)
        self.combo.currentIndexChanged.connect(
            lambda i: None if self._updating or i < 0 else self.edited.emit(self.combo.itemData(i))
        )
        self.lay.addWidget(self.combo, 1)

    def _build_str(self):
        self.line = QLineEdit()
        self.line.editingFinished.connect(lambda: None if self._updating else self.edited.emit(self.line.text()))
        self.lay.addWidget(self.line, 1)

    _build_outpath = _build_str

    def _build_path(self):
        self._build_str()
        b = QPushButton("…")
        b.setFixedWidth(28)
        b.setToolTip("choose a file")
        b.clicked.connect(self._pick_file)
        self.lay.addWidget(b)

    def _pick_file(self):
        base = self.property("base_dir") or ""
        name, _ = QFileDialog.getOpenFileName(self, f"Choose {self.p.name}", str(base))
        if name:
            try:
                rel = Path(name).resolve().relative_to(Path(base).resolve()) if base else Path(name)
                name = rel.as_posix()
            except ValueError:
                pass  # outside the graph's folder: keep it absolute
            self.line.setText(name)
            self.edited.emit(name)

    def _build_vec(self):
        size = self.p.size or (len(self.p.default) if isinstance(self.p.default, (list, tuple)) else 3)
        self.comps = []
        for _ in range(size):
            s = self._spin(False)
            s.setMinimumWidth(60)
            s.setSuffix("")
            s.valueChanged.connect(self._vec_changed)
            self.comps.append(s)
            self.lay.addWidget(s, 1)
        if self.p.unit:
            self.lay.addWidget(QLabel(self.p.unit))

    def _vec_changed(self, _):
        if not self._updating:
            self.edited.emit([float(s.value()) for s in self.comps])

    def _build_color(self):
        self.swatch = QPushButton()
        self.swatch.setFixedHeight(22)
        self.swatch.clicked.connect(self._pick_colour)
        self.lay.addWidget(self.swatch, 1)
        self._colour = [1.0, 1.0, 1.0]

    def _pick_colour(self):
        c = [max(0.0, min(1.0, float(v))) for v in self._colour]
        q = QColorDialog.getColor(QColor.fromRgbF(*c[:3]), self, f"Choose {self.p.name}")
        if q.isValid():
            v = [q.redF(), q.greenF(), q.blueF()] + ([1.0] if len(self._colour) == 4 else [])
            self.edited.emit([round(x, 4) for x in v])

    def _build_json(self):
        self.text = QPlainTextEdit()
        self.text.setFixedHeight(64)
        # fixed in height, not just sized: an editor expanding vertically makes its row
        # take the panel's spare height, its box adrift in a gap
        self.text.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Fixed)
        self.text.setTabChangesFocus(True)
        self.lay.addWidget(self.text, 1)
        apply_b = QPushButton("Apply")
        apply_b.clicked.connect(self._apply_json)
        self.lay.addWidget(apply_b, 0, Qt.AlignTop)

    _build_list = _build_json

    def _apply_json(self):
        try:
            value = json.loads(self.text.toPlainText())
        except ValueError as e:
            self.set_invalid(f"not valid JSON: {e}")
            return
        self.edited.emit(value)

    # showing a value ----------------------------------------------------------------
    def set_invalid(self, reason: str | None):
        for w in self.findChildren(QWidget):
            if isinstance(w, (QLineEdit, QPlainTextEdit, QSpinBox, QDoubleSpinBox)):
                w.setProperty("invalid", bool(reason))
                w.style().unpolish(w)
                w.style().polish(w)
        self.setToolTip(reason or self.property("doc_tip") or "")

    def set_value(self, v):
        self._updating = True
        try:
            k = self.kind
            if k in ("float", "int"):
                self.spin.setValue(v)
                if self.slider is not None:
                    self.slider.setValue(self._to_slider(float(v)))
            elif k == "bool":
                self.check.setChecked(bool(v))
            elif k == "choice":
                i = self.combo.findData(v)
                self.combo.setCurrentIndex(i)
            elif k in ("str", "path", "outpath"):
                if self.line.text() != v:
                    self.line.setText(str(v))
            elif k == "vec":
                for s, x in zip(self.comps, v):
                    s.setValue(float(x))
            elif k == "color":
                self._colour = list(v)
                c = QColor.fromRgbF(*[max(0.0, min(1.0, float(x))) for x in list(v)[:3]])
                self.swatch.setStyleSheet(f"background: {c.name()}; border: 1px solid #111;")
                self.swatch.setText(" ".join(f"{x:.2f}" for x in v))
            else:
                text = json.dumps(v)
                if len(text) > 70:
                    text = json.dumps(v, indent=1)
                self.text.setPlainText(text)
            self.set_invalid(None)
        finally:
            self._updating = False


def _tooltip(p: Param) -> str:
    parts = [f"<b>{p.name}</b> ({p.resolved_kind()})"]
    if p.doc:
        parts.append(p.doc)
    rng = []
    if p.min is not None:
        rng.append(f"min {p.min:g}")
    if p.max is not None:
        rng.append(f"max {p.max:g}")
    if rng:
        parts.append(", ".join(rng) + (f" {p.unit}" if p.unit else ""))
    if p.default is not MISSING:
        parts.append(f"default: {json.dumps(p.default)[:80]}")
    return "<br>".join(parts)


class ParamPanel(QWidget):
    """Shows the parameters of one node (the current selection). ``showing_node(bool)``
    says whether a node is shown: the window folds the panel's dock away while none is."""

    message = Signal(str)
    showing_node = Signal(bool)

    def __init__(self, doc, parent=None):
        super().__init__(parent)
        self.doc = doc
        self.node_id: str | None = None
        self.widgets: dict[str, ParamWidget] = {}
        outer = QVBoxLayout(self)
        outer.setContentsMargins(6, 6, 6, 6)
        self.header = QLabel("No node selected")
        self.header.setObjectName("paramHeader")
        self.subheader = QLabel("Select a node to edit its parameters.")
        self.subheader.setObjectName("dim")
        self.subheader.setWordWrap(True)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.status.setTextInteractionFlags(Qt.TextSelectableByMouse)
        outer.addWidget(self.header)
        outer.addWidget(self.subheader)
        outer.addWidget(self.status)
        self.scroll = QScrollArea()
        self.scroll.setWidgetResizable(True)
        self.scroll.setFrameShape(QScrollArea.NoFrame)
        outer.addWidget(self.scroll, 1)
        self.body = QWidget()
        self.scroll.setWidget(self.body)
        doc.changed.connect(self._on_change)
        doc.reset.connect(lambda: self.show_node(None))

    def show_node(self, node_id: str | None, state_text: str = ""):
        self.node_id = node_id if node_id in self.doc.graph.nodes else None
        self.widgets = {}
        self.body = QWidget()
        form = QFormLayout(self.body)
        form.setLabelAlignment(Qt.AlignRight | Qt.AlignVCenter)
        form.setFieldGrowthPolicy(QFormLayout.AllNonFixedFieldsGrow)
        form.setContentsMargins(0, 6, 0, 0)
        if self.node_id is None:
            self.header.setText("No node selected")
            self.subheader.setText("Select a node to edit its parameters.")
            self.status.setText("")
        else:
            n = self.doc.graph.nodes[self.node_id]
            self.header.setText(self.node_id)
            self.subheader.setText(f"{n.type_id} v{n.type.version} — {n.type.doc}")
            self.set_status(state_text)
            presets = self.doc.graph.registry.param_presets.get(n.type_id, {})
            if presets:
                combo = QComboBox()
                combo.addItem("apply a preset…", None)
                for name in sorted(presets):
                    combo.addItem(name, name)
                combo.activated.connect(lambda i, c=combo: self._apply_preset(c.itemData(i)))
                form.addRow("preset", combo)
            base = str(Path(self.doc.graph.path).parent) if self.doc.graph.path else ""
            for name, p in n.type.params.items():
                w = ParamWidget(p)
                tip = _tooltip(p)
                w.setProperty("doc_tip", tip)
                w.setProperty("base_dir", base)
                w.setToolTip(tip)
                w.set_value(n.params.get(name, p.default))
                w.edited.connect(lambda v, name=name: self._edited(name, v))
                label = QLabel(name)
                label.setToolTip(tip)
                label.setContextMenuPolicy(Qt.CustomContextMenu)
                label.customContextMenuRequested.connect(lambda _pos, name=name: self.reset_param(name))
                form.addRow(label, w)
                self.widgets[name] = w
            if not n.type.params:
                form.addRow(QLabel("This node has no parameters."))
        self.scroll.setWidget(self.body)
        self.showing_node.emit(self.node_id is not None)

    def set_status(self, text: str):
        self.status.setText(text)
        self.status.setObjectName("error" if text.startswith("failed") else "dim")
        self.status.style().unpolish(self.status)
        self.status.style().polish(self.status)

    def reset_param(self, name: str):
        """Right-click a label: back to the declared default."""
        n = self.doc.graph.nodes.get(self.node_id)
        if n is not None and n.type.params[name].default is not MISSING:
            self._edited(name, n.type.params[name].default)

    def _apply_preset(self, name):
        if name is None or self.node_id is None:
            return
        values = self.doc.graph.registry.param_presets[self.doc.graph.nodes[self.node_id].type_id][name]
        self.doc.undo.beginMacro(f"preset {name} on {self.node_id}")
        for k, v in values.items():
            self.doc.set_param(self.node_id, k, v)
        self.doc.undo.endMacro()

    def _edited(self, name: str, value):
        if self.node_id is None:
            return
        try:
            self.doc.set_param(self.node_id, name, value)
        except HairgraphError as e:
            reason = getattr(e, "reason", str(e))
            self.widgets[name].set_invalid(reason)
            self.message.emit(f"{self.node_id}.{name}: {reason}")
            return
        self.widgets[name].set_invalid(None)

    def _on_change(self, event: str, info: dict):
        if event == "node_renamed" and info.get("old") == self.node_id and self.node_id is not None:
            self.node_id = info["node"]  # same node, same widgets: only the id moves
            self.header.setText(self.node_id)
            return
        if info.get("node") != self.node_id:
            return
        if event == "node_removed":
            self.show_node(None)
        elif event == "param_changed":
            w = self.widgets.get(info["param"])
            if w is not None:
                w.set_value(info["value"])
