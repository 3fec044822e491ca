"""Generate the built-in heads under ``assets/`` (run once; the PLY and PNG files are shipped).

This script owns how ``builtin:head`` and ``builtin:head2`` were made, so they can be
regenerated or restyled. Each PLY holds two closed parts: the head (its vertices and
faces first), a subdivided icosphere deformed by smooth, positive scalings and radial
bumps (an ellipsoid cranium, a jaw that tapers to a small pointed chin, a nose, ears;
every step maps the sphere one-to-one with a positive Jacobian, so it stays watertight,
free of self-intersections and outward wound), then the neck, a tapered tube with domed
ends whose top is buried under the jaw (the union of the two parts is the solid the hair
keeps out of). Their face textures (``HEAD_face.png``) are painted by ``_face_texture``
onto the shipped meshes. By default the head part is kept exactly as shipped, since the
hair layouts' roots sit on it, and the neck and the textures are remade (``--meshes``
remakes the head's geometry too).

    .venv/bin/python -m hairgraph_nodes.mesh._make_builtin_heads [--meshes]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ASSETS = Path(__file__).resolve().parent / "assets"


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


def _check_closed(v: np.ndarray, f: np.ndarray, what: str) -> None:
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, what


def main(meshes: bool = False) -> None:
    import trimesh
    from PIL import Image

    from ._face_texture import head_part, paint_face
    from ._surface import winding_numbers

    ASSETS.mkdir(exist_ok=True)
    for style in ("head", "head2"):
        ply = ASSETS / f"{style}.ply"
        if meshes or not ply.is_file():
            hv, hf = make_head(style)
        else:
            # The head part exactly as shipped (float32 in the file, so it round-trips
            # bit for bit): the hair layouts' roots sit on it.
            old = trimesh.load(str(ply), process=False)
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
        ply.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary", include_attributes=False))
        # Painted on the mesh as shipped (and as mesh.load_head reads it).
        shipped = trimesh.load(str(ply), process=False)
        tex = paint_face(np.asarray(shipped.vertices, dtype=np.float64), np.asarray(shipped.faces), style)
        Image.fromarray(tex).save(ASSETS / f"{style}_face.png", optimize=True)


if __name__ == "__main__":
    import sys

    main(meshes="--meshes" in sys.argv[1:])
