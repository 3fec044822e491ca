"""Length-preserving bends in image-angle space: each segment of a centerline rotated
about the camera ray through its (already moved) start point, so its projected angle
turns by a chosen amount while its 3D length is untouched; the lock's later points are
re-chained from the rotated segments and the boundary points ride with their link.
Vectorised over any number of centerlines. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types import Camera
from hairgraph.types.sketch import segment_angles, wrap_angle

from ..camera._pinhole import project, view_rays


def rotate(v: np.ndarray, axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Rodrigues: (B, 3) vectors about (B, 3) unit axes by (B,) radians."""
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    return v * c + np.cross(axis, v) * s + axis * (axis * v).sum(1, keepdims=True) * (1.0 - c)


def bend(points: np.ndarray, phi: np.ndarray, cam: Camera, boundary: np.ndarray | None = None):
    """Rotate segment j of each centerline by phi[:, j] about the camera ray through its
    moved start point.

    points: (B, L+1, 3) float64; phi: (B, L) float64 radians (positive turns the image
    angle atan2(dv, du) up, i.e. clockwise on screen); boundary: (B, L+1, 2, 3) or None
    returns: (points', boundary') of the same shapes (boundary' None if not given)
    """
    B, P, _ = points.shape
    out = np.empty_like(points, dtype=np.float64)
    out[:, 0] = points[:, 0]
    seg = np.diff(points.astype(np.float64), axis=1)
    bout = None if boundary is None else np.empty(boundary.shape, np.float64)
    for j in range(P - 1):
        axis = view_rays(out[:, j], cam)
        d = rotate(seg[:, j], axis, phi[:, j])
        out[:, j + 1] = out[:, j] + d
        if boundary is not None:
            for side in range(2):
                o = boundary[:, j, side] - points[:, j]
                bout[:, j, side] = out[:, j] + rotate(o, axis, phi[:, j])
    if boundary is not None:
        axis = view_rays(out[:, P - 2], cam)
        for side in range(2):
            o = boundary[:, P - 1, side] - points[:, P - 1]
            bout[:, P - 1, side] = out[:, P - 1] + rotate(o, axis, phi[:, P - 2])
    return out, bout


def solve_phi(points: np.ndarray, target: np.ndarray, cam: Camera, iterations: int = 8) -> np.ndarray:
    """Rotation angles that give each segment the target projected angle.

    points: (B, L+1, 3) float64; target: (B, L) float64 target image angles (rad)
    returns: phi (B, L) float64, solved segment by segment (each about the ray through
        the moved start point) by fixed-point iteration phi += wrap(target - angle);
        the rate d(angle)/d(phi) is 1 on the optical axis and within cos(off-axis angle)
        of it elsewhere, so a few iterations converge to round-off. A segment seen end-on
        (its image shorter than 1e-9 of its length) keeps phi = 0.
    """
    B, P, _ = points.shape
    seg = np.diff(points.astype(np.float64), axis=1)
    phi = np.zeros((B, P - 1))
    start = points[:, 0].astype(np.float64)
    for j in range(P - 1):
        axis = view_rays(start, cam)
        uv0, _ = project(start, cam)
        length = np.linalg.norm(seg[:, j], axis=1)
        p = np.zeros(B)
        for _ in range(iterations):
            q = start + rotate(seg[:, j], axis, p)
            uv1, _ = project(q, cam)
            d = uv1 - uv0
            ok = np.linalg.norm(d, axis=1) > 1e-9 * np.maximum(length, 1e-300)
            ang = np.arctan2(d[:, 1], d[:, 0])
            p = np.where(ok, p + wrap_angle(target[:, j] - ang), p)
        phi[:, j] = p
        start = start + rotate(seg[:, j], axis, p)
    return phi


def projected_angles(points: np.ndarray, cam: Camera) -> np.ndarray:
    """(..., L+1, 3) world centerlines -> (..., L) float64 image segment angles."""
    uv, _ = project(points, cam)
    return segment_angles(uv)
