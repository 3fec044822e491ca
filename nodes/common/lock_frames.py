"""The paper's per-point frame of a lock from its two boundary lines (section 6), pure numpy.

This module owns ``lock_frames``: at each point of a lock the centre of its two boundary
points, the unit vector from that centre to the right boundary (across the lock), the
root-to-tip direction averaged from both boundaries (along) and their cross product
(depth, the direction a lock's thickness is laid along). render.thickness sweeps its
closed lock meshes along this frame and export.usd writes its curves' widths and
normals from it, so the exported ribbons face the way the rendered locks do.
"""

from __future__ import annotations

import numpy as np

from .vectors import cross


def unit_vectors(v: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3) vectors made unit length, and (...,) bool where they were long enough."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = n[..., 0] > eps
    return v / np.where(n > eps, n, 1.0), ok


def _tangents(lines: np.ndarray) -> np.ndarray:
    """(..., N, 3) polylines -> (..., N, 3) unnormalised tangents: central differences,
    one-sided at the ends."""
    t = np.empty_like(lines)
    t[..., 1:-1, :] = lines[..., 2:, :] - lines[..., :-2, :]
    t[..., 0, :] = lines[..., 1, :] - lines[..., 0, :]
    t[..., -1, :] = lines[..., -1, :] - lines[..., -2, :]
    return t


def lock_frames(boundary: np.ndarray, points: np.ndarray | None = None):
    """The paper's per-point frame of each lock.

    boundary: (..., N, 2, 3) float, left [..., 0, :] and right [..., 1, :] boundary points
    points: (..., N, 3) float centerline, a fallback direction where the boundaries have none
    returns centre (..., N, 3), across (..., N, 3) unit centre->right boundary made
        perpendicular to the direction, half_width (..., N) its length, along (..., N, 3)
        unit root-to-tip direction averaged from both boundaries, depth (..., N, 3) unit
        across x along (the direction the thickness is laid along); float64
    """
    b = np.asarray(boundary, dtype=np.float64)
    centre = 0.5 * (b[..., 0, :] + b[..., 1, :])
    t_left, ok_l = unit_vectors(_tangents(b[..., 0, :]))
    t_right, ok_r = unit_vectors(_tangents(b[..., 1, :]))
    along, ok = unit_vectors(t_left * ok_l[..., None] + t_right * ok_r[..., None])
    for fallback in (centre, points):
        if fallback is None or ok.all():
            continue
        f, f_ok = unit_vectors(_tangents(np.asarray(fallback, dtype=np.float64)))
        along = np.where((~ok & f_ok)[..., None], f, along)
        ok |= f_ok
    along = np.where(ok[..., None], along, [0.0, -1.0, 0.0])

    w = b[..., 1, :] - centre
    w = w - (w * along).sum(-1, keepdims=True) * along
    across, w_ok = unit_vectors(w, 1e-9)
    if not w_ok.all():
        # No width here (a pointed tip): carry the nearest good ``across`` of the lock,
        # else any direction perpendicular to ``along``.
        axis = np.where(np.abs(along[..., :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
        spare, _ = unit_vectors(cross(along, axis))
        n = across.shape[-2]
        idx = np.where(w_ok, np.arange(n), -1)
        fwd = np.maximum.accumulate(idx, axis=-1)  # last good index at or before j
        bwd = np.flip(np.maximum.accumulate(np.flip(np.where(w_ok, n - 1 - np.arange(n), -1), -1), axis=-1), -1)
        bwd = np.where(bwd >= 0, n - 1 - bwd, -1)  # first good index at or after j
        near = np.where(fwd >= 0, fwd, bwd)
        carried = np.take_along_axis(across, np.maximum(near, 0)[..., None], axis=-2)
        carried = carried - (carried * along).sum(-1, keepdims=True) * along
        carried, c_ok = unit_vectors(carried, 1e-9)
        fill = np.where((c_ok & (near >= 0))[..., None], carried, spare)
        across = np.where(w_ok[..., None], across, fill)
    half_width = np.linalg.norm(b[..., 1, :] - b[..., 0, :], axis=-1) * 0.5
    depth = cross(across, along)
    return centre, across, half_width, along, depth
