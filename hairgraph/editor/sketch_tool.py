"""The sketch tool: trace a key frame's rough drawing lock by lock and save ``*.sketch.json``.

The animator loads the drawing as the backdrop of the key frame's image plane, picks a
lock, and clicks points along it from root to tip (a click near a point of that lock
drags it, a right click deletes it); the head and the rest strands are drawn through
the key camera underneath, so the camera is set by orbiting (middle button or Alt+drag,
wheel to zoom) until the model sits where the drawing does. The file follows docs/CONTRACTS.md:
pixel coordinates from the top left, one polyline per lock, root first, plus the camera.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QImage, QPen
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from hairgraph.cache import atomic_write_bytes

from . import render2d, theme
from .viewers import SceneView, find_head, find_motion

PICK_PX = 8.0


class SketchTool(QMainWindow):
    def __init__(self, window=None, width: int = 960, height: int = 540):
        super().__init__(window)
        self.setWindowTitle("Sketch tool — hairgraph")
        self.window_ = window
        self.path: Path | None = None
        self.image_path: str | None = None
        self.strands: dict[str, list[list[float]]] = {}
        self._drag = None  # (lock, index) of the point being dragged
        central = QWidget()
        self.setCentralWidget(central)
        lay = QHBoxLayout(central)
        self.view = SceneView()
        self.view.left_orbits = False
        self.view.image_size = (width, height)
        self.view.azimuth, self.view.elevation, self.view.distance = 0.0, 5.0, 0.7
        self.view.overlay = self._paint_overlay
        self.view.clicked.connect(self._press)
        self.view.dragged.connect(self._move)
        self.view.released.connect(self._release)
        self.view.camera_changed.connect(self._sync_camera_fields)
        lay.addWidget(self.view, 1)

        side = QVBoxLayout()
        lay.addLayout(side)
        form = QFormLayout()
        self.lock = QComboBox()
        self.lock.setEditable(True)  # a lock the model does not have yet can be typed in
        self.lock.setMinimumWidth(160)
        form.addRow("lock", self.lock)
        self.frame = QSpinBox()
        self.frame.setRange(0, 100_000)
        form.addRow("key frame", self.frame)
        self.w = QSpinBox()
        self.w.setRange(16, 16384)
        self.w.setValue(width)
        self.h = QSpinBox()
        self.h.setRange(16, 16384)
        self.h.setValue(height)
        self.w.valueChanged.connect(self._resize_image)
        self.h.valueChanged.connect(self._resize_image)
        form.addRow("width", self.w)
        form.addRow("height", self.h)
        self.fov = QDoubleSpinBox()
        self.fov.setRange(1.0, 170.0)
        self.fov.setValue(30.0)
        self.fov.setSuffix(" °")
        self.fov.valueChanged.connect(self._camera_from_fields)
        form.addRow("fov", self.fov)
        self.az = QDoubleSpinBox()
        self.az.setRange(-720, 720)
        self.el = QDoubleSpinBox()
        self.el.setRange(-85, 85)
        self.dist = QDoubleSpinBox()
        self.dist.setRange(0.1, 10.0)
        self.dist.setDecimals(3)
        self.dist.setSingleStep(0.05)
        for wdg, name in ((self.az, "azimuth"), (self.el, "elevation"), (self.dist, "distance")):
            wdg.valueChanged.connect(self._camera_from_fields)
            form.addRow(name, wdg)
        side.addLayout(form)
        for text, slot in (
            ("Load image…", self.load_image_dialog),
            ("Open sketch…", self.open_dialog),
            ("Save sketch", self.save),
            ("Save sketch as…", self.save_as_dialog),
            ("Clear this lock", self.clear_lock),
        ):
            b = QPushButton(text)
            b.clicked.connect(slot)
            side.addWidget(b)
        hint = QLabel(
            "click: add a point (root first)\ndrag a point: move it\nright click: delete it\nmiddle / Alt+drag: orbit, wheel: zoom"
        )
        hint.setObjectName("dim")
        side.addWidget(hint)
        side.addStretch(1)
        self.status = QLabel("")
        self.status.setObjectName("dim")
        self.status.setWordWrap(True)
        side.addWidget(self.status)
        self._sync_camera_fields()
        self.refresh_model()
        self.resize(1250, 680)

    # model under the sketch ------------------------------------------------------------
    def refresh_model(self):
        if self.window_ is None:
            return
        w = self.window_
        order = [n for n in w.graph.topological_order() if n in w.outputs]
        head = find_head(w.outputs, order, None)
        m = find_motion(w.outputs, order, None)
        if m is not None and m.kind != "HairModel":
            m = None if not hasattr(m, "lock_ids") else m
        locks = m.locks(0) if m is not None else []
        self.view.set_content(head, locks)
        if m is not None:
            cur = self.lock.currentText()
            self.lock.clear()
            self.lock.addItems(list(m.lock_ids))
            if cur:
                self.lock.setCurrentText(cur)

    # camera -----------------------------------------------------------------------------
    def _sync_camera_fields(self):
        for wdg, v in ((self.az, self.view.azimuth), (self.el, self.view.elevation), (self.dist, self.view.distance)):
            wdg.blockSignals(True)
            wdg.setValue(v)
            wdg.blockSignals(False)

    def _camera_from_fields(self, *_):
        self.view.azimuth, self.view.elevation = self.az.value(), self.el.value()
        self.view.distance, self.view.fov = self.dist.value(), self.fov.value()
        self.view.update()

    def _resize_image(self, *_):
        self.view.image_size = (self.w.value(), self.h.value())
        self.view.update()

    def camera_doc(self) -> dict:
        c = self.view.camera()
        return {
            "position": [round(float(x), 6) for x in c.position],
            "target": [round(float(x), 6) for x in c.target],
            "up": [round(float(x), 6) for x in c.up],
            "fov_deg": float(c.fov_deg),
        }

    # points -----------------------------------------------------------------------------
    def current_lock(self) -> str:
        return self.lock.currentText().strip() or "lock"

    def _nearest(self, u, v, lock=None):
        best, bd = None, PICK_PX * max(1.0, self.view.image_extent()[0] / max(self.view.frame_rect().width(), 1))
        for lid, pts in self.strands.items():
            if lock is not None and lid != lock:
                continue
            for i, (a, b) in enumerate(pts):
                d = math.hypot(a - u, b - v)
                if d < bd:
                    best, bd = (lid, i), d
        return best

    def _press(self, u, v, e):
        if e.modifiers() & Qt.AltModifier or e.button() == Qt.MiddleButton:
            return
        iw, ih = self.view.image_extent()
        if not (0 <= u <= iw and 0 <= v <= ih):
            return
        lock = self.current_lock()
        hit = self._nearest(u, v, lock)
        if e.button() == Qt.RightButton:
            hit = hit or self._nearest(u, v)
            if hit:
                self.delete_point(*hit)
            return
        if hit:
            self._drag = hit
        else:
            self.add_point(u, v)

    def _move(self, u, v, e):
        if self._drag is not None:
            lid, i = self._drag
            iw, ih = self.view.image_extent()
            self.strands[lid][i] = [round(min(max(u, 0.0), iw), 2), round(min(max(v, 0.0), ih), 2)]
            self.view.update()

    def _release(self, u, v, e):
        self._drag = None

    def add_point(self, u, v, lock=None):
        lock = lock or self.current_lock()
        self.strands.setdefault(lock, []).append([round(float(u), 2), round(float(v), 2)])
        self.status.setText(f"{lock}: {len(self.strands[lock])} points")
        self.view.update()

    def delete_point(self, lock, i):
        del self.strands[lock][i]
        if not self.strands[lock]:
            del self.strands[lock]
        self.view.update()

    def clear_lock(self):
        self.strands.pop(self.current_lock(), None)
        self.view.update()

    def _paint_overlay(self, p):
        cur = self.current_lock()
        for k, (lid, pts) in enumerate(sorted(self.strands.items())):
            col = QColor(255, 200, 60) if lid == cur else theme.group_colour("", k).lighter(120)
            p.setPen(QPen(col, 2.0))
            for a, b in zip(pts, pts[1:]):
                p.drawLine(QPointF(*a), QPointF(*b))
            p.setBrush(col)
            for j, (a, b) in enumerate(pts):
                r = 5.0 if j == 0 else 3.5  # the root is drawn larger: polylines run root to tip
                p.drawEllipse(QPointF(a, b), r, r)
            if pts:
                p.drawText(QPointF(pts[0][0] + 7, pts[0][1] - 6), lid)

    # files ------------------------------------------------------------------------------
    def load_image(self, path: str):
        img = QImage(path)
        if img.isNull():
            self.status.setText(f"cannot read the image {path}")
            return False
        self.view.backdrop = img
        self.image_path = str(path)
        self.w.setValue(img.width())
        self.h.setValue(img.height())
        self.view.update()
        return True

    def load_image_dialog(self):
        name, _ = QFileDialog.getOpenFileName(
            self, "Sketch image", "", "Images (*.png *.jpg *.jpeg *.bmp);;All files (*)"
        )
        if name:
            self.load_image(name)

    def document(self) -> dict:
        doc = {"format": "hgsketch", "version": 1}
        if self.image_path:
            img = Path(self.image_path)
            if self.path is not None:
                try:
                    img = Path(os.path.relpath(img.resolve(), self.path.resolve().parent))
                except ValueError:
                    pass
            doc["image"] = img.as_posix()
        doc.update(
            {
                "width": self.w.value(),
                "height": self.h.value(),
                "frame": self.frame.value(),
                "camera": self.camera_doc(),
                "strands": {
                    k: [list(map(float, p)) for p in v] for k, v in sorted(self.strands.items()) if len(v) >= 2
                },
            }
        )
        return doc

    def save_to(self, path) -> Path:
        self.path = Path(path)
        atomic_write_bytes(self.path, (json.dumps(self.document(), indent=1) + "\n").encode())
        short = [k for k, v in self.strands.items() if len(v) < 2]
        self.status.setText(
            f"saved {self.path}" + (f" (skipped {', '.join(short)}: fewer than 2 points)" if short else "")
        )
        # A saved sketch is an input file of the graph (sketch.load fingerprints its
        # content): evaluate again, so the key frame it draws is fitted and shown.
        live = getattr(self.window_, "live", None)
        if live is not None:
            live.schedule_eval()
        return self.path

    def save(self):
        if self.path is None:
            return self.save_as_dialog()
        return self.save_to(self.path)

    def save_as_dialog(self):
        name, _ = QFileDialog.getSaveFileName(self, "Save sketch", "", "Sketches (*.sketch.json)")
        if name:
            if not name.endswith(".sketch.json"):
                name += ".sketch.json"
            return self.save_to(name)
        return None

    def open_dialog(self):
        name, _ = QFileDialog.getOpenFileName(self, "Open sketch", "", "Sketches (*.sketch.json);;All files (*)")
        if name:
            self.open(name)

    def open(self, path) -> bool:
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
            if doc.get("format") != "hgsketch":
                raise ValueError('not a sketch (expected "format": "hgsketch")')
            strands = {str(k): [[float(a), float(b)] for a, b in v] for k, v in doc.get("strands", {}).items()}
            cam = doc.get("camera") or {}
        except (OSError, ValueError, TypeError, AttributeError) as e:
            self.status.setText(f"cannot open {path}: {e}")
            return False
        self.path = Path(path)
        self.strands = strands
        self.w.setValue(int(doc.get("width", self.w.value())))
        self.h.setValue(int(doc.get("height", self.h.value())))
        self.frame.setValue(int(doc.get("frame", 0)))
        if cam:
            pos, tgt = np.asarray(cam["position"], float), np.asarray(cam["target"], float)
            d = pos - tgt
            r = float(np.linalg.norm(d)) or 1.0
            self.view.target = tgt
            self.view.distance = r
            self.view.elevation = math.degrees(math.asin(max(-1.0, min(1.0, d[1] / r))))
            self.view.azimuth = math.degrees(math.atan2(d[0], d[2]))
            self.fov.setValue(float(cam.get("fov_deg", 30.0)))
            self._sync_camera_fields()
        if doc.get("image"):
            img = Path(doc["image"])
            self.load_image(str(img if img.is_absolute() else self.path.parent / img))
        self.view.update()
        return True


__all__ = ["SketchTool", "render2d"]
