"""Paper Eq. 4 and blending centerlines in angle space.

S(t) = 1/2 (1 + (1 + c)(2t - 1) / (|2t - 1| + c)) runs from S(0) = 0 through
S(1/2) = 1/2 to S(1) = 1; a large c makes it nearly linear, a small c nearly a step.
Two poses of a lock are blended segment by segment: the segment directions turn along
their great circle by S (slerp), the segment lengths are interpolated (equal for two
units of one hair model, so they stay fixed), the root is interpolated, and the
boundary offsets turn with their link. Head poses blend by rotation slerp and
translation lerp. Pure numpy (scipy for the head rotations).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..common.vectors import cross


def transition_s(t, c: float):
    """Paper Eq. 4 at t in [0, 1] (arrays broadcast); float64."""
    x = 2.0 * np.asarray(t, np.float64) - 1.0
    return 0.5 * (1.0 + (1.0 + c) * x / (np.abs(x) + c))


def slerp_dirs(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit vectors a, b (..., 3), weights w (...) -> (..., 3) unit vectors on the short arc."""
    dot = np.clip((a * b).sum(-1), -1.0, 1.0)
    om = np.arccos(dot)
    # anti-parallel: any axis orthogonal to a
    perp = cross(a, np.array([1.0, 0.0, 0.0]))
    bad = np.linalg.norm(perp, axis=-1) < 1e-6
    perp = np.where(bad[..., None], cross(a, np.array([0.0, 1.0, 0.0])), perp)
    perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
    b_eff = np.where((om > np.pi - 1e-7)[..., None], cross(perp, a), b)  # 90 deg step, then the formula
    om = np.where(om > np.pi - 1e-7, np.pi / 2, om)
    w_eff = np.where(np.arccos(dot) > np.pi - 1e-7, 2.0 * w, w)
    s = np.sin(om)
    small = s < 1e-9
    s = np.where(small, 1.0, s)
    ca = np.where(small, 1.0 - w_eff, np.sin((1.0 - w_eff) * om) / s)
    cb = np.where(small, w_eff, np.sin(w_eff * om) / s)
    out = ca[..., None] * a + cb[..., None] * b_eff
    return out / np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-300)


def _min_rotate(v: np.ndarray, frm: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Rotate v (..., 3) by the smallest rotation taking unit ``frm`` onto unit ``to``."""
    axis = cross(frm, to)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = (frm * to).sum(-1, keepdims=True)
    k = axis / np.maximum(s, 1e-300)
    rot = v * c + cross(k, v) * s + k * (k * v).sum(-1, keepdims=True) * (1.0 - c)
    return np.where(s > 1e-12, rot, v)


def blend_poses(pa, pb, ba, bb, w):
    """Blend two poses of each lock in angle space.

    pa, pb: (..., L+1, 3) centerlines; ba, bb: (..., L+1, 2, 3) boundary points;
    w: (...) weights (0: a, 1: b)
    returns: points (..., L+1, 3) float64 and boundary (..., L+1, 2, 3) float64;
        segment j's length is (1-w) |a_j| + w |b_j|
    """
    pa, pb = np.asarray(pa, np.float64), np.asarray(pb, np.float64)
    w = np.asarray(w, np.float64)
    da, db = np.diff(pa, axis=-2), np.diff(pb, axis=-2)
    la, lb = np.linalg.norm(da, axis=-1), np.linalg.norm(db, axis=-1)
    ua, ub = da / np.maximum(la, 1e-300)[..., None], db / np.maximum(lb, 1e-300)[..., None]
    wl = w[..., None]
    u = slerp_dirs(ua, ub, np.broadcast_to(wl, la.shape))
    length = (1.0 - wl) * la + wl * lb
    root = (1.0 - w[..., None]) * pa[..., 0, :] + w[..., None] * pb[..., 0, :]
    pts = np.concatenate([root[..., None, :], root[..., None, :] + np.cumsum(u * length[..., None], axis=-2)], axis=-2)
    # boundary offsets turn with their link: point j with link min(j, L-1)
    link = np.minimum(np.arange(pa.shape[-2]), pa.shape[-2] - 2)
    oa = np.asarray(ba, np.float64) - pa[..., None, :]
    ob = np.asarray(bb, np.float64) - pb[..., None, :]
    ra = _min_rotate(oa, ua[..., link, None, :], u[..., link, None, :])
    rb = _min_rotate(ob, ub[..., link, None, :], u[..., link, None, :])
    w2 = w[..., None, None, None]
    bnd = pts[..., None, :] + (1.0 - w2) * ra + w2 * rb
    return pts, bnd


def blend_frames(pa, ba, pb, bb, w, frames):
    """Poses a (T, K, L+1, 3) centerlines and (T, K, L+1, 2, 3) boundaries, the shot
    frames ``frames`` ((N,) int) blended toward b (pb, bb: those N frames only) by w
    ((N,) weights) with ``blend_poses``; every other frame is a's pose exactly (float64),
    not as a blend with weight 0 would rebuild it. -> (points, boundary) float64."""
    pts, bnd = np.array(pa, dtype=np.float64), np.array(ba, dtype=np.float64)
    if len(frames):
        weights = np.broadcast_to(np.asarray(w, np.float64)[:, None], (len(frames), pts.shape[1]))
        pts[frames], bnd[frames] = blend_poses(pts[frames], pb, bnd[frames], bb, weights)
    return pts, bnd


def blend_head(ha: np.ndarray, hb: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(T, 4, 4) rigid transforms a, b and (T,) weights -> (T, 4, 4) float64."""
    ha, hb = np.asarray(ha, np.float64), np.asarray(hb, np.float64)
    out = np.tile(np.eye(4), (len(w), 1, 1))
    ra, rb = Rotation.from_matrix(ha[:, :3, :3]), Rotation.from_matrix(hb[:, :3, :3])
    rel = (ra.inv() * rb).as_rotvec()
    out[:, :3, :3] = (ra * Rotation.from_rotvec(rel * w[:, None])).as_matrix()
    out[:, :3, 3] = (1.0 - w[:, None]) * ha[:, :3, 3] + w[:, None] * hb[:, :3, 3]
    return out
