"""Docked viewers: frames with a timeline, a 3D orbit view, S(t), match errors, key frames.

Viewers read the latest evaluated outputs (``EditorState.outputs``: node id -> port ->
value) and pick what to show by the value's type, never by a hard-coded node list:
rendered frames (an array of images) if some node made them, else an Animation, else a
MotionDB, else a HairModel at rest (the project's wire types, by ``isinstance``).
Sketches, matches and rendered frames are recognised by the attributes the viewers
read, so another node pack's types that carry them show too, and a viewer whose data
is absent shows a short note instead of failing. The selected node wins
when it has something to show; otherwise the most downstream node does. The key-frame
view works in the key camera's pixels (the image, y down), with the rendered key frame
under the strokes once a renderer has run, and lock ids placed so none covers another.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QFont, QPainter
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from hairgraph.types import Animation, HairModel, HeadMesh, MotionDB

from . import render2d, theme

pg.setConfigOptions(background="#222427", foreground="#c8ccd2", antialias=True)

FPS = 24.0


# what to show ---------------------------------------------------------------------------


def pick(outputs: dict, order: list[str], selected: str | None, pred):
    """(node id, value) of the first output satisfying ``pred``: the selected node
    first, then nodes from the most downstream up."""
    ids = ([selected] if selected in outputs else []) + [n for n in reversed(order) if n in outputs and n != selected]
    for nid in ids:
        for v in outputs[nid].values():
            try:
                if pred(v):
                    return nid, v
            except Exception:
                continue
    return None, None


def frames_array(v):
    """Rendered frames as (T, H, W, 3|4) uint8, from any value that holds them."""
    for attr in ("images", "frames", "pixels"):
        a = getattr(v, attr, None)
        if isinstance(a, np.ndarray) and a.ndim == 4 and a.shape[-1] in (3, 4):
            return a
    if isinstance(v, np.ndarray) and v.ndim == 4 and v.shape[-1] in (3, 4) and v.dtype == np.uint8:
        return v
    return None


class Motion:
    """A uniform view of something that moves: frames of locks (and maybe a camera)."""

    def __init__(self, kind, points, boundary, lock_ids, groups, head_pose=None, camera=None, source=""):
        self.kind, self.points, self.boundary = kind, points, boundary
        self.lock_ids, self.groups = tuple(lock_ids), tuple(groups)
        self.head_pose, self.camera, self.source = head_pose, camera, source

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])

    def made(self, t: int) -> bool:
        """Whether frame ``t`` was made (an evaluation of the viewed frame first leaves
        the others of an Animation NaN until the background pass)."""
        return 0 <= t < self.n_frames and bool(np.isfinite(self.points[t]).all())

    def locks(self, t: int, highlight: str | None = None) -> list[render2d.Lock]:
        out = []
        for k, lid in enumerate(self.lock_ids):
            g = self.groups[k] if k < len(self.groups) else ""
            b = self.boundary[t, k] if self.boundary is not None else None
            out.append(
                render2d.Lock(
                    np.asarray(self.points[t, k], float),
                    None if b is None else np.asarray(b[:, 0], float),
                    None if b is None else np.asarray(b[:, 1], float),
                    theme.group_colour(g, k),
                    lid == highlight,
                )
            )
        return out


def model_boundary(m) -> np.ndarray:
    """A HairModel's rest boundary points (K, L+1, 2, 3), world = head space."""
    from scipy.spatial.transform import Rotation

    K, L1 = m.rest_points.shape[:2]
    L = L1 - 1
    idx = np.minimum(np.arange(L1), L - 1)
    # Copies: cached wire values are read-only and scipy wants writable buffers.
    rots = np.array(m.link_rotations[:, idx].reshape(-1, 4))
    off = np.array(m.boundary_offsets.reshape(K * L1, 2, 3))
    R = Rotation.from_quat(rots)
    world = np.stack([R.apply(off[:, 0]), R.apply(off[:, 1])], axis=1).reshape(K, L1, 2, 3)
    return m.rest_points[:, :, None, :] + world


def find_motion(outputs, order, selected) -> Motion | None:
    nid, v = pick(outputs, order, selected, lambda v: isinstance(v, Animation))
    if v is not None:
        return Motion("Animation", v.points, v.boundary, v.lock_ids, v.groups, v.head_pose, v.camera, nid)
    nid, v = pick(outputs, order, selected, lambda v: isinstance(v, MotionDB))
    if v is not None:
        S, F = v.points.shape[:2]
        pts = np.asarray(v.points).reshape(S * F, *v.points.shape[2:])
        bnd = np.asarray(v.boundary).reshape(S * F, *v.boundary.shape[2:])
        pose = np.asarray(v.head_pose).reshape(S * F, 4, 4)
        groups = _groups_for(outputs, v.lock_ids)
        return Motion("MotionDB", pts, bnd, v.lock_ids, groups, pose, None, nid)
    nid, v = pick(outputs, order, selected, lambda v: isinstance(v, HairModel))
    if v is not None:
        try:
            bnd = model_boundary(v)[None]
        except Exception:
            bnd = None
        return Motion("HairModel", v.rest_points[None], bnd, v.lock_ids, v.groups, None, None, nid)
    return None


