"""Closed lock meshes from boundary lines (paper section 6), pure numpy over whole shots.

The paper gives a lock its thickness from the two boundary lines: at each point the
centre of the two boundary points, the vector from that centre to the right boundary,
the root-to-tip direction averaged from both boundaries, and their cross product
scaled by a thickness (that frame is ``common.lock_frames``). Here it sweeps an
elliptical cross-section (half axes: the centre-to-boundary distance across, the
tapered thickness in depth) from the root to the last-but-one point, and a cone closes
the lock at the tip, a fan at the root. Every lock of every frame shares one topology,
so one vectorised pass builds a shot.
"""

from __future__ import annotations

import numpy as np

from ..common.lock_frames import lock_frames, unit_vectors

MIN_HALF_WIDTH = 2e-4  # m: floors that keep rings from collapsing into degenerate triangles
MIN_HALF_DEPTH = 1e-4  # m


def ring_topology(n_rings: int, sides: int) -> np.ndarray:
    """(2 * sides * n_rings, 3) int32 faces of a swept tube closed by a root fan and a
    tip cone; vertices numbered as ``ThicknessMeshes`` says; counter-clockwise seen
    from outside for rings laid out by ``lock_meshes``."""
    m = np.arange(sides)
    m1 = (m + 1) % sides
    r = np.arange(n_rings - 1)[:, None]
    a, b = r * sides + m, r * sides + m1  # ring r
    c, d = a + sides, b + sides  # ring r + 1
    side = np.concatenate([np.stack([a, c, b], -1), np.stack([b, c, d], -1)], axis=1).reshape(-1, 3)
    root, apex = n_rings * sides, n_rings * sides + 1
    last = (n_rings - 1) * sides
    root_fan = np.stack([np.full(sides, root), m, m1], -1)
    tip_cone = np.stack([np.full(sides, apex), last + m1, last + m], -1)
    return np.concatenate([side, root_fan, tip_cone]).astype(np.int32)


def lock_meshes(
    boundary: np.ndarray,
    points: np.ndarray,
    thickness: np.ndarray,
    *,
    scale: float = 1.0,
    tip_ratio: float = 0.3,
    sides: int = 8,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed elliptical-section meshes of every lock of every frame.

    boundary: (T, K, N, 2, 3) float, N = L + 1 points per boundary, world space
    points: (T, K, N, 3) float, centerlines (only a fallback direction)
    thickness: (K,) float, metres, each lock's half depth at the root before ``scale``
    scale: multiplies ``thickness``; tip_ratio: half depth at the tip / at the root
    sides: vertices per ring (>= 3)
    returns vertices (T, K, V, 3) float32, normals (T, K, V, 3) float32 (unit, outward),
        faces (F, 3) int32; V = (N - 1) * sides + 2, F = 2 * sides * (N - 1)
    """
    b = np.asarray(boundary, dtype=np.float64)
    n_pts = b.shape[-3]
    if n_pts < 2:
        raise ValueError(f"a lock needs at least 2 points, got {n_pts}")
    centre, across, half_w, along, depth = lock_frames(b, points)
    # Arc length along the centres, 0 at the root, 1 at the tip: the taper's parameter.
    seg = np.linalg.norm(np.diff(centre, axis=-2), axis=-1)
    arc = np.concatenate([np.zeros(seg.shape[:-1] + (1,)), np.cumsum(seg, axis=-1)], axis=-1)
    s = arc / np.maximum(arc[..., -1:], 1e-12)
    th = np.asarray(thickness, dtype=np.float64).reshape((1,) * (b.ndim - 4) + (-1, 1))
    half_d = np.maximum(scale * th * (1.0 - (1.0 - tip_ratio) * s), MIN_HALF_DEPTH)
    half_w = np.maximum(half_w, MIN_HALF_WIDTH)

    rings = n_pts - 1  # the last point is the tip apex
    ang = 2.0 * np.pi * np.arange(sides) / sides
    cos, sin = np.cos(ang), np.sin(ang)
    aw, ad = half_w[..., :rings, None], half_d[..., :rings, None]
    u, v = across[..., :rings, None, :], depth[..., :rings, None, :]
    ring_pts = centre[..., :rings, None, :] + (aw * cos)[..., None] * u + (ad * sin)[..., None] * v
    # Ellipse normals: the gradient of (x/a)^2 + (y/b)^2 in the cross-section's plane.
    ring_nrm, _ = unit_vectors((cos / aw)[..., None] * u + (sin / ad)[..., None] * v)
    lead = b.shape[:-3]
    verts = np.concatenate(
        [ring_pts.reshape(lead + (rings * sides, 3)), centre[..., :1, :], centre[..., -1:, :]], axis=-2
    )
    nrms = np.concatenate(
        [ring_nrm.reshape(lead + (rings * sides, 3)), -along[..., :1, :], along[..., -1:, :]], axis=-2
    )
    return verts.astype(np.float32), nrms.astype(np.float32), ring_topology(rings, sides)
