"""The built-in heads' painted faces: their UV map and the procedural face texture.

This module owns how ``builtin:head`` and ``builtin:head2`` get a face without touching
their geometry: ``face_uv`` maps each vertex to the texture from its direction about the
head's centre, and ``paint_face`` bakes the face (eyes with pupils and highlights,
brows, a small mouth, blush, ear hints on a flat skin colour: the toon renderer does the
shading) into that map, so ``assets/head_face.png`` and ``assets/head2_face.png`` can be
regenerated with ``python -m hairgraph_nodes.mesh._make_builtin_heads``.

The map is an azimuthal projection about the bottom of the head (-y): the azimuth runs
around the disc (0 = +z, the face; widened in front so the face gets most of the disc's
rim-to-centre band), the angle from -y runs from the centre to the rim (the crown). A
closed surface cannot be mapped to the plane without a seam, and per-vertex UVs cannot
hold one without splitting vertices (the built-in meshes stay watertight and unchanged):
the map's one singular point is the crown, under the hair, where the one or two
triangles around it show a smear of the texture. The texture is painted by rasterising
every triangle in UV space and colouring each texel from the 3D point it maps to, so the
face lands exactly where the renderer's UV interpolation puts it. The neck, a second
closed part of each built-in mesh (``head_part`` tells the parts apart), maps into a
square of plain skin in a corner of the texture outside the disc (``NECK_PATCH``): it
is shaded by the renderer's bands alone.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FACE_STYLES", "NECK_PATCH", "builtin_uv", "face_uv", "head_part", "neck_uv", "paint_face", "rasterize"]

# Piecewise-linear radius in the disc against the angle from -y (degrees): little room
# under the jaw and on the crown, most for the band that holds the face.
_RHO_KNOTS = (np.array([0.0, 40.0, 135.0, 180.0]), np.array([0.0, 0.12, 0.9, 1.0]))
_AZIMUTH_WIDEN = 0.75  # psi = phi + a sin(phi): 1 + a times the angle in front, monotone for a < 1
_DISC = 0.48  # disc radius in UV units (a margin for the texture's filtering)
# The neck's square in UV units (u0, v0, side): the lower-left corner, at least 0.1 from
# the disc (no face texel, nor its filtering, reaches it).
NECK_PATCH = (0.015, 0.015, 0.07)

SKIN = (255, 226, 206)
# Feature placement per built-in head, metres in head space (the head is centred on
# its bounding box): the bangs cover the forehead, so the eyes sit at about y = 0.
FACE_STYLES = {
    "head": {"eye_x": 0.031, "eye_y": -0.002, "mouth_y": -0.060, "iris": (92, 60, 150)},
    "head2": {"eye_x": 0.037, "eye_y": -0.004, "mouth_y": -0.058, "iris": (40, 120, 110)},
}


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


def rasterize(
    tri: np.ndarray, values: np.ndarray, width: int, height: int, depth=None
) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise 2D triangles, interpolating per-corner values at the pixel centres.

    tri: (T, 3, 2) float64 pixel coordinates (x right, y down; pixel (i, j) is centred at
        (i + 0.5, j + 0.5)); values: (T, 3, K) float64
    depth: (T, 3) float64 or None; with it the nearest (smallest) wins, else later
        triangles overwrite earlier ones
    returns: (height, width, K) float64 and a (height, width) bool mask of covered pixels
    """
    k = values.shape[2]
    out = np.zeros((height, width, k))
    zbuf = np.full((height, width), np.inf)
    mask = np.zeros((height, width), dtype=bool)
    for t in range(len(tri)):
        p = tri[t]
        x0, y0 = np.floor(p.min(axis=0) - 0.5).astype(int)
        x1, y1 = np.ceil(p.max(axis=0) + 0.5).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
        if x0 >= x1 or y0 >= y1:
            continue
        xs, ys = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
        e1, e2 = p[1] - p[0], p[2] - p[0]
        den = e1[0] * e2[1] - e1[1] * e2[0]
        if abs(den) < 1e-12:
            continue
        qx, qy = xs - p[0, 0], ys - p[0, 1]
        b1 = (qx * e2[1] - qy * e2[0]) / den
        b2 = (e1[0] * qy - e1[1] * qx) / den
        b0 = 1.0 - b1 - b2
        eps = -1e-3
        inside = (b0 >= eps) & (b1 >= eps) & (b2 >= eps)
        if depth is not None:
            z = b0 * depth[t, 0] + b1 * depth[t, 1] + b2 * depth[t, 2]
            inside &= z < zbuf[y0:y1, x0:x1]
            zbuf[y0:y1, x0:x1] = np.where(inside, z, zbuf[y0:y1, x0:x1])
        val = b0[..., None] * values[t, 0] + b1[..., None] * values[t, 1] + b2[..., None] * values[t, 2]
        sub = out[y0:y1, x0:x1]
        sub[inside] = val[inside]
        mask[y0:y1, x0:x1] |= inside
    return out, mask