def _groups_for(outputs, lock_ids):
    for outs in outputs.values():
        for v in outs.values():
            if isinstance(v, HairModel) and tuple(v.lock_ids) == tuple(lock_ids):
                return v.groups
    return tuple("" for _ in lock_ids)


def find_head(outputs, order, selected):
    _, v = pick(outputs, order, selected, lambda v: isinstance(v, HeadMesh))
    return v


# the scene widget ----------------------------------------------------------------------
class SceneView(QWidget):
    """Head and locks through a camera: orbit with the left button, zoom with the wheel
    (unless ``locked`` to a shot camera)."""

    clicked = Signal(float, float, object)  # u, v pixels, QMouseEvent
    dragged = Signal(float, float, object)
    released = Signal(float, float, object)
    camera_changed = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.azimuth, self.elevation, self.distance = 25.0, 10.0, 0.75
        self.target = np.array([0.0, -0.02, 0.0])
        self.fov = 30.0
        self.fixed_cam: render2d.Cam | None = None
        self.image_size: tuple[int, int] | None = None  # the shot's pixel size when fixed
        self.head = None
        self.pose = None
        self.locks: list[render2d.Lock] = []
        self.overlay = None  # callable(painter, to_widget) drawing on top
        self.note = ""
        self.interactive_orbit = True
        self.left_orbits = True  # tools use the left button to edit: they orbit with middle / Alt
        self.backdrop = None  # QImage under everything (a sketch), stretched to the image plane
        self._last = None
        self.setMinimumSize(200, 160)
        self.setMouseTracking(False)

    def camera(self) -> render2d.Cam:
        if self.fixed_cam is not None:
            return self.fixed_cam
        return render2d.Cam.orbit(self.azimuth, self.elevation, self.distance, self.target, self.fov)

    def frame_rect(self) -> QRectF:
        """Where the image plane lies in the widget (letterboxed to the shot's aspect)."""
        w, h = self.width(), self.height()
        if self.image_size is None:
            return QRectF(0, 0, w, h)
        iw, ih = self.image_size
        s = min(w / iw, h / ih)
        return QRectF((w - iw * s) / 2, (h - ih * s) / 2, iw * s, ih * s)

    def set_content(self, head=None, locks=(), pose=None):
        self.head, self.locks, self.pose = head, list(locks), pose
        self.update()

    def paintEvent(self, e):
        p = QPainter(self)
        p.fillRect(self.rect(), QColor(30, 31, 34))
        fr = self.frame_rect()
        if self.image_size is not None:
            p.fillRect(fr, QColor(58, 62, 68))
        p.save()
        p.translate(fr.topLeft())
        iw, ih = self.image_size or (fr.width(), fr.height())
        p.scale(fr.width() / iw, fr.height() / ih)
        verts = faces = None
        if self.head is not None:
            verts = render2d.transform(np.asarray(self.head.vertices, float), self.pose)
            faces = np.asarray(self.head.faces)
        if self.backdrop is not None:
            p.drawImage(QRectF(0, 0, iw, ih), self.backdrop)
        render2d.draw(p, iw, ih, self.camera(), verts, faces, self.locks)
        if self.overlay is not None:
            self.overlay(p)
        p.restore()
        if self.note:
            p.setPen(theme.TEXT_DIM)
            p.drawText(self.rect().adjusted(10, 8, -10, -8), Qt.AlignTop | Qt.AlignLeft | Qt.TextWordWrap, self.note)

    def to_image(self, pos):
        fr = self.frame_rect()
        iw, ih = self.image_size or (fr.width(), fr.height())
        return (pos.x() - fr.left()) * iw / fr.width(), (pos.y() - fr.top()) * ih / fr.height()

    def image_extent(self):
        fr = self.frame_rect()
        return self.image_size or (fr.width(), fr.height())

    def mousePressEvent(self, e):
        self._last = e.position()
        u, v = self.to_image(e.position())
        self.clicked.emit(u, v, e)

    def mouseMoveEvent(self, e):
        u, v = self.to_image(e.position())
        self.dragged.emit(u, v, e)
        if (
            self._last is not None
            and self.fixed_cam is None
            and self.interactive_orbit
            and e.buttons()
            & (Qt.MiddleButton | (Qt.LeftButton if not e.modifiers() & Qt.ShiftModifier else Qt.NoButton))
        ):
            if getattr(self, "_consumed", False):
                return
            d = e.position() - self._last
            self.azimuth -= d.x() * 0.4
            self.elevation = max(-85.0, min(85.0, self.elevation + d.y() * 0.4))
            self._last = e.position()
            self.update()
            self.camera_changed.emit()

    def mouseReleaseEvent(self, e):
        u, v = self.to_image(e.position())
        self.released.emit(u, v, e)
        self._last = None

    def wheelEvent(self, e):
        if self.fixed_cam is None:
            self.distance = max(0.15, min(5.0, self.distance * 0.999 ** e.angleDelta().y()))
            self.update()
            self.camera_changed.emit()


