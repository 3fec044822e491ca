"""Generate the built-in heads under ``nodes/mesh/assets/`` (run once; the PLY and PNG files are shipped).

This script owns how ``builtin:head`` and ``builtin:head2`` were made, so they can be
regenerated or restyled. Each PLY holds two closed parts: the head (its vertices and
faces first), a subdivided icosphere deformed by smooth, positive scalings and radial
bumps (an ellipsoid cranium, a jaw that tapers to a small pointed chin, a nose, ears;
every step maps the sphere one-to-one with a positive Jacobian, so it stays watertight,
free of self-intersections and outward wound), then the neck, a tapered tube with domed
ends whose top is buried under the jaw (the union of the two parts is the solid the hair
keeps out of). Their face textures (``HEAD_face.png``) are painted here (``paint_face``:
eyes with pupils and highlights, brows, a small mouth, blush, ear hints on a flat skin
colour; the toon renderer does the shading) into the UV map mesh.load_head gives the
built-in heads (``hairgraph_nodes.mesh._builtin_uv``), by rasterising every triangle in
UV space and colouring each texel from the 3D point it maps to, so the face lands exactly
where the renderer's UV interpolation puts it. By default the head part is kept exactly
as shipped, since the hair layouts' roots sit on it, and the neck and the textures are
remade (``--meshes`` remakes the head's geometry too); ``--out`` writes into another
folder (tests/test_generators.py checks the shipped files are reproduced).

    .venv/bin/python tools/make_builtin_heads.py [--meshes] [--out FOLDER]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hairgraph_nodes.mesh._builtin_uv import NECK_PATCH, face_uv, head_part

# The shipped assets of a checkout (this script's results, and the head parts it keeps).
ASSETS = Path(__file__).resolve().parents[1] / "nodes" / "mesh" / "assets"


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _bump(d: np.ndarray, centre, width: float) -> np.ndarray:
    """(V,) Gaussian of the angle between unit directions d (V, 3) and ``centre``."""
    c = np.asarray(centre, dtype=np.float64)
    c = c / np.linalg.norm(c)
    ang = np.arccos(np.clip(d @ c, -1.0, 1.0))
    return np.exp(-0.5 * (ang / width) ** 2)


def make_head(style: str, subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A stylised head in head space (metres, +y up, +z out of the face).

    style: "head" (the main character: long oval, pointed chin) or "head2" (rounder
        and wider, a softer chin, bigger ears)
    returns: vertices (V, 3) float64 centred on their bounding box, faces (T, 3) int64
    """
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    d = np.asarray(sphere.vertices, dtype=np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    faces = np.asarray(sphere.faces, dtype=np.int64)

    if style == "head":
        axes = np.array([0.082, 0.102, 0.095])
        jaw_narrow, chin_drop, back_in = 0.50, 0.030, 0.30
        nose, ear, ear_w = 0.010, 0.011, 0.16
    elif style == "head2":
        axes = np.array([0.100, 0.098, 0.097])
        jaw_narrow, chin_drop, back_in = 0.28, 0.012, 0.22
        nose, ear, ear_w = 0.006, 0.016, 0.20
    else:
        raise ValueError(f"unknown head style {style!r}")

    # Radial bumps first (on the sphere, so they stay star-shaped): nose and ears.
    r = 1.0 + nose / axes[2] * _bump(d, (0.0, -0.22, 1.0), 0.11)
    for side in (-1.0, 1.0):
        r = r + ear / axes[0] * _bump(d, (side, -0.12, -0.08), ear_w)
    p = d * r[:, None] * axes

    # The jaw: below the cheekbones the face narrows and the back of the head pulls in
    # (the neck is a part of its own, see make_neck); the front of the lower face drops
    # into a chin.
    h = d[:, 1]
    lower = _smoothstep(0.05, -0.95, h)
    p[:, 0] *= 1.0 - jaw_narrow * lower**1.5
    back = d[:, 2] < 0
    p[back, 2] *= 1.0 - back_in * lower[back]
    front = np.clip(d[:, 2], 0.0, 1.0)
    p[:, 1] -= chin_drop * lower**2 * front**2
    p[:, 2] += 0.4 * chin_drop * lower**2 * front**3

    lo, hi = p.min(axis=0), p.max(axis=0)
    p -= 0.5 * (lo + hi)
    return p, faces


# Neck of each built-in head, metres in head space (the head centred on its bounding
# box): the elliptic section's half width and depth under the jaw, its centre's z, the
# top (buried in the head) and bottom (below every shipped camera's frame), how much it
# widens to the bottom, the flare toward the shoulders and how far the bottom leans back.
NECK_STYLES = {
    "head": {"rx": 0.038, "rz": 0.034, "z": -0.012, "top": -0.040, "bottom": -0.32, "taper": 0.10, "flare": 0.60},
    "head2": {"rx": 0.048, "rz": 0.042, "z": -0.010, "top": -0.040, "bottom": -0.32, "taper": 0.10, "flare": 0.55},
}
NECK_LEAN = 0.12  # dz / dy of the neck's axis: the head sits a little forward of the shoulders
NECK_FLARE_START = -0.15  # m: where the neck starts to widen toward the shoulders (above the frame's bottom)


def make_neck(style: str, around: int = 48, ring_step: float = 0.006) -> tuple[np.ndarray, np.ndarray]:
    """The neck of a built-in head: a closed, smooth, slightly tapered tube with domed ends.

    Its top dome lies inside the head (under the jaw, where the head's cross-section
    holds the whole neck section), so the union of the two closed parts has no gap; the
    bottom flares a little toward the shoulders and closes with a dome below the frame.
    style: a NECK_STYLES key; around: vertices per ring; ring_step: metres between rings
    returns: vertices (V, 3) float64 in the head's space, faces (T, 3) int64 (outward,
        counter-clockwise seen from outside), indices into these vertices
    """
    s = NECK_STYLES[style]
    top, bottom = s["top"], s["bottom"]
    n_body = int(np.ceil((top - bottom) / ring_step)) + 1
    y_body = np.linspace(top, bottom, n_body)
    t = (top - y_body) / (top - bottom)
    grow = (1.0 + s["taper"] * t) * (1.0 + s["flare"] * _smoothstep(NECK_FLARE_START, bottom, y_body) ** 1.5)
    # Domes: quarter ellipses of the end sections, 8 rings each, poles excluded.
    a = np.linspace(0.0, 0.5 * np.pi, 9)[1:-1]
    top_h, bot_h = 0.6 * s["rz"], 0.5 * s["rz"] * grow[-1]
    y_rings = np.concatenate([top + top_h * np.cos(a), y_body, bottom - bot_h * np.cos(a[::-1])])
    scale = np.concatenate([np.sin(a), grow, grow[-1] * np.sin(a[::-1])])
    zc = s["z"] + NECK_LEAN * (y_rings - top)
    phi = np.arange(around) * (2.0 * np.pi / around)  # 0: the front (+z), toward +x
    rings = np.stack(
        [
            (s["rx"] * scale)[:, None] * np.sin(phi)[None],
            np.broadcast_to(y_rings[:, None], (len(y_rings), around)),
            zc[:, None] + (s["rz"] * scale)[:, None] * np.cos(phi)[None],
        ],
        axis=-1,
    ).reshape(-1, 3)
    n_r = len(y_rings)
    y_poles = np.array([top + top_h, bottom - bot_h])
    poles = np.stack([np.zeros(2), y_poles, s["z"] + NECK_LEAN * (y_poles - top)], axis=1)
    v = np.concatenate([rings, poles])
    i_top, i_bot = n_r * around, n_r * around + 1
    j = np.arange(around)
    j1 = (j + 1) % around
    faces = []
    # Each triangle lists its corners so that (b - a) x (c - a) points out of the tube and
    # its domes (main checks the volume's sign).
    faces.append(np.stack([np.full(around, i_top), j, j1], axis=1))
    for r in range(n_r - 1):
        a0, b0 = r * around + j, r * around + j1
        a1, b1 = a0 + around, b0 + around
        faces.append(np.stack([a0, a1, b0], axis=1))
        faces.append(np.stack([b0, a1, b1], axis=1))
    last = (n_r - 1) * around
    faces.append(np.stack([np.full(around, i_bot), last + j1, last + j], axis=1))
    f = np.concatenate(faces).astype(np.int64)
    return v, f


# ---------------------------------------------------------------------------- the painted faces

SKIN = (255, 226, 206)
# Feature placement per built-in head, metres in head space (the head is centred on
# its bounding box): the bangs cover the forehead, so the eyes sit at about y = 0.
FACE_STYLES = {
    "head": {"eye_x": 0.031, "eye_y": -0.002, "mouth_y": -0.060, "iris": (92, 60, 150)},
    "head2": {"eye_x": 0.037, "eye_y": -0.004, "mouth_y": -0.058, "iris": (40, 120, 110)},
}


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
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])  # (np.cross of 2D vectors is deprecated)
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


