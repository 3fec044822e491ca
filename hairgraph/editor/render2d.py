"""A small software renderer: the head as flat-shaded triangles and the locks as ribbons.

It draws with QPainter (painter's algorithm over triangles and ribbon quads sorted by
depth), through the pinhole camera of ``hairgraph.types.animation`` (position, target,
up, vertical fov; pixels from the top left, v down). It is what the frame viewer, the
3D view, the lock editor and the sketch tool all look through: it needs no OpenGL, so
it works the same on a desktop, offscreen in tests and in ``--screenshot``, and its
projection is exactly the one the sketch format and the matcher use: ``Cam`` computes
through ``hairgraph.types.Camera``, the project's one pinhole model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QPainter, QPen, QPolygonF

from hairgraph.types import Camera


@dataclass
class Cam:
    """The editor's view camera: an orbiting pinhole without an image size, computing
    through ``hairgraph.types.Camera`` at the size each call passes.

    position, target: (3,) float world; up: (3,) float roughly up; fov_deg: vertical
    """

    position: np.ndarray
    target: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    fov_deg: float = 30.0

    @staticmethod
    def orbit(azimuth_deg: float, elevation_deg: float, distance: float, target=(0.0, 0.0, 0.0), fov_deg=30.0) -> Cam:
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        t = np.asarray(target, dtype=float)
        d = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        return Cam(t + distance * d, t, np.array([0.0, 1.0, 0.0]), fov_deg)

    def core(self, width: float = 1.0, height: float = 1.0) -> Camera:
        """This view as the project's pinhole ``Camera`` over a ``width`` x ``height``
        image (the editor's widgets pass their size per call). An ``up`` along the view
        direction (looking straight up or down) is replaced by world +z, so the views
        never refuse to draw; a camera at its own target still raises CameraError."""
        pos = np.asarray(self.position, dtype=np.float64)
        tgt = np.asarray(self.target, dtype=np.float64)
        up = np.asarray(self.up, dtype=np.float64)
        f = tgt - pos
        nf, nu = float(np.linalg.norm(f)), float(np.linalg.norm(up))
        if nf > 0 and (nu < 1e-12 or np.linalg.norm(np.cross(f / nf, up / nu)) < 1e-6):
            up = np.array([0.0, 0.0, 1.0])
        return Camera(pos, tgt, up, float(self.fov_deg), width, height)

    def basis(self):
        """(right, up, forward): (3,) float64 unit vectors, world space (up = -down of
        ``Camera.basis``)."""
        b = self.core().basis()
        return b[0], -b[1], b[2]

    def project(self, pts: np.ndarray, width: float, height: float):
        """pts (..., 3) world -> (uv (..., 2) float64 pixels, depth (...,) float64);
        depth <= 0 is behind (such points are divided by a depth of 1e-6: far off the
        image on their own side, never mirrored)."""
        return self.core(width, height).project(pts, min_depth=1e-6)

    def ray(self, uv, width: float, height: float):
        """The world ray (origin (3,), unit direction (3,), float64) through pixel ``uv``."""
        return self.core(width, height).ray(uv)


@dataclass
class Lock:
    """One lock to draw. centre: (N, 3); left, right: (N, 3) or None (then a line)."""

    centre: np.ndarray
    left: np.ndarray | None = None
    right: np.ndarray | None = None
    colour: QColor = field(default_factory=lambda: QColor(240, 150, 70))
    highlight: bool = False


def transform(pts: np.ndarray, pose: np.ndarray | None) -> np.ndarray:
    if pose is None:
        return pts
    pose = np.asarray(pose, float)
    return pts @ pose[:3, :3].T + pose[:3, 3]


def draw(
    p: QPainter,
    width: float,
    height: float,
    cam: Cam,
    head_vertices: np.ndarray | None = None,
    head_faces: np.ndarray | None = None,
    locks: list[Lock] = (),
    head_colour: QColor | None = None,
    outline: bool = True,
):
    """Draw the head and locks into ``p`` over a (width x height) pixel area at (0, 0)."""
    head_colour = head_colour or QColor(214, 190, 170)
    p.setRenderHint(QPainter.Antialiasing)
    items = []  # (depth, kind, payload)
    r, u, f = cam.basis()
    if head_vertices is not None and head_faces is not None and len(head_faces):
        uv, z = cam.project(head_vertices, width, height)
        tri = head_vertices[head_faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        centre = tri.mean(axis=1)
        view = centre - np.asarray(cam.position, float)
        facing = (n * view).sum(axis=1) < 0
        visible = facing & (z[head_faces] > 1e-3).all(axis=1)
        light_dir = -f + 0.6 * u + 0.3 * r
        light_dir /= np.linalg.norm(light_dir)
        shade = np.clip(n @ light_dir, 0.0, 1.0) * 0.75 + 0.25
        depth = (centre - cam.position) @ f
        base = np.array([head_colour.red(), head_colour.green(), head_colour.blue()], float)
        for i in np.nonzero(visible)[0]:
            items.append((depth[i], 0, (uv[head_faces[i]], base * shade[i])))
    for lk in locks:
        c_uv, c_z = cam.project(lk.centre, width, height)
        if lk.left is not None and lk.right is not None and len(lk.left) == len(lk.centre):
            l_uv, _ = cam.project(lk.left, width, height)
            r_uv, _ = cam.project(lk.right, width, height)
            col = lk.colour
            for j in range(len(lk.centre) - 1):
                if c_z[j] <= 1e-3 or c_z[j + 1] <= 1e-3:
                    continue
                quad = np.array([l_uv[j], l_uv[j + 1], r_uv[j + 1], r_uv[j]])
                # Slightly nearer than the head triangles it sits on, so roots show.
                items.append(((c_z[j] + c_z[j + 1]) / 2 - 0.004, 1, (quad, col, lk.highlight)))
        else:
            for j in range(len(lk.centre) - 1):
                if c_z[j] > 1e-3 and c_z[j + 1] > 1e-3:
                    items.append(((c_z[j] + c_z[j + 1]) / 2 - 0.004, 2, (c_uv[j : j + 2], lk.colour, lk.highlight)))
    items.sort(key=lambda t: -t[0])
    dark = QColor(20, 20, 24)
    for _, kind, payload in items:
        if kind == 0:
            pts, rgb = payload
            c = QColor(int(rgb[0]), int(rgb[1]), int(rgb[2]))
            p.setPen(QPen(c, 0.6))
            p.setBrush(c)
            p.drawPolygon(QPolygonF([QPointF(a, b) for a, b in pts]))
        elif kind == 1:
            quad, col, hl = payload
            p.setPen(QPen(QColor(255, 255, 255) if hl else dark, 1.4 if hl else 0.9) if outline else Qt.NoPen)
            p.setBrush(col)
            p.drawPolygon(QPolygonF([QPointF(a, b) for a, b in quad]))
        else:
            seg, col, hl = payload
            p.setPen(QPen(QColor(255, 255, 255) if hl else col, 2.5, Qt.SolidLine, Qt.RoundCap))
            p.drawLine(QPointF(*seg[0]), QPointF(*seg[1]))


def ray_mesh(origin: np.ndarray, direction: np.ndarray, vertices: np.ndarray, faces: np.ndarray):
    """The nearest hit of a ray on a triangle mesh (Moller-Trumbore, vectorised):
    (point (3,), face normal (3,)) or None."""
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    e1, e2 = v1 - v0, v2 - v0
    pv = np.cross(direction, e2)
    det = (e1 * pv).sum(1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tv = origin - v0
    uu = (tv * pv).sum(1) * inv
    qv = np.cross(tv, e1)
    vv = (direction * qv).sum(1) * inv
    t = (e2 * qv).sum(1) * inv
    hit = ok & (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (t > 1e-9)
    if not hit.any():
        return None
    i = int(np.argmin(np.where(hit, t, np.inf)))
    n = np.cross(e1[i], e2[i])
    return origin + t[i] * direction, n / (np.linalg.norm(n) or 1.0)