class ImageView(QWidget):
    """One rendered frame, letterboxed."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.image = None
        self.placeholder = ""

    def set_placeholder(self, text: str):
        """No image (a frame still being rendered): ``text`` in its place."""
        self.image, self.placeholder = None, text
        self.update()

    def set_frame(self, arr: np.ndarray):
        from PySide6.QtGui import QImage

        arr = np.ascontiguousarray(arr)
        h, w, c = arr.shape
        fmt = QImage.Format_RGBA8888 if c == 4 else QImage.Format_RGB888
        self.image = QImage(arr.data, w, h, w * c, fmt).copy()
        self.placeholder = ""
        self.update()

    def paintEvent(self, e):
        p = QPainter(self)
        p.fillRect(self.rect(), QColor(30, 31, 34))
        if self.image is None:
            if self.placeholder:
                p.setPen(QColor(150, 152, 158))
                p.drawText(self.rect(), Qt.AlignCenter, self.placeholder)
            return
        s = min(self.width() / self.image.width(), self.height() / self.image.height())
        w, h = self.image.width() * s, self.image.height() * s
        p.drawImage(QRectF((self.width() - w) / 2, (self.height() - h) / 2, w, h), self.image)


class FrameViewer(QWidget):
    """Rendered frames, or the animation / database / rest pose, with a scrubber and play."""

    frame_changed = Signal(int)

    def __init__(self, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        self.title = QLabel("Nothing to show yet")
        self.title.setObjectName("dim")
        lay.addWidget(self.title)
        self.scene = SceneView()
        self.scene.interactive_orbit = True
        self.image = ImageView()
        self.image.hide()
        lay.addWidget(self.scene, 1)
        lay.addWidget(self.image, 1)
        bar = QHBoxLayout()
        self.play = QPushButton("▶")
        self.play.setFixedWidth(34)
        self.play.setCheckable(True)
        self.play.toggled.connect(self._toggle_play)
        self.slider = QSlider(Qt.Horizontal)
        self.slider.valueChanged.connect(self.show_frame)
        self.label = QLabel("0 / 0")
        self.label.setMinimumWidth(90)
        bar.addWidget(self.play)
        bar.addWidget(self.slider, 1)
        bar.addWidget(self.label)
        lay.addLayout(bar)
        self.timer = QTimer(self)
        self.timer.setInterval(int(1000 / FPS))
        self.timer.timeout.connect(self._tick)
        self.motion: Motion | None = None
        self.frames = None
        self.frame_index = None
        self.head = None

    def set_data(self, outputs, order, selected):
        nid, v = pick(outputs, order, selected, lambda v: frames_array(v) is not None)
        self.head = find_head(outputs, order, selected)
        if v is not None:
            self.frames, self.motion = frames_array(v), None
            # Render output holds each distinct drawing once ("on twos"): frame_image maps
            # shot frames to drawings.
            fi = getattr(v, "frame_image", None)
            self.frame_index = np.asarray(fi) if isinstance(fi, np.ndarray) and fi.ndim == 1 else None
            n = len(self.frame_index) if self.frame_index is not None else len(self.frames)
            self.title.setText(f"{nid}: {n} rendered frames ({len(self.frames)} drawings)")
            self.scene.hide()
            self.image.show()
        else:
            self.frames = None
            self.motion = find_motion(outputs, order, selected)
            self.image.hide()
            self.scene.show()
            if self.motion is None:
                self.title.setText("Nothing to show yet: evaluate a graph with a hair model or an animation")
                self.scene.set_content(self.head, [])
                n = 0
            else:
                m = self.motion
                what = {
                    "Animation": "animation",
                    "MotionDB": "motion database (all units, end to end)",
                    "HairModel": "hair model at rest",
                }[m.kind]
                self.title.setText(f"{m.source}: {what} · {len(m.lock_ids)} locks · {m.n_frames} frames")
                n = m.n_frames
        self.slider.blockSignals(True)
        self.slider.setRange(0, max(n - 1, 0))
        self.slider.setValue(min(self.slider.value(), max(n - 1, 0)))
        self.slider.blockSignals(False)
        self.show_frame(self.slider.value())

    def has_frame(self, t: int) -> bool:
        """Whether frame ``t`` has a rendered image here (an evaluation of the viewed
        frame first leaves the others for the background pass: frame_image -1)."""
        if self.frames is None:  # the animation itself is shown
            return self.motion is None or self.motion.made(t)
        if self.frame_index is None:
            return 0 <= t < len(self.frames)
        return 0 <= t < len(self.frame_index) and int(self.frame_index[t]) >= 0

    def show_frame(self, t: int):
        pending = False
        if self.frames is not None:
            idx = self.frame_index[t] if self.frame_index is not None else t
            pending = int(idx) < 0
            if pending:
                self.image.set_placeholder(f"frame {t + 1}: rendering…")
            else:
                self.image.set_frame(self.frames[int(idx)])
            n = len(self.frame_index) if self.frame_index is not None else len(self.frames)
        elif self.motion is not None:
            m = self.motion
            cam = None
            if m.camera is not None:
                try:
                    c = m.camera.camera(min(t, m.camera.n_frames - 1))
                    cam = render2d.Cam(np.asarray(c.position), np.asarray(c.target), np.asarray(c.up), c.fov_deg)
                    self.scene.image_size = (int(c.width), int(c.height))
                except Exception:
                    cam = None
            self.scene.fixed_cam = cam
            if cam is None:
                self.scene.image_size = None
            pending = not m.made(t)
            pose = m.head_pose[t] if m.head_pose is not None and not pending else None
            self.scene.set_content(self.head, [] if pending else m.locks(t), pose)
            n = m.n_frames
        else:
            n = 0
        note = ("  (rendering)" if self.frames is not None else "  (computing)") if pending else ""
        self.label.setText(f"{t + 1 if n else 0} / {n}  @ {FPS:.0f} fps" + note)
        self.frame_changed.emit(t)

    def _toggle_play(self, on: bool):
        self.play.setText("❚❚" if on else "▶")
        self.timer.start() if on else self.timer.stop()

    def _tick(self):
        n = self.slider.maximum() + 1
        if n > 1:
            self.slider.setValue((self.slider.value() + 1) % n)


class View3D(QWidget):
    """The head and the rest strands, free orbit (drag) and zoom (wheel)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        self.scene = SceneView()
        self.scene.note = ""
        lay.addWidget(self.scene, 1)
        hint = QLabel("drag: orbit · wheel: zoom")
        hint.setObjectName("dim")
        lay.addWidget(hint)
        self._shown = None  # (head, model) drawn now, or None

    def set_data(self, outputs, order, selected):
        head = find_head(outputs, order, selected)
        _, model = pick(outputs, order, selected, lambda v: isinstance(v, HairModel))
        if model is not None:
            # The same head and model as drawn: nothing to draw again. An edit downstream
            # of the model (a stroke, c) would otherwise repaint thousands of polygons on
            # the GUI thread before the frame viewer shows its frame.
            if self._shown is not None and self._shown[0] is head and self._shown[1] is model:
                return
            self._shown = (head, model)
            try:
                bnd = model_boundary(model)[None]
            except Exception:
                bnd = None
            m = Motion("HairModel", model.rest_points[None], bnd, model.lock_ids, model.groups)
        else:
            self._shown = None
            m = find_motion(outputs, order, selected)
        self.scene.note = "" if (head is not None or m is not None) else "No head or hair model evaluated yet."
        self.scene.set_content(head, m.locks(0) if m is not None else [])


