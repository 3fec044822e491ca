"""Interpolating key cameras over a shot: position, target and field of view linearly
between consecutive keys (as the paper does), held before the first and after the last;
the up vector slerped between the keys' orthonormalised ups and re-orthogonalised to each
frame's view direction, falling back to the previous frame's up where that degenerates,
so the image never flips or rolls suddenly. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types import CameraTrack
from hairgraph.types.sketch import KeyCameras


def _slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(3,) unit a, b, (T,) t -> (T, 3) unit vectors along the short great circle."""
    dot = float(np.clip(a @ b, -1.0, 1.0))
    om = np.arccos(dot)
    if om < 1e-9:
        out = np.outer(1 - t, a) + np.outer(t, b)
    elif om > np.pi - 1e-6:  # opposite: turn about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        ang = t * np.pi
        out = np.outer(np.cos(ang), a) + np.outer(np.sin(ang), np.cross(axis, a))
    else:
        s = np.sin(om)
        out = np.outer(np.sin((1 - t) * om) / s, a) + np.outer(np.sin(t * om) / s, b)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def interpolate_track(keys: KeyCameras, frames: int, fps: float) -> CameraTrack:
    """The CameraTrack of a ``frames``-frame shot through ``keys`` (frames sorted)."""
    kf = keys.frames.astype(np.float64)
    t = np.arange(frames, dtype=np.float64)
    pos = np.stack([np.asarray(c.position, np.float64) for c in keys.cameras])
    tgt = np.stack([np.asarray(c.target, np.float64) for c in keys.cameras])
    fov = np.array([c.fov_deg for c in keys.cameras], np.float64)
    ups = np.stack([c.basis()[1] * -1.0 for c in keys.cameras])  # orthonormal "up" = -down

    positions = np.stack([np.interp(t, kf, pos[:, i]) for i in range(3)], axis=1)
    targets = np.stack([np.interp(t, kf, tgt[:, i]) for i in range(3)], axis=1)
    fovs = np.interp(t, kf, fov)

    up = np.empty((frames, 3))
    seg = np.clip(np.searchsorted(kf, t, side="right") - 1, 0, max(len(kf) - 2, 0))
    for i in range(max(len(kf) - 1, 1)):
        sel = seg == i
        if len(kf) == 1:
            up[:] = ups[0]
            break
        tau = np.clip((t[sel] - kf[i]) / (kf[i + 1] - kf[i]), 0.0, 1.0)
        up[sel] = _slerp(ups[i], ups[i + 1], tau)
    fwd = targets - positions
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-300)
    prev = up[0]
    for j in range(frames):  # orthogonalise; keep the previous up where this one degenerates
        u = up[j] - (up[j] @ fwd[j]) * fwd[j]
        n = np.linalg.norm(u)
        if n < 1e-6:
            u = prev - (prev @ fwd[j]) * fwd[j]
            n = np.linalg.norm(u)
        up[j] = u / n
        prev = up[j]
    c0 = keys.cameras[0]
    return CameraTrack(positions, targets, up, fovs, int(c0.width), int(c0.height), float(fps))
