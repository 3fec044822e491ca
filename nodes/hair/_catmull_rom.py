"""Catmull-Rom splines through control points, vectorised numpy (paper section 3).

This module owns the curve every lock line is made of: the centerline and both
boundary lines are Catmull-Rom splines through the animator's control points. The
default is the *centripetal* parameterisation (``alpha = 0.5``, Yuksel, Schaefer and
Keyser 2011), which unlike the uniform one (``alpha = 0``) never forms a cusp or a
loop inside a segment, so a spiky cartoon lock with unevenly spaced control points
does not curl back on itself. Evaluation uses the Barry-Goldman pyramid, which works
for any ``alpha`` and is vectorised over every evaluation point at once. It also owns
arc-length resampling: dense samples, cumulative chord length, and its inversion.
"""

from __future__ import annotations

import numpy as np

__all__ = ["arc_length_table", "catmull_rom", "catmull_rom_dense", "sample_at_fraction"]


def _padded(points: np.ndarray) -> np.ndarray:
    """(N, D) control points -> (N+2, D) with a phantom point reflected at each end.

    Reflection (P[-1] = 2 P0 - P1) makes the end tangents point along the first and
    last chords, so a two-point lock is a straight segment and the ends do not hook.
    """
    first = 2.0 * points[0] - points[1]
    last = 2.0 * points[-1] - points[-2]
    return np.concatenate([first[None], points, last[None]], axis=0)


def catmull_rom(points: np.ndarray, u: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Evaluate the Catmull-Rom spline through ``points`` at global parameters ``u``.

    points: (N, D) float64, N >= 2 control points; the curve passes through each one
    u: (M,) float64 in [0, N-1]; the integer part picks the segment (from points[i] to
        points[i+1]), the fraction is the position in it (0 at points[i], 1 at points[i+1])
    alpha: 0 uniform, 0.5 centripetal (default), 1 chordal
    returns: (M, D) float64
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] < 2:
        raise ValueError(f"points must be (N>=2, D), got shape {p.shape}")
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    n_seg = p.shape[0] - 1
    u = np.clip(u, 0.0, float(n_seg))
    seg = np.minimum(np.floor(u).astype(np.int64), n_seg - 1)
    f = (u - seg)[:, None]
    q = _padded(p)
    p0, p1, p2, p3 = q[seg], q[seg + 1], q[seg + 2], q[seg + 3]

    # Knot intervals |P_{i+1} - P_i|^alpha; a tiny floor keeps coincident points
    # (which callers should refuse anyway) from dividing by zero.
    scale = max(float(np.ptp(p, axis=0).max()), 1.0e-12)
    eps = (1.0e-12 * scale) ** alpha if alpha > 0 else 1.0

    def interval(a, b):
        return np.maximum(np.linalg.norm(b - a, axis=1) ** alpha, eps)[:, None]

    t0 = np.zeros_like(f)
    t1 = t0 + interval(p0, p1)
    t2 = t1 + interval(p1, p2)
    t3 = t2 + interval(p2, p3)
    t = t1 + f * (t2 - t1)

    # Barry-Goldman: three linear interpolations, then two, then one.
    a1 = ((t1 - t) * p0 + (t - t0) * p1) / (t1 - t0)
    a2 = ((t2 - t) * p1 + (t - t1) * p2) / (t2 - t1)
    a3 = ((t3 - t) * p2 + (t - t2) * p3) / (t3 - t2)
    b1 = ((t2 - t) * a1 + (t - t0) * a2) / (t2 - t0)
    b2 = ((t3 - t) * a2 + (t - t1) * a3) / (t3 - t1)
    return ((t2 - t) * b1 + (t - t1) * b2) / (t2 - t1)


def catmull_rom_dense(points: np.ndarray, per_segment: int = 64, alpha: float = 0.5) -> np.ndarray:
    """Sample the spline densely: ``per_segment`` samples per segment, ends included.

    points: (N, D) float64
    returns: ((N-1) * per_segment + 1, D) float64, the first row is points[0] and the
        last is points[-1]
    """
    n_seg = np.asarray(points).shape[0] - 1
    u = np.linspace(0.0, float(n_seg), n_seg * per_segment + 1)
    return catmull_rom(points, u, alpha)


def arc_length_table(samples: np.ndarray) -> np.ndarray:
    """Cumulative chord length along a dense polyline.

    samples: (M, D) float64
    returns: (M,) float64, 0 at the first sample, the polyline's length at the last
    """
    seg = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def sample_at_fraction(samples: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at given fractions of the arc length of a dense polyline.

    samples: (M, D) float64, a dense polyline (e.g. from ``catmull_rom_dense``)
    fractions: (J,) float64 in [0, 1], normalised arc-length positions
    returns: (J, D) float64; fraction 0 gives samples[0], 1 gives samples[-1]
    """
    s = arc_length_table(samples)
    total = s[-1]
    target = np.clip(np.asarray(fractions, dtype=np.float64), 0.0, 1.0) * total
    # Arc-length inversion: the segment holding each target length, then linear inside it.
    idx = np.clip(np.searchsorted(s, target, side="right") - 1, 0, len(s) - 2)
    span = s[idx + 1] - s[idx]
    w = np.where(span > 0, (target - s[idx]) / np.where(span > 0, span, 1.0), 0.0)
    return samples[idx] + w[:, None] * (samples[idx + 1] - samples[idx])