def transition_curve(t: np.ndarray, c: float) -> np.ndarray:
    """Paper Eq. 4: S(t) = 1/2 (1 + (1+c)(2t-1) / (|2t-1| + c))."""
    x = 2.0 * t - 1.0
    return 0.5 * (1.0 + (1.0 + c) * x / (np.abs(x) + c))


class TransitionViewer(QWidget):
    """S(t) for the selected transition node's c (or a c chosen here)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        row = QHBoxLayout()
        self.source = QLabel("c:")
        self.c = QDoubleSpinBox()
        self.c.setDecimals(3)
        self.c.setRange(1e-3, 1e3)
        self.c.setValue(1.0)
        self.c.setSingleStep(0.1)
        self.c.valueChanged.connect(self.redraw)
        row.addWidget(self.source)
        row.addWidget(self.c)
        row.addStretch(1)
        lay.addLayout(row)
        self.plot = pg.PlotWidget()
        self.plot.setLabel("bottom", "t (normalised time in the transition)")
        self.plot.setLabel("left", "S(t)")
        self.plot.showGrid(x=True, y=True, alpha=0.2)
        self.plot.setXRange(0, 1)
        self.plot.setYRange(0, 1)
        self.plot.addLegend(offset=(10, 10))
        lay.addWidget(self.plot, 1)
        self.t = np.linspace(0.0, 1.0, 201)
        for c, col in ((0.05, "#6b6f76"), (10.0, "#50545a")):
            self.plot.plot(
                self.t, transition_curve(self.t, c), pen=pg.mkPen(col, width=1, style=Qt.DashLine), name=f"c = {c:g}"
            )
        self.curve = self.plot.plot([], [], pen=pg.mkPen("#ffa528", width=2.5), name="c")
        self.redraw()

    def set_node(self, graph, node_id):
        n = graph.nodes.get(node_id) if node_id else None
        if n is not None and "c" in n.params and isinstance(n.params["c"], (int, float)):
            self.source.setText(f"{node_id}.c:")
            self.c.blockSignals(True)
            self.c.setValue(float(n.params["c"]))
            self.c.blockSignals(False)
            self.redraw()
        else:
            self.source.setText("c:")

    def redraw(self):
        c = self.c.value()
        self.curve.setData(self.t, transition_curve(self.t, c))
        self.plot.plotItem.legend.items[-1][1].setText(f"c = {c:g}")


def _unit_errors(v):
    """Per-unit errors, if a matcher exposes them: (M, S, K) or (S,) floats."""
    for attr in ("unit_errors", "errors"):
        err = getattr(v, attr, None)
        if isinstance(err, np.ndarray) and err.size and np.issubdtype(err.dtype, np.number):
            return err
    return None


def _is_match(v) -> bool:
    if _unit_errors(v) is not None:
        return True
    fields = ("error", "sequence", "frame", "sketched")
    return all(isinstance(getattr(v, f, None), np.ndarray) for f in fields) and v.error.ndim == 2


class MatchViewer(QWidget):
    """Match errors (paper Eq. 1) for a chosen lock: of every database unit when the
    matcher exposes them, else of the chosen unit at each key frame, against th."""

    def __init__(self, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        row = QHBoxLayout()
        row.addWidget(QLabel("lock:"))
        self.lock = QComboBox()
        self.lock.currentIndexChanged.connect(self.redraw)
        row.addWidget(self.lock, 1)
        lay.addLayout(row)
        self.note = QLabel("No match results yet (a match node's output appears here).")
        self.note.setObjectName("dim")
        self.note.setWordWrap(True)
        lay.addWidget(self.note)
        self.plot = pg.PlotWidget()
        self.plot.setLabel("left", "error (rad)")
        self.plot.showGrid(x=True, y=True, alpha=0.2)
        lay.addWidget(self.plot, 1)
        self.value = None

    def set_data(self, outputs, order, selected):
        _, v = pick(outputs, order, selected, _is_match)
        self.value = v
        self.lock.blockSignals(True)
        cur = self.lock.currentText()
        self.lock.clear()
        if v is not None:
            ids = list(getattr(v, "lock_ids", ()) or ("all",))
            sk = getattr(v, "sketched", None)
            if isinstance(sk, np.ndarray) and sk.ndim == 2 and sk.shape[1] == len(ids):
                drawn = [lid for k, lid in enumerate(ids) if sk[:, k].any()]
                ids = drawn + [lid for lid in ids if lid not in drawn]  # sketched locks first
            self.lock.addItems([str(x) for x in ids])
            i = self.lock.findText(cur)
            self.lock.setCurrentIndex(max(i, 0))
        self.lock.blockSignals(False)
        self.redraw()

    def redraw(self):
        self.plot.clear()
        v = self.value
        if v is None:
            self.note.setText("No match results yet (a match node's output appears here).")
            self.note.show()
            return
        ids = list(getattr(v, "lock_ids", ()) or ())
        lid = self.lock.currentText()
        k = ids.index(lid) if lid in ids else 0
        th = getattr(v, "th", None)
        err = _unit_errors(v)
        if err is not None:
            err = np.asarray(err, float)
            if ids and err.ndim >= 2 and err.shape[-1] == len(ids):
                err = err[..., k]
            while err.ndim > 1:
                err = np.nanmin(err, axis=0)
            self.plot.setLabel("bottom", "database unit")
            self.note.hide()
            x = np.arange(len(err))
            self.plot.addItem(pg.BarGraphItem(x=x, height=np.nan_to_num(err), width=0.8, brush="#5a9ad8"))
            if len(err) and np.isfinite(err).any():
                best = int(np.nanargmin(err))
                self.plot.addItem(pg.BarGraphItem(x=[best], height=[err[best]], width=0.8, brush="#ffa528"))
        else:
            e = np.asarray(v.error, float)[:, k]
            kf = np.asarray(getattr(v, "key_frames", np.arange(len(e))))
            ok = np.asarray(getattr(v, "under_threshold", np.ones_like(e, bool)))[:, k] if e.size else e
            seq = getattr(v, "sequence", None)
            self.plot.setLabel("bottom", "key frame")
            self.note.setText(
                "the chosen unit's error at each key frame (orange: over th); "
                + ", ".join(f"{int(f)}: unit {int(seq[m, k])}" for m, f in enumerate(kf) if seq is not None)
            )
            self.note.show()
            x = np.arange(len(e))
            brushes = [pg.mkBrush("#5ac878" if good else "#ffa528") for good in ok]
            self.plot.addItem(pg.BarGraphItem(x=x, height=np.nan_to_num(e), width=0.6, brushes=brushes))
            self.plot.getAxis("bottom").setTicks([[(i, str(int(f))) for i, f in enumerate(kf)]])
        if isinstance(th, (int, float)):
            self.plot.addItem(pg.InfiniteLine(pos=float(th), angle=0, pen=pg.mkPen("#eb5046", style=Qt.DashLine)))


def _is_frames(v) -> bool:
    """Rendered frames that can give the image a shot frame shows (``frame(t)``)."""
    return callable(getattr(v, "frame", None)) and frames_array(v) is not None and hasattr(v, "frame_image")


def _is_deformed(v) -> bool:
    pts, off = getattr(v, "points", None), getattr(v, "key_offset", None)
    return (
        isinstance(pts, np.ndarray)
        and pts.ndim == 5
        and isinstance(off, np.ndarray)
        and callable(getattr(v, "fitted", None))
    )


def image_rect(cam_size: tuple[int, int], image_shape) -> tuple[float, float, float, float]:
    """Where an (H, W, ...) rendered image lies in the key camera's pixels (x, y, w, h).
    The renderer frames its own size with the camera's vertical field of view, so its
    height spans the camera's and its width is centred (the same rectangle when the
    aspects agree, as a smaller test render's do)."""
    w, h = cam_size
    ih, iw = image_shape[:2]
    scale = h / ih
    return (w - iw * scale) / 2.0, 0.0, iw * scale, float(h)


