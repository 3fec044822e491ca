"""Small vector helpers over numpy's trailing axis, faster than numpy's general forms.

This module owns ``cross``: the per-link chain code, the transition's blends and the
locks' frames take cross products of many short (..., 3) arrays, where ``np.cross``'s
axis handling costs several times its arithmetic.
"""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (..., 3) float64 arrays (broadcast) -> (..., 3) float64, with its
    arithmetic (the same bits) but without its axis handling, which costs more than the
    products (8 times as fast on a shot's (120, 31, 16, 3) segment arrays; half the time of the
    simulation reference's small per-link ones)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    np.multiply(a1, b2, out=out[..., 0])
    out[..., 0] -= a2 * b1
    np.multiply(a2, b0, out=out[..., 1])
    out[..., 1] -= a0 * b2
    np.multiply(a0, b1, out=out[..., 2])
    out[..., 2] -= a1 * b0
    return out
