"""Arc-length resampling of drawn polylines: P drawn points (any spacing, duplicates
allowed) to n+1 points at equal arc-length steps from root to tip. Pure numpy."""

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
