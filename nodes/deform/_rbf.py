"""Paper Eq. 3 in angle space: Gaussian radial basis functions along a lock.

Centres sit at the L segments' normalised arc positions x_i = (i + 1/2) / L; the
weights w solve (Phi + lambda I) w = delta for the sketch-minus-database angle
discrepancies delta_i, Phi_ij = exp(-((x_i - x_j) / r)^2), and the correction at any
position x is sum_i w_i exp(-((x - x_i) / r)^2). With a small lambda the correction
reproduces every discrepancy at the centres; a larger lambda smooths a noisy sketch.
"""

from __future__ import annotations

import numpy as np


def centres(n_segments: int) -> np.ndarray:
    """(L,) float64 normalised arc positions of the segment midpoints."""
    return (np.arange(n_segments) + 0.5) / n_segments


def gaussian(x: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    """(len(x), len(c)) float64 kernel matrix exp(-((x - c) / r)^2)."""
    return np.exp(-(((np.asarray(x)[:, None] - np.asarray(c)[None, :]) / r) ** 2))


def rbf_weights(delta: np.ndarray, r: float, smoothing: float) -> np.ndarray:
    """(..., L) discrepancies -> (..., L) float64 weights of Eq. 3."""
    L = delta.shape[-1]
    c = centres(L)
    phi = gaussian(c, c, r) + smoothing * np.eye(L)
    return np.linalg.solve(phi, np.asarray(delta, np.float64)[..., :, None])[..., 0]


def rbf_correction(delta: np.ndarray, r: float, smoothing: float, x: np.ndarray | None = None) -> np.ndarray:
    """Eq. 3's correction at positions x (default: the centres): (..., len(x)) float64."""
    L = delta.shape[-1]
    c = centres(L)
    w = rbf_weights(delta, r, smoothing)
    return w @ gaussian(c if x is None else x, c, r).T