def place_labels(anchors, sizes, gap: float = 4.0, rings: int = 6) -> list[tuple[float, float]]:
    """Top-left corners (screen pixels) for labels of ``sizes`` (w, h) next to their
    ``anchors`` (x, y), none overlapping another: each label tries spots around its
    anchor, first on the side facing away from the anchors' centre (so labels fan out
    from a bunch of strokes), ring after ring further out, and takes the first that is
    free; labels are placed in the order given."""
    if not len(anchors):
        return []
    cx = sum(a[0] for a in anchors) / len(anchors)
    cy = sum(a[1] for a in anchors) / len(anchors)
    placed: list[tuple[float, float, float, float]] = []
    out = []
    for (ax, ay), (w, h) in zip(anchors, sizes):
        away = (ax - cx, ay - cy)
        choice = None
        for ring in range(rings):
            r = gap + ring * (h + gap)
            spots = [
                (ax - w / 2, ay + r),  # below
                (ax + r, ay - h / 2),  # right
                (ax - r - w, ay - h / 2),  # left
                (ax - w / 2, ay - r - h),  # above
                (ax + r, ay + r),
                (ax - r - w, ay + r),
                (ax + r, ay - r - h),
                (ax - r - w, ay - r - h),
            ]
            # stable sort: "below" wins ties (a lone label, or one at the centre)
            spots.sort(key=lambda p: -((p[0] + w / 2 - ax) * away[0] + (p[1] + h / 2 - ay) * away[1]))
            for x, y in spots:
                if all(x + w <= px or px + pw <= x or y + h <= py or py + ph <= y for px, py, pw, ph in placed):
                    choice = (x, y)
                    break
            if choice is not None:
                break
        if choice is None:  # crowded out everywhere: below, over the others
            choice = (ax - w / 2, ay + gap)
        placed.append((choice[0], choice[1], w, h))
        out.append(choice)
    return out