def _check_closed(v: np.ndarray, f: np.ndarray, what: str) -> None:
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, what


def main(out_dir: Path = ASSETS, meshes: bool = False) -> None:
    """Write ``STYLE.ply`` and ``STYLE_face.png`` of both built-in heads into ``out_dir``."""
    import trimesh
    from PIL import Image

    from hairgraph_nodes.common.surface_queries import winding_numbers

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for style in ("head", "head2"):
        shipped_ply = ASSETS / f"{style}.ply"
        if meshes or not shipped_ply.is_file():
            hv, hf = make_head(style)
        else:
            # The head part exactly as shipped (float32 in the file, so it round-trips
            # bit for bit): the hair layouts' roots sit on it.
            old = trimesh.load(str(shipped_ply), process=False)
            ov, of = np.asarray(old.vertices, dtype=np.float64), np.asarray(old.faces, dtype=np.int64)
            keep = head_part(of, len(ov))
            n_head = int(keep.sum())
            assert keep[:n_head].all(), "the head part must be the file's first vertices"
            hv, hf = ov[:n_head], of[keep[of[:, 0]]]
        nv, nf = make_neck(style)
        _check_closed(hv, hf, f"{style}: head")
        _check_closed(nv, nf, f"{style}: neck")
        # The neck's top dome is buried in the head: the union shows no gap at the jaw.
        buried = nv[:, 1] >= NECK_STYLES[style]["top"]
        assert (winding_numbers(hv, hf, nv[buried]) > 0.5).all(), f"{style}: the neck's top pokes out of the head"
        v = np.concatenate([hv, nv])
        f = np.concatenate([hf, nf + len(hv)])
        mesh = trimesh.Trimesh(v, f, process=False)
        ply = out_dir / f"{style}.ply"
        ply.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary", include_attributes=False))
        # Painted on the mesh as shipped (and as mesh.load_head reads it).
        shipped = trimesh.load(str(ply), process=False)
        tex = paint_face(np.asarray(shipped.vertices, dtype=np.float64), np.asarray(shipped.faces), style)
        Image.fromarray(tex).save(out_dir / f"{style}_face.png", optimize=True)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="Generate the built-in heads: PLY meshes and painted faces.")
    ap.add_argument("--meshes", action="store_true", help="remake the heads' geometry too")
    ap.add_argument("--out", type=Path, default=ASSETS, help=f"folder to write into (default: {ASSETS})")
    a = ap.parse_args()
    main(a.out, meshes=a.meshes)
