"""The lock editor: the paper's hair-model construction step, on the head in a 3D view.

It edits a lock layout (the ``hglayout`` files ``hair.build_strands`` reads): the
selected lock's control points (centerline, left and right boundary) are dragged in the
view plane; "Place root" then a click on the head puts the lock's root on the surface
(a ray cast on the evaluated head mesh) and carries the lock along; locks are added,
duplicated, mirrored (x -> -x) and deleted. Every edit writes the layout file
atomically and re-evaluates, so the built strands update live: the build node's
fingerprint (the file's size and time) dirties it. A built-in layout is first copied
beside the graph so the original is never touched.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
from PySide6.QtCore import QPointF
from PySide6.QtGui import QColor, QPen
from PySide6.QtWidgets import QHBoxLayout, QLabel, QListWidget, QMainWindow, QPushButton, QVBoxLayout, QWidget

from hairgraph.cache import atomic_write_bytes
from hairgraph.types import HairModel

from . import render2d
from .viewers import SceneView, find_head

PICK_PX = 9.0
FIELDS = ("centerline", "left", "right")
FIELD_COLOURS = {"centerline": QColor(255, 200, 60), "left": QColor(90, 170, 250), "right": QColor(240, 110, 160)}


def builtin_layout_file(name: str) -> Path | None:
    try:
        from hairgraph_nodes.common.layouts import BUILTIN_LAYOUTS, LAYOUTS
    except ImportError:
        return None
    f = BUILTIN_LAYOUTS.get(name)
    return LAYOUTS / f if f else None


class LockEditor(QMainWindow):
    def __init__(self, window, node_id: str | None):
        super().__init__(window)
        self.window_ = window
        self.node_id = node_id
        self.layout_doc = {"format": "hglayout", "version": 1, "locks": []}
        self.file: Path | None = None
        self.current = -1
        self._drag = None
        self._placing = False
        self.setWindowTitle(f"Lock editor — {node_id or 'no hair.build_strands node'}")
        central = QWidget()
        self.setCentralWidget(central)
        lay = QHBoxLayout(central)
        self.view = SceneView()
        self.view.left_orbits = False
        self.view.azimuth, self.view.elevation, self.view.distance = 0.0, 10.0, 0.55
        self.view.overlay = self._paint_overlay
        self.view.clicked.connect(self._press)
        self.view.dragged.connect(self._move)
        self.view.released.connect(self._release)
        lay.addWidget(self.view, 1)
        side = QVBoxLayout()
        lay.addLayout(side)
        self.list = QListWidget()
        self.list.setMinimumWidth(170)
        self.list.currentRowChanged.connect(self._select)
        side.addWidget(self.list, 1)
        for text, slot in (
            ("Place root (then click the head)", self.start_place),
            ("Add lock", self.add_lock),
            ("Duplicate", self.duplicate),
            ("Mirror (x → −x)", self.mirror),
            ("Delete", self.delete),
        ):
            b = QPushButton(text)
            b.clicked.connect(slot)
            side.addWidget(b)
        self.status = QLabel("")
        self.status.setObjectName("dim")
        self.status.setWordWrap(True)
        side.addWidget(self.status)
        self.load_from_node()
        self.resize(1100, 700)
        if window is not None:
            window.evaluated.connect(lambda _s: self.refresh_view())

    # layout file ------------------------------------------------------------------------
    def load_from_node(self):
        g = self.window_.graph if self.window_ else None
        if g is None or self.node_id not in g.nodes:
            self.status.setText("Select a hair.build_strands node (it has a layout parameter).")
            return
        ref = g.nodes[self.node_id].params.get("layout", "")
        path = builtin_layout_file(ref) if ref.startswith("builtin:") else self._resolve(ref)
        if path is None or not path.exists():
            self.status.setText(f"cannot find the layout {ref!r}; starting an empty one")
        else:
            try:
                self.layout_doc = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as e:
                self.status.setText(f"cannot read {path}: {e}")
            if not ref.startswith("builtin:"):
                self.file = path
        self._refill()
        self.refresh_view()

    def _resolve(self, ref: str) -> Path | None:
        if not ref:
            return None
        p = Path(ref)
        base = Path(self.window_.graph.path).parent if self.window_.graph.path else Path.cwd()
        return p if p.is_absolute() else base / p

    def _ensure_file(self):
        """The first edit of a built-in layout copies it beside the graph and points the
        node at the copy (one undoable parameter change)."""
        if self.file is not None:
            return
        g = self.window_.graph
        base = Path(g.path).parent if g.path else Path.cwd()
        self.file = base / f"{self.node_id}.layout.json"
        rel = self.file.name if g.path else str(self.file)
        self.write()
        self.window_.doc.set_param(self.node_id, "layout", rel)

    def write(self):
        if self.file is None:
            return
        atomic_write_bytes(self.file, (json.dumps(self.layout_doc, indent=1) + "\n").encode())

    def edited(self):
        self._ensure_file()
        self.write()
        self.status.setText(f"saved {self.file}")
        self._refill(keep=True)
        self.window_.evaluate_now()  # the file changed, not the graph: ask for the rebuild
        self.view.update()

    # lock list ---------------------------------------------------------------------------
    @property
    def locks(self) -> list:
        return self.layout_doc.setdefault("locks", [])

    def _refill(self, keep=False):
        cur = self.current
        self.list.blockSignals(True)
        self.list.clear()
        for lk in self.locks:
            self.list.addItem(f"{lk.get('id')}  ({lk.get('group', '')})")
        self.list.blockSignals(False)
        if self.locks:
            self.list.setCurrentRow(min(max(cur, 0), len(self.locks) - 1) if keep or cur >= 0 else 0)

    def _select(self, row):
        self.current = row
        self.view.update()

    def _unique(self, base: str) -> str:
        ids = {lk.get("id") for lk in self.locks}
        if base not in ids:
            return base
        i = 2
        while f"{base}_{i}" in ids:
            i += 1
        return f"{base}_{i}"

    def add_lock(self):
        y, z = 0.09, 0.02
        c = [[0.0, y - 0.02 * i, z + 0.045 + 0.01 * i] for i in range(5)]
        lk = {
            "id": self._unique("lock"),
            "group": "bangs",
            "root": c[0],
            "centerline": c,
            "left": [[p[0] - 0.008, p[1], p[2]] for p in c],
            "right": [[p[0] + 0.008, p[1], p[2]] for p in c],
        }
        self.locks.append(lk)
        self.current = len(self.locks) - 1
        self.edited()

    def duplicate(self):
        if self.current < 0:
            return
        lk = copy.deepcopy(self.locks[self.current])
        lk["id"] = self._unique(lk["id"])
        for f in FIELDS:
            lk[f] = [[p[0] + 0.01, p[1], p[2]] for p in lk[f]]
        lk["root"] = lk["centerline"][0]
        self.locks.append(lk)
        self.current = len(self.locks) - 1
        self.edited()

    def mirror(self):
        """A mirrored copy: x -> -x, left and right swap so the sheet keeps its side."""
        if self.current < 0:
            return
        src = self.locks[self.current]
        lk = copy.deepcopy(src)
        lid = src["id"]
        swapped = lid.replace("_l", "_R").replace("_r", "_l").replace("_R", "_r")
        lk["id"] = self._unique(swapped if swapped != lid else lid + "_m")
        for f in FIELDS:
            lk[f] = [[-p[0], p[1], p[2]] for p in src[f]]
        lk["left"], lk["right"] = lk["right"], lk["left"]
        lk["root"] = [-src.get("root", src["centerline"][0])[0], *src.get("root", src["centerline"][0])[1:]]
        self.locks.append(lk)
        self.current = len(self.locks) - 1
        self.edited()

    def delete(self):
        if 0 <= self.current < len(self.locks) and len(self.locks) > 1:
            del self.locks[self.current]
            self.current = min(self.current, len(self.locks) - 1)
            self.edited()

    # interaction --------------------------------------------------------------------------
    def start_place(self):
        self._placing = True
        self.status.setText("click on the head to place the root")

    def _projected(self, lk):
        cam = self.view.camera()
        iw, ih = self.view.image_extent()
        return {f: cam.project(np.asarray(lk[f], float), iw, ih)[0] for f in FIELDS}

    def _press(self, u, v, e):
        if self.current < 0 or not self.locks:
            return
        lk = self.locks[self.current]
        if self._placing:
            self._placing = False
            self.place_root(u, v)
            return
        best, bd = None, PICK_PX
        for f, uv in self._projected(lk).items():
            for i, (a, b) in enumerate(uv):
                d = math.hypot(a - u, b - v)
                if d < bd:
                    best, bd = (f, i), d
        self._drag = best

    def place_root(self, u, v) -> bool:
        head = self._head()
        if head is None:
            self.status.setText("no head evaluated to place the root on")
            return False
        iw, ih = self.view.image_extent()
        o, d = self.view.camera().ray((u, v), iw, ih)
        hit = render2d.ray_mesh(o, d, np.asarray(head.vertices, float), np.asarray(head.faces))
        if hit is None:
            self.status.setText("that click missed the head")
            return False
        lk = self.locks[self.current]
        delta = hit[0] - np.asarray(lk["centerline"][0], float)
        for f in FIELDS:
            lk[f] = [[round(float(x), 5) for x in np.asarray(p, float) + delta] for p in lk[f]]
        lk["root"] = [round(float(x), 5) for x in hit[0]]
        self.edited()
        return True

    def _move(self, u, v, e):
        if self._drag is None:
            return
        f, i = self._drag
        lk = self.locks[self.current]
        p = np.asarray(lk[f][i], float)
        cam = self.view.camera()
        iw, ih = self.view.image_extent()
        o, d = cam.ray((u, v), iw, ih)
        n = cam.basis()[2]
        # Move in the plane through the point facing the camera.
        t = float((p - o) @ n) / float(d @ n)
        q = o + t * d
        lk[f][i] = [round(float(x), 5) for x in q]
        if f == "centerline" and i == 0:
            lk["root"] = lk[f][0]
        self.view.update()

    def _release(self, u, v, e):
        if self._drag is not None:
            self._drag = None
            self.edited()

    # drawing -------------------------------------------------------------------------------
    def _head(self):
        w = self.window_
        order = [n for n in w.graph.topological_order() if n in w.outputs]
        return find_head(w.outputs, order, None)

    def refresh_view(self):
        w = self.window_
        if w is None:
            return
        model = w.outputs.get(self.node_id, {}).get("model")
        locks = []
        if isinstance(model, HairModel):
            from .viewers import Motion, model_boundary

            try:
                bnd = model_boundary(model)[None]
            except Exception:
                bnd = None
            locks = Motion("HairModel", model.rest_points[None], bnd, model.lock_ids, model.groups).locks(0)
        self.view.set_content(self._head(), locks)

    def _paint_overlay(self, p):
        if not (0 <= self.current < len(self.locks)):
            return
        uv = self._projected(self.locks[self.current])
        for f, pts in uv.items():
            col = FIELD_COLOURS[f]
            p.setPen(QPen(col, 1.6))
            for a, b in zip(pts, pts[1:]):
                p.drawLine(QPointF(*a), QPointF(*b))
            p.setBrush(col)
            for j, (a, b) in enumerate(pts):
                r = 5.5 if (f == "centerline" and j == 0) else 4.0
                p.drawEllipse(QPointF(a, b), r, r)