class KeyFrameViewer(QWidget):
    """A key frame at image scale: the rendered frame (once a renderer has run) under the
    animator's strokes, the matched database strands and the deformed key pose, all in
    the key camera's pixels (x 0..width, y 0..height, y down, square pixels). Lock ids
    label the stroke tips, moved apart so none covers another."""

    SKETCH = "#ffa528"
    DEFORMED = "#5ac8f0"
    MATCHED = "#b0b8c4"

    def __init__(self, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        row = QHBoxLayout()
        row.addWidget(QLabel("key frame:"))
        self.key = QComboBox()
        self.key.currentIndexChanged.connect(self.redraw)
        row.addWidget(self.key, 1)
        self.info = QLabel("")
        self.info.setObjectName("dim")
        row.addWidget(self.info)
        lay.addLayout(row)
        self.note = QLabel("No sketch evaluated yet.")
        self.note.setObjectName("dim")
        lay.addWidget(self.note)
        self.plot = pg.PlotWidget()
        self.plot.hideAxis("left")  # the image is the frame of reference: axes only take room
        self.plot.hideAxis("bottom")
        self.plot.setMenuEnabled(False)
        self.view = self.plot.getViewBox()
        self.view.setAspectLocked(True, ratio=1.0)
        self.view.invertY(True)
        self.view.setDefaultPadding(0.0)
        lay.addWidget(self.plot, 1)
        self.legend = self.plot.addLegend(offset=(6, 6), labelTextSize="9pt")
        self.image_item: pg.ImageItem | None = None
        self.labels: list[tuple[pg.TextItem, tuple[float, float]]] = []  # (label, anchor in image pixels)
        self.leaders = None
        self.sketches = []
        self.projection = None
        self.match = None
        self.deformed = None
        self.frames_source, self.frames = None, None
        self._drawn: tuple | None = None  # what the plot shows (``_unchanged``)
        # Labels keep their screen size: a zoom or a resize moves them apart again, once
        # the view has settled (one timer for a burst of range changes).
        self._relabel = QTimer(self, singleShot=True, interval=0)
        self._relabel.timeout.connect(self.place_labels)
        self.view.sigResized.connect(lambda *_: self._relabel.start())
        self.view.sigRangeChanged.connect(lambda *_: self._relabel.start())

    def set_data(self, outputs, order, selected):
        _, v = pick(outputs, order, selected, lambda v: isinstance(getattr(v, "sketches", None), tuple))
        self.sketches = list(v.sketches) if v is not None else []
        _, self.projection = pick(
            outputs, order, selected, lambda v: isinstance(getattr(v, "uv", None), np.ndarray) and v.uv.ndim == 6
        )
        _, self.match = pick(outputs, order, selected, _is_match)
        _, self.deformed = pick(outputs, order, selected, _is_deformed)
        self.frames_source, self.frames = pick(outputs, order, selected, _is_frames)
        cur = self.key.currentIndex()
        self.key.blockSignals(True)
        self.key.clear()
        for i, sk in enumerate(self.sketches):
            self.key.addItem(f"frame {getattr(sk, 'frame', i)}  ({len(getattr(sk, 'lock_ids', ()))} locks drawn)")
        self.key.setCurrentIndex(min(max(cur, 0), len(self.sketches) - 1))
        self.key.blockSignals(False)
        self.redraw()

    def shown_frames(self) -> tuple[int, ...]:
        """The shot frame of the key shown (the one rendered under its sketch), or ()."""
        m = self.key.currentIndex()
        if not self.sketches or not 0 <= m < len(self.sketches):
            return ()
        t = getattr(self.sketches[m], "frame", None)
        return (int(t),) if isinstance(t, (int, np.integer)) else ()

    def image_size(self, sk) -> tuple[int, int] | None:
        cam = getattr(sk, "camera", None)
        try:
            return int(cam.width), int(cam.height)
        except (AttributeError, TypeError, ValueError):
            return None

    def key_image(self, sk):
        """The rendered image of ``sk``'s key frame, (H, W, 3) uint8, or None."""
        fr = self.frames
        t = int(getattr(sk, "frame", -1))
        if fr is None or not 0 <= t < len(fr.frame_image):
            return None
        try:
            img = np.asarray(fr.frame(t))
        except (ValueError, IndexError):  # an evaluation that rendered other frames only
            return None
        return img if img.ndim == 3 and img.shape[-1] in (3, 4) else None

    def _unchanged(self, drawn: tuple) -> bool:
        """Whether ``drawn`` (the key, the values and the image a redraw would show) is
        what is on screen: an edit downstream of the key frames (the transition's c) then
        costs no redraw (rebuilding the plot items is most of an update's time on the GUI
        thread). Values are compared by identity (the caches hand back the same objects,
        and holding them keeps an id from being reused), the image by its pixels."""
        last, self._drawn = self._drawn, drawn
        if last is None or len(last) != len(drawn):
            return False
        for a, b in zip(last, drawn):
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                same = isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                if not (same and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")):
                    return False
            elif isinstance(a, (int, str)) and isinstance(b, (int, str)):
                if a != b:
                    return False
            elif a is not b:
                return False
        return True

    def redraw(self):
        m = self.key.currentIndex()
        sk = self.sketches[m] if self.sketches and m >= 0 else None
        img = self.key_image(sk) if sk is not None else None
        d = self.deformed
        # the deformed key pose by its numbers: the frame-first and whole passes hand over
        # two DeformedUnits (one with only the keys its frames show) of the same key poses
        pose = (d.points[m], d.key_offset[m]) if d is not None and 0 <= m < d.points.shape[0] else (None, None)
        drawn = (m, sk, self.projection, self.match, *pose, self.frames_source, img)
        if self._unchanged(drawn) and sk is not None:
            return
        self.plot.clear()
        self.legend.clear()
        self.labels, self.leaders, self.image_item = [], None, None
        if sk is None:
            self.note.show()
            self.info.setText("")
            return
        self.note.hide()
        size = self.image_size(sk)
        cam = getattr(sk, "camera", None)
        if size is not None:
            w, h = size
            frame = pg.PlotDataItem([0, w, w, 0, 0], [0, 0, h, h, 0], pen=pg.mkPen("#6b7078", width=1))
            self.plot.addItem(frame)
            if img is not None:
                self.image_item = pg.ImageItem(img, axisOrder="row-major")
                self.image_item.setRect(QRectF(*image_rect(size, img.shape)))
                self.image_item.setOpacity(0.6)  # the overlay, not the picture, is what is read here
                self.image_item.setZValue(-10)
                self.plot.addItem(self.image_item)
        self.info.setText(
            (f"{size[0]} × {size[1]} px" if size else "")
            + (f" · over {self.frames_source}'s frame {int(sk.frame)}" if img is not None else " · not rendered yet")
        )
        lock_ids = tuple(getattr(sk, "lock_ids", ()))
        self._draw_matched(m, sk, lock_ids)
        self._draw_deformed(m, sk, cam, lock_ids)
        anchors, strokes = [], []
        for j, raw in enumerate(getattr(sk, "raw", ()) or ()):
            pts = np.asarray(raw, float)
            if pts.ndim != 2 or not len(pts):
                continue
            strokes.append(pts[:, :2])
            # labelled at the tip: roots crowd together along the hairline, tips spread out
            anchors.append((str(lock_ids[j]) if j < len(lock_ids) else "", (float(pts[-1, 0]), float(pts[-1, 1]))))
        if strokes:
            self._plot_lines(strokes, pg.mkPen(self.SKETCH, width=2.0), "sketch")
            dots = np.concatenate(strokes)
            self.plot.addItem(
                pg.ScatterPlotItem(dots[:, 0], dots[:, 1], size=5, pen=None, brush=pg.mkBrush(self.SKETCH))
            )
        font = QFont()
        font.setPointSizeF(9.5)
        font.setBold(True)
        for text, anchor in anchors:
            t = pg.TextItem(text, color=self.SKETCH, anchor=(0, 0), fill=pg.mkBrush(24, 25, 28, 190))
            t.setFont(font)
            t.setZValue(20)
            self.plot.addItem(t)
            self.labels.append((t, anchor))
        self.leaders = pg.PlotDataItem([], [], connect="pairs", pen=pg.mkPen(self.SKETCH, width=1))
        self.plot.addItem(self.leaders)
        if size is not None:
            self.view.setRange(xRange=(0, size[0]), yRange=(0, size[1]), padding=0.0)
        else:
            self.view.autoRange(padding=0.05)
        self._relabel.start()

    def _plot_lines(self, lines: list, pen, name: str) -> None:
        """Polylines ((n, 2) float pixels each) as one plot item, broken by NaN rows: a
        key's locks in one item, not one item per lock (building items is what a redraw
        spends its time on)."""
        gap = np.full((1, 2), np.nan)
        xy = np.concatenate([part for line in lines for part in (np.asarray(line, float), gap)][:-1])
        self.plot.plot(xy[:, 0], xy[:, 1], pen=pen, connect="finite", name=name)

    def _draw_matched(self, m, sk, lock_ids):
        """The database strand each sketched lock matched, as match.project saw it."""
        pr, mt = self.projection, self.match
        if pr is None or mt is None or m >= pr.uv.shape[0] or m >= mt.sequence.shape[0]:
            return
        ids = list(getattr(pr, "lock_ids", ()) or ())
        lines = []
        for k in range(pr.uv.shape[3]):
            if ids and ids[k] not in lock_ids:
                continue
            s_, f_ = int(mt.sequence[m, k]), int(mt.frame[m, k])
            if 0 <= s_ < pr.uv.shape[1] and 0 <= f_ < pr.uv.shape[2]:
                lines.append(pr.uv[m, s_, f_, k])
        if lines:
            self._plot_lines(lines, pg.mkPen(self.MATCHED, width=1.4, style=Qt.DashLine), "matched unit")

    def _draw_deformed(self, m, sk, cam, lock_ids):
        """The deformed key pose of each sketched lock (the unit frame shown at the key),
        projected through the key camera."""
        d = self.deformed
        if d is None or cam is None or m >= d.points.shape[0]:
            return
        if not d.fitted(m):  # a frame-first pass fits only the keys its frames show
            self.info.setText(self.info.text() + " · key pose (computing)")
            return
        ids = list(getattr(d, "lock_ids", ()) or ())
        lines = []
        for k in range(d.points.shape[2]):
            if ids and ids[k] not in lock_ids:
                continue
            f = int(np.clip(d.key_offset[m, k], 0, d.points.shape[1] - 1))
            uv, _depth = cam.project(np.asarray(d.points[m, f, k], float), min_depth=1e-4)
            lines.append(uv)
        if lines:
            # wider than the stroke drawn over it: the pose lands on the sketch, and shows
            # as a rim around it where it does and beside it where it does not
            self._plot_lines(lines, pg.mkPen(self.DEFORMED, width=5.0), "deformed key pose")

    def place_labels(self):
        """Put the lock ids beside their stroke tips without overlaps, in screen pixels
        (labels keep their size when the view zooms, so their room is measured there)."""
        if not self.labels:
            return
        vb = self.view
        anchors_px, sizes = [], []
        for t, (x, y) in self.labels:
            p = vb.mapViewToDevice(QPointF(x, y))
            if p is None:
                return
            anchors_px.append((p.x(), p.y()))
            r = t.boundingRect()
            sizes.append((r.width(), r.height()))
        # the highest tips first: they sit nearest the hair, where the room is scarcest
        order = sorted(range(len(anchors_px)), key=lambda i: (anchors_px[i][1], anchors_px[i][0]))
        spots = place_labels([anchors_px[i] for i in order], [sizes[i] for i in order])
        xs, ys = [], []
        for i, (sx, sy) in zip(order, spots):
            t, (ax, ay) = self.labels[i]
            q = vb.mapDeviceToView(QPointF(sx, sy))
            t.setPos(q.x(), q.y())
            w, h = sizes[i]
            near = QPointF(min(max(anchors_px[i][0], sx), sx + w), min(max(anchors_px[i][1], sy), sy + h))
            if (near.x() - anchors_px[i][0]) ** 2 + (near.y() - anchors_px[i][1]) ** 2 > 64:
                nq = vb.mapDeviceToView(near)  # a label pushed away keeps a thread to its tip
                xs += [ax, nq.x()]
                ys += [ay, nq.y()]
        self.leaders.setData(xs, ys)
