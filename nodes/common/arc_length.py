"""Arc-length resampling of 2D polylines, the one way strokes and projected locks are compared.

This module owns how a drawn stroke (sketch.load: P drawn points, any spacing, duplicates
allowed, to n+1 points at equal arc-length steps from root to tip) and a lock projected
into a key camera (match.project, deform.rbf: vectorised over any leading axes) are
resampled, so that matching and deformation measure segment angles at the same
arc-length positions on both. Pure numpy.
"""

from __future__ import annotations

import numpy as np


def resample_polyline(points: np.ndarray, n_segments: int) -> np.ndarray:
    """(P, 2) float polyline -> (n_segments+1, 2) float64 at equal arc length.

    Raises ValueError for fewer than 2 distinct points.
    """
    p = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    p = p[keep]
    if len(p) < 2:
        raise ValueError("fewer than 2 distinct points")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n_segments + 1)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)


def polyline_lengths(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, P, 2) float polylines -> segment lengths (N, P-1) and the arc length at each
    point (N, P), in the polylines' float type."""
    d = poly[:, 1:, :] - poly[:, :-1, :]
    seg = np.sqrt((d * d).sum(-1))
    return seg, np.concatenate([np.zeros((len(poly), 1), seg.dtype), np.cumsum(seg, -1)], -1)


LOOP_ABOVE = 1 << 16  # (polylines x targets x points) above which the segments are counted per point


def points_at_arc_length(poly: np.ndarray, s: np.ndarray, lengths=None) -> np.ndarray:
    """Points at arc lengths ``s`` along polylines, linearly between their points.

    poly: (N, P, 2) float, s: (N, Q) float in [0, each polyline's length] -> (N, Q, 2);
    lengths: ``polyline_lengths(poly)`` when known (the fits ask thousands of times).
    Gathers go through flat indices, which cost numpy far less than take_along_axis.
    """
    seg, cum = polyline_lengths(poly) if lengths is None else lengths
    N, P = cum.shape
    if N * P * s.shape[1] > LOOP_ABOVE:
        # counted a point at a time: the same counts without an (N, Q, P) temporary,
        # 2.4 times as fast for a database's locks (match.project)
        count = np.zeros(s.shape, np.int64)
        for j in range(P):
            count += cum[:, j : j + 1] <= s
    else:  # a fit's few locks: one numpy call, not P
        count = (cum[:, None, :] <= s[:, :, None]).sum(-1)
    i = np.clip(count - 1, 0, P - 2)  # segment containing each s
    row = np.arange(N)[:, None]
    at = row * P + i  # flat index of each segment's first point in (N, P)
    c0 = cum.reshape(-1)[at]
    sl = seg.reshape(-1)[row * (P - 1) + i]
    w = np.where(sl > 0, (s - c0) / np.where(sl > 0, sl, 1), 0.0)[..., None]
    pts = poly.reshape(-1, 2)
    return (1 - w) * pts[at] + w * pts[at + 1]


def resample_equal_arc(uv: np.ndarray) -> np.ndarray:
    """(..., P, 2) float polylines -> (..., P, 2) the same polylines resampled at P points of
    equal image arc length (as sketch.load resamples strokes), so a projected lock and a
    stroke are compared at the same arc-length positions even where perspective makes the
    projected links unequal."""
    P = uv.shape[-2]
    flat = uv.reshape(-1, P, 2)
    seg, cum = polyline_lengths(flat)
    t = cum[:, -1:] * (np.arange(P, dtype=seg.dtype) / (P - 1))  # (N, P) targets
    return points_at_arc_length(flat, t, (seg, cum)).reshape(uv.shape)
