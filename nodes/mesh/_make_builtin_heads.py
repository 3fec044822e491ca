"""Generate the built-in heads under ``assets/`` (run once; the PLY and PNG files are shipped).

This script owns how ``builtin:head`` and ``builtin:head2`` were made, so they can be
regenerated or restyled: a subdivided icosphere is deformed by smooth, positive
scalings and radial bumps (an ellipsoid cranium, a jaw that tapers to a small pointed
chin, a nose, ears). Every step maps the sphere one-to-one with a positive Jacobian,
so the result stays watertight, free of self-intersections and outward wound. Their
face textures (``HEAD_face.png``) are painted by ``_face_texture`` onto the shipped
meshes; by default only those are remade, since the hair layouts' roots sit on the
meshes (``--meshes`` remakes the geometry too).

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
    # (there is no neck); the front of the lower face drops into a chin.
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


def main(meshes: bool = False) -> None:
    import trimesh
    from PIL import Image

    from ._face_texture import paint_face

    ASSETS.mkdir(exist_ok=True)
    for style in ("head", "head2"):
        ply = ASSETS / f"{style}.ply"
        if meshes or not ply.is_file():
            v, f = make_head(style)
            mesh = trimesh.Trimesh(v, f, process=False)
            assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, style
            ply.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary", include_attributes=False))
        # Painted on the mesh as shipped (and as mesh.load_head reads it).
        shipped = trimesh.load(str(ply), process=False)
        tex = paint_face(np.asarray(shipped.vertices, dtype=np.float64), np.asarray(shipped.faces), style)
        Image.fromarray(tex).save(ASSETS / f"{style}_face.png", optimize=True)


if __name__ == "__main__":
    import sys

    main(meshes="--meshes" in sys.argv[1:])