def _ellipse(x, y, cx, cy, rx, ry):
    """Signed distance-like value (metres, negative inside) to an axis-aligned ellipse."""
    r = np.sqrt(((x - cx) / rx) ** 2 + ((y - cy) / ry) ** 2)
    return (r - 1.0) * min(rx, ry)


def _cover(sd, soft=0.00035):
    """Anti-aliased coverage in [0, 1] of a signed distance (negative inside)."""
    return np.clip(0.5 - sd / soft, 0.0, 1.0)


def _over(rgb, colour, alpha):
    a = np.asarray(alpha, dtype=np.float64)[..., None]
    return rgb * (1.0 - a) + np.asarray(colour, dtype=np.float64) * a


def _face_colours(points: np.ndarray, centre: np.ndarray, half: np.ndarray, style: dict) -> np.ndarray:
    """(N, 3) float64 sRGB 0..255 of the painted face at surface points (N, 3)."""
    p = points - centre
    x, y = p[:, 0], p[:, 1]
    d = p / half
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    front = np.clip((d[:, 2] - 0.15) / 0.2, 0.0, 1.0)  # features only on the front
    rgb = np.tile(np.asarray(SKIN, dtype=np.float64), (len(p), 1))

    # Ears: a "C" of darker skin on each side bump, open towards the back, and a
    # softer inner fold.
    for side in (-1.0, 1.0):
        c = np.array([side, -0.12, -0.08])
        c /= np.linalg.norm(c)
        ang = np.arccos(np.clip(d @ c, -1.0, 1.0))
        back = (d[:, 2] - c[2]) / np.maximum(ang, 1e-9)  # -1 at the ear's back edge, +1 front: the C opens forwards
        ring = np.maximum(np.abs(ang - 0.085) - 0.010, (back - 0.35) * 0.05)
        rgb = _over(rgb, (232, 160, 140), 0.85 * _cover(ring * 0.1, 0.0004))
        fold = np.maximum(np.abs(ang - 0.045) - 0.007, (back + 0.1) * 0.05)
        rgb = _over(rgb, (240, 185, 165), 0.7 * _cover(fold * 0.1, 0.0006))

    ex, ey = style["eye_x"], style["eye_y"]
    for s in (-1.0, 1.0):
        cx = s * ex
        # Blush: soft pink ovals under the outer corners of the eyes.
        bl = _ellipse(x, y, cx * 1.3, ey - 0.027, 0.011, 0.0055)
        rgb = _over(rgb, (250, 150, 160), 0.55 * front * np.clip(-bl / 0.004, 0.0, 1.0))
        # Brows: short thin arcs (mostly under the bangs).
        bx = (x - cx) * s
        by = ey + 0.027 + 0.004 * (1 - (bx / 0.011) ** 2) - 0.001 * bx / 0.011
        brow = np.maximum(np.abs(y - by) - 0.0011 * (1.0 - 0.4 * bx / 0.011), np.abs(bx) - 0.011)
        rgb = _over(rgb, (110, 70, 55), front * _cover(brow))
        # The eye: white, a tall iris with a darker top, pupil, two highlights, lashes.
        white = _ellipse(x, y, cx, ey, 0.0115, 0.0125)
        rgb = _over(rgb, (255, 255, 255), front * _cover(white))
        iris = np.maximum(_ellipse(x, y, cx + s * 0.0005, ey - 0.001, 0.0082, 0.0112), white)
        t = np.clip((y - (ey - 0.012)) / 0.024, 0.0, 1.0)[:, None]
        iris_col = np.asarray(style["iris"], dtype=np.float64)
        col = iris_col * (1.15 - 0.6 * t) + 20.0 * (1 - t)
        a = front * _cover(iris)
        rgb = rgb * (1 - a[:, None]) + np.clip(col, 0, 255) * a[:, None]
        ring = np.maximum(np.abs(iris + 0.0004) - 0.0004, white)
        rgb = _over(rgb, iris_col * 0.45, front * _cover(ring))
        pupil = _ellipse(x, y, cx + s * 0.0005, ey - 0.0005, 0.0038, 0.0058)
        rgb = _over(rgb, (25, 15, 35), front * _cover(pupil))
        hl = _ellipse(x, y, cx - 0.0032, ey + 0.0042, 0.0027, 0.0027)
        rgb = _over(rgb, (255, 255, 255), front * _cover(hl))
        hl2 = _ellipse(x, y, cx + 0.0035, ey - 0.0052, 0.0013, 0.0013)
        rgb = _over(rgb, (255, 255, 255), 0.9 * front * _cover(hl2))
        # Upper lash line: a thick arc over the top of the eye, winged at the outer end.
        r_out = _ellipse(x, y, cx, ey - 0.0005, 0.0135, 0.0138)
        r_in = _ellipse(x, y, cx, ey - 0.0015, 0.0118, 0.0118)
        upper = np.maximum(np.maximum(r_out, -r_in), -(y - (ey + 0.0035 - 0.004 * s * (x - cx) / 0.012)))
        rgb = _over(rgb, (40, 25, 30), front * _cover(upper))
        wing = _ellipse((x - cx) * s, y, 0.0128, ey + 0.0045, 0.0032, 0.0016)
        rgb = _over(rgb, (40, 25, 30), front * _cover(wing))
        # Lower lash: a short thin stroke under the outer half.
        lower = np.maximum(np.abs(_ellipse(x, y, cx, ey, 0.0115, 0.0125)) - 0.0004, -(y - (ey - 0.012)) + 0.0)
        lower = np.maximum(lower, -((x - cx) * s - 0.004))
        rgb = _over(rgb, (70, 45, 45), 0.8 * front * _cover(lower))

    # Nose: a small shadow tick.
    nose = _ellipse(x, y, 0.0015, style["eye_y"] - 0.030, 0.0016, 0.0010)
    rgb = _over(rgb, (228, 170, 150), 0.8 * front * _cover(nose))
    # Mouth: a small smile, with a hint of an open lower lip.
    my = style["mouth_y"]
    curve = my + 40.0 * x**2
    mouth = np.maximum(np.abs(y - curve) - 0.00085 * (1.0 - (x / 0.0085) ** 2), np.abs(x) - 0.0085)
    rgb = _over(rgb, (150, 60, 60), front * _cover(mouth))
    lip = _ellipse(x, y, 0.0, my - 0.0008, 0.0045, 0.0022)
    lip = np.maximum(lip, -(y - (curve - 0.0004)) * -1.0)
    rgb = _over(rgb, (215, 110, 110), 0.9 * front * _cover(np.maximum(lip, y - curve)))
    return rgb


