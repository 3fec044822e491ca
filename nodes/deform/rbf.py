"""The ``deform.rbf`` node: paper Eq. 3, the matched units bent toward the sketches.

For each key frame and each lock, the unit ``match.find`` chose is taken from the
database. For a sketched lock, the angle discrepancies between the sketch and the
unit's projection at the matched frame, one per segment, are spread along the lock by
Gaussian RBFs of width ``r`` (Eq. 3 in angle space). The correction is realised in 3D
without changing any segment's length: each segment turns about the key camera's ray
through its start point (the view axis there) by the angle that moves its projection
by the correction. Those rotation angles are solved at the unit's first and last
frames (and at the matched frame, so the key frame follows the sketch) and
interpolated linearly over the unit's other frames; the boundary lines ride with their
links. Unsketched locks keep the unit they follow, unbent.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import MotionDB
from hairgraph.types.sketch import DeformedUnits, MatchResult, Sketches, wrap_angle

from ._bend import bend, projected_angles, solve_phi
from ._rbf import rbf_correction


def interpolate_phi(solved: dict[int, np.ndarray], n_frames: int) -> np.ndarray:
    """{frame: (B, L) phi} at a few frames -> (F, B, L) float64, linear in between."""
    fs = sorted(solved)
    arr = np.stack([solved[f] for f in fs])  # (n, B, L)
    out = np.empty((n_frames,) + arr.shape[1:])
    for f in range(n_frames):
        i = int(np.clip(np.searchsorted(fs, f, side="right") - 1, 0, len(fs) - 1))
        if fs[i] == f or i == len(fs) - 1:
            out[f] = arr[i]
        else:
            t = (f - fs[i]) / (fs[i + 1] - fs[i])
            out[f] = (1 - t) * arr[i] + t * arr[i + 1]
    return out


def deform_key(db: MotionDB, sketch, seq, frm, sketched, r: float, smoothing: float):
    """One key frame's deformed unit.

    seq, frm: (K,) int64 chosen unit and frame per lock; sketched: (K,) bool
    returns: points (F, K, L+1, 3) float64, boundary (F, K, L+1, 2, 3) float64,
        angle offsets (K, L) float64
    """
    S, F, K, P, _ = db.points.shape
    L = P - 1
    cam = sketch.camera
    pts = np.asarray(db.points[seq, :, np.arange(K)], np.float64)  # (K, F, P, 3)
    bnd = np.asarray(db.boundary[seq, :, np.arange(K)], np.float64)  # (K, F, P, 2, 3)
    offsets = np.zeros((K, L))
    out_p = pts.transpose(1, 0, 2, 3).copy()
    out_b = bnd.transpose(1, 0, 2, 3, 4).copy()
    ks = np.flatnonzero(sketched)
    if len(ks) == 0:
        return out_p, out_b, offsets
    row = {int(k): j for j, k in enumerate(sketch.lock_index.tolist())}
    target = np.stack([sketch.angles()[row[int(k)]] for k in ks])  # (B, L)
    fkey = frm[ks]
    key_pts = pts[ks, fkey]  # (B, P, 3)
    delta = wrap_angle(target - projected_angles(key_pts, cam))
    corr = rbf_correction(delta, r, smoothing)  # (B, L): Eq. 3 at the segments
    offsets[ks] = corr
    # Solve the rotations at the first, matched and last frames of each lock's unit.
    solved_at = {}
    for f in sorted({0, F - 1}):
        solved_at[f] = solve_phi(pts[ks, f], projected_angles(pts[ks, f], cam) + corr, cam)
    phi_key = solve_phi(key_pts, projected_angles(key_pts, cam) + corr, cam)
    phi = np.empty((F, len(ks), L))
    for b in range(len(ks)):  # each lock has its own matched frame
        knots = {f: v[b : b + 1] for f, v in solved_at.items()}
        knots[int(fkey[b])] = phi_key[b : b + 1]
        phi[:, b] = interpolate_phi(knots, F)[:, 0]
    for f in range(F):
        p2, b2 = bend(pts[ks, f], phi[f], cam, bnd[ks, f])
        out_p[f, ks] = p2
        out_b[f, ks] = b2
    return out_p, out_b, offsets


@node("deform.rbf", version=1, category="Deform")
class DeformRBF:
    """Paper Eq. 3: bend each key frame's matched unit toward its sketch, lengths kept.

    Output DeformedUnits arrays: points (M, F, K, L+1, 3) float64, boundary
    (M, F, K, L+1, 2, 3) float64, head_pose (M, F, 4, 4) float64, angle_offsets (M, K, L).
    """

    db = In(MotionDB, doc="the motion database")
    sketches = In(Sketches, doc="the key sketches")
    matches = In(MatchResult, doc="match.find's choices")
    r = Param(0.15, min=1e-3, max=10.0, scale="log", doc="RBF width, as a fraction of the lock's length")
    smoothing = Param(1e-6, min=0.0, max=10.0, doc="RBF regularisation: 0 interpolates the sketch exactly")
    units = Out(DeformedUnits, doc="one deformed unit per key frame")

    def compute(self, db, sketches, matches, *, r, smoothing, ctx):
        if not np.array_equal(matches.key_frames, sketches.frames):
            raise NodeInputError("matches: made from other sketches (key frames differ)")
        if tuple(matches.lock_ids) != tuple(db.lock_ids):
            raise NodeInputError("matches: made against another database (lock ids differ)")
        if int(matches.sequence.max(initial=0)) >= db.n_units:
            raise NodeInputError("matches: names units the database does not have (another database?)")
        M = sketches.n_keys
        S, F, K, P, _ = db.points.shape
        pts = np.empty((M, F, K, P, 3))
        bnd = np.empty((M, F, K, P, 2, 3))
        head = np.empty((M, F, 4, 4))
        offs = np.empty((M, K, P - 1))
        for m, sk in enumerate(sketches.sketches):
            ctx.progress(m / M, f"key frame {sk.frame}")
            pts[m], bnd[m], offs[m] = deform_key(
                db, sk, matches.sequence[m], matches.frame[m], matches.sketched[m], r, smoothing
            )
            lead = int(sk.lock_index[0])
            head[m] = db.head_pose[matches.sequence[m, lead]]
        ctx.progress(1.0)
        return {
            "units": DeformedUnits(
                key_frames=sketches.frames,
                points=pts,
                boundary=bnd,
                head_pose=head,
                key_offset=matches.frame.copy(),
                sequence=matches.sequence.copy(),
                angle_offsets=offs,
                lock_ids=tuple(db.lock_ids),
            )
        }
