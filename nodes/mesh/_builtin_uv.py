"""The built-in heads' UV map: where each vertex of ``builtin:head`` and ``builtin:head2`` reads its painted face.

This module owns how the built-in heads get a face without touching their geometry:
``face_uv`` maps each vertex to the texture from its direction about the head's centre,
``head_part`` tells a built-in mesh's head from its neck, and ``builtin_uv`` maps the
whole mesh (mesh.load_head calls it when it loads a built-in head). The textures
themselves (``assets/head_face.png``, ``assets/head2_face.png``) are painted into this map
by ``tools/make_builtin_heads.py``.

The map is an azimuthal projection about the bottom of the head (-y): the azimuth runs
around the disc (0 = +z, the face; widened in front so the face gets most of the disc's
rim-to-centre band), the angle from -y runs from the centre to the rim (the crown). A
closed surface cannot be mapped to the plane without a seam, and per-vertex UVs cannot
hold one without splitting vertices (the built-in meshes stay watertight and unchanged):
the map's one singular point is the crown, under the hair, where the one or two
triangles around it show a smear of the texture. The neck, a second closed part of each
built-in mesh, maps into a square of plain skin in a corner of the texture outside the
disc (``NECK_PATCH``): it is shaded by the renderer's bands alone.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NECK_PATCH", "builtin_uv", "face_uv", "head_part", "neck_uv"]

# Piecewise-linear radius in the disc against the angle from -y (degrees): little room
# under the jaw and on the crown, most for the band that holds the face.
_RHO_KNOTS = (np.array([0.0, 40.0, 135.0, 180.0]), np.array([0.0, 0.12, 0.9, 1.0]))
_AZIMUTH_WIDEN = 0.75  # psi = phi + a sin(phi): 1 + a times the angle in front, monotone for a < 1
_DISC = 0.48  # disc radius in UV units (a margin for the texture's filtering)
# The neck's square in UV units (u0, v0, side): the lower-left corner, at least 0.1 from
# the disc (no face texel, nor its filtering, reaches it).
NECK_PATCH = (0.015, 0.015, 0.07)


def face_uv(vertices: np.ndarray) -> np.ndarray:
    """Texture coordinates of the built-in heads' face texture, from vertex positions.

    vertices: (V, 3) float64, head space (+y up, +z the face), any position and size
    returns: (V, 2) float64 in [0, 1] (u right, v up)
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    d = (v - 0.5 * (lo + hi)) / np.maximum(0.5 * (hi - lo), 1e-12)  # the bounding box as a unit sphere
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    theta = np.degrees(np.arccos(np.clip(-d[:, 1], -1.0, 1.0)))
    phi = np.arctan2(d[:, 0], d[:, 2])
    psi = phi + _AZIMUTH_WIDEN * np.sin(phi)
    rho = np.interp(theta, *_RHO_KNOTS) * _DISC
    return np.stack([0.5 + rho * np.sin(psi), 0.5 + rho * np.cos(psi)], axis=1)


def head_part(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Which vertices belong to the head part of a built-in mesh: the connected part
    holding vertex 0 (the head's vertices come first in the PLY, the neck's after).

    faces: (T, 3) int64; returns (n_vertices,) bool
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    _, labels = connected_components(graph, directed=False)
    return labels == labels[0]


def neck_uv(vertices: np.ndarray) -> np.ndarray:
    """Texture coordinates of a built-in neck's vertices, inside ``NECK_PATCH``.

    u runs from the back (0) to the front (1) of each ring of equal height (so the map
    has no seam around the tube), v from the bottom (0) to the top (1) of the part.
    vertices: (V, 3) float64, the neck part only; returns (V, 2) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    y = v[:, 1]
    _, ring = np.unique(np.round(y, 7), return_inverse=True)
    ring = ring.reshape(-1)
    count = np.bincount(ring)
    cx = np.bincount(ring, v[:, 0]) / count
    cz = np.bincount(ring, v[:, 2]) / count
    d = np.stack([v[:, 0] - cx[ring], v[:, 2] - cz[ring]], axis=1)
    r = np.linalg.norm(d, axis=1)
    front = np.where(r > 1e-12, 0.5 + 0.5 * d[:, 1] / np.maximum(r, 1e-12), 0.5)  # a pole: the middle
    t = (y - y.min()) / max(float(np.ptp(y)), 1e-12)
    u0, v0, side = NECK_PATCH
    return np.stack([u0 + side * front, v0 + side * t], axis=1)


def builtin_uv(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Texture coordinates of a built-in mesh: ``face_uv`` on the head part (from its own
    bounding box, as if the neck were not there), ``neck_uv`` on the rest.

    vertices: (V, 3) float64 head space; faces: (T, 3) int64; returns (V, 2) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    head = head_part(faces, len(v))
    uv = np.empty((len(v), 2))
    uv[head] = face_uv(v[head])
    if not head.all():
        uv[~head] = neck_uv(v[~head])
    return uv