def paint_face(vertices: np.ndarray, faces: np.ndarray, style: str, size: int = 512) -> np.ndarray:
    """Bake the face texture of a built-in head in ``builtin_uv``'s map.

    vertices: (V, 3) float64 head space; faces: (T, 3) int64 (the head part, and a neck
        part or none); style: a FACE_STYLES key
    returns: (size, size, 3) uint8 sRGB, row 0 at the top (v = 1)
    """
    from scipy import ndimage

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    # The face is painted from the head part alone (as face_uv maps it, by its own
    # bounding box); the neck's patch is filled after.
    head = head_part(f, len(v))
    remap = np.cumsum(head) - 1
    f = remap[f[head[f[:, 0]]]]
    v = v[head]
    uv = face_uv(v)
    pix = np.stack([uv[:, 0] * size, (1.0 - uv[:, 1]) * size], axis=1)
    tri = pix[f]
    # The triangles around the crown span the disc: draw the biggest first so every
    # ordinary triangle overwrites them.
    area = 0.5 * np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    order = np.argsort(-area, kind="stable")
    pos, mask = rasterize(tri[order], v[f[order]], size, size)
    # Texels outside every triangle take their nearest painted neighbour (for filtering).
    _, (iy, ix) = ndimage.distance_transform_edt(~mask, return_indices=True)
    pos = pos[iy, ix]
    lo, hi = v.min(axis=0), v.max(axis=0)
    rgb = _face_colours(pos.reshape(-1, 3), 0.5 * (lo + hi), 0.5 * (hi - lo), FACE_STYLES[style])
    rgb = rgb.reshape(size, size, 3)
    # The neck's patch, and a texel around it for the filtering: plain skin.
    u0, v0, side = NECK_PATCH
    c0, c1 = int(np.floor(u0 * size)) - 1, int(np.ceil((u0 + side) * size)) + 1
    r0, r1 = int(np.floor((1.0 - v0 - side) * size)) - 1, int(np.ceil((1.0 - v0) * size)) + 1
    rgb[max(r0, 0) : r1, max(c0, 0) : c1] = SKIN
    return np.clip(np.round(rgb), 0, 255).astype(np.uint8)
