"""The ``deform.rbf`` node: paper Eq. 3, the matched units bent onto the sketches.

For each key frame and each lock, the unit ``match.find`` chose is taken from the
database. Every lock's unit is first re-attached to the shot's head (the lead sketched
lock's unit's head pose, each frame onto the head of the shot time it plays at:
``common.unit_heads``): its motion relative to its own unit's head is kept, so roots
stay on the scalp whatever unit and frame each lock matched. For a sketched lock, the discrepancies
between the sketch's segment angles and the matched pose's, both in Eq. 1's measure
(the projected polyline resampled at equal image arc length, as strokes are), are
spread along the lock by Gaussian RBFs of width ``r`` (Eq. 3); the corrected angles,
with the stroke's own image spacing, started at the lock's projected root, are then
realised exactly in 3D by ``_fit.fit_to_stroke``: segment by segment along the camera
rays, every segment's length kept, the lock outside the head and in sight of the
camera (a warning names the key frame and lock where no direction allows that); a
stroke longer than the lock can look from the camera is followed along the drawn line
as far as the lock reaches (``long_strokes`` "follow": the lock lies where it was drawn,
its tip short of the stroke's end) or scaled down about the root ("scale": its whole
shape, Eq. 1's measure, at a place nothing was drawn), with a warning. The
turn each segment took at the key frame is applied to the same segment over the
unit's other frames, so the unit's motion plays around the sketched pose. Finally no
centerline point is left inside the colliders (``keep_outside``). Unsketched locks
keep the unit they follow, unbent.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import MotionDB
from hairgraph.types.sketch import DeformedUnits, MatchResult, Sketches, segment_angles, wrap_angle

from ..common.arc_length import resample_equal_arc
from ..common.colliders import keep_poses_outside, pose_clearance
from ..common.digest import digest
from ..common.key_spans import keys_shown
from ..common.unit_heads import attached_heads, shot_head_track
from ._fit import SHORTEN, HeadFrame, apply_segment_rotations, fit_to_stroke, segment_rotations
from ._rbf import rbf_correction


def reattach(points: np.ndarray, boundary: np.ndarray, own: np.ndarray, shot: np.ndarray):
    """Move each lock's poses from its own unit's head onto the shot's head.

    points: (K, F, P, 3), boundary: (K, F, P, 2, 3) float64 world; own: (K, F, 4, 4) each
    lock's unit head pose; shot: (K, F, 4, 4) the shot's head each lock's frame rides on
    (``common.unit_heads.attached_heads``)
    returns: points, boundary, the same shapes: shot @ own^-1 applied per lock and frame
    """
    same = np.all(np.abs(own - shot) < 1e-7, axis=(1, 2, 3))
    if np.all(same):
        return points, boundary
    T = np.einsum("kfij,kfjl->kfil", shot, np.linalg.inv(own))  # (K, F, 4, 4)
    R, t = T[..., :3, :3], T[..., :3, 3]
    p2 = np.einsum("kfij,kfpj->kfpi", R, points) + t[:, :, None]
    b2 = np.einsum("kfij,kfpsj->kfpsi", R, boundary) + t[:, :, None, None]
    keep = same[:, None, None, None]
    return np.where(keep, points, p2), np.where(keep[..., None], boundary, b2)


def key_head_track(db: MotionDB, seq, frm, lead: int) -> np.ndarray:
    """The shot's head over a key frame's unit (``common.unit_heads.shot_head_track`` of
    the lead lock's unit): what its locks are re-attached to and the transition shows.
    seq, frm: (K,) int64 chosen unit and frame per lock -> (F, 4, 4) float64"""
    return shot_head_track(db.head_pose[seq[lead]], frm, lead)


def eq1_angles(points: np.ndarray, cam) -> np.ndarray:
    """(..., P, 3) world centerlines -> (..., P-1) float64 segment angles in Eq. 1's
    measure: the projection resampled at equal image arc length."""
    uv, _ = cam.project(points)
    return segment_angles(resample_equal_arc(uv))


def deform_key(
    db: MotionDB, sketch, seq, frm, sketched, r: float, smoothing: float, lead: int, long_strokes: str = "follow"
):
    """One key frame's deformed unit.

    seq, frm: (K,) int64 chosen unit and frame per lock; sketched: (K,) bool; lead: the
    lock whose unit's head pose is the shot's; long_strokes: how a stroke longer than its
    lock can look is shortened (``_fit.SHORTEN``)
    returns: points (F, K, L+1, 3) float64, boundary (F, K, L+1, 2, 3) float64, angle
        offsets (K, L) float64, and the locks whose stroke could not be followed as
        drawn (a list of (lock index, why) for the warnings)
    """
    return deform_keys(db, [(sketch, seq, frm, sketched, lead)], r, smoothing, long_strokes)[0]


def deform_keys(db: MotionDB, keys: list, r: float, smoothing: float, long_strokes: str = "follow") -> list:
    """Several key frames' deformed units (``deform_key`` of each), their strokes fitted
    together wherever key frames share a camera.

    keys: (sketch, seq, frm, sketched, lead) per key frame, as ``deform_key`` takes them
    returns: ``deform_key``'s result per key frame, in order

    The fit (``fit_to_stroke``) is vectorised over locks and each lock's fit is its own
    (the same bits alone or with others; tests/nodes/deform/test_rbf.py), and it costs
    numpy's call overhead more than arithmetic: the locks of every key frame seen
    through one camera (a shot with one key camera: all of them) are fitted in one call.
    """
    preps = [_prepare_key(db, *key, r, smoothing) for key in keys]
    groups: dict[str, list[int]] = {}
    for m, prep in enumerate(preps):
        if prep["fit"] is not None:
            groups.setdefault(digest(prep["camera"]), []).append(m)
    fitted: dict[int, tuple] = {}
    for members in groups.values():
        parts = [preps[m]["fit"] for m in members]
        joined = [np.concatenate([part[i] for part in parts]) for i in range(4)]  # points, target, pose, clear
        frame = HeadFrame(joined[2], db.colliders)
        new_key, alpha, outside, visible = fit_to_stroke(
            joined[0], joined[1], preps[members[0]]["camera"], frame, joined[3], shorten=long_strokes
        )
        start = 0
        for m, part in zip(members, parts):
            stop = start + len(part[0])
            fitted[m] = (new_key[start:stop], alpha[start:stop], outside[start:stop], visible[start:stop])
            start = stop
    return [_finish_key(db, prep, fitted.get(m), long_strokes) for m, prep in enumerate(preps)]


def _prepare_key(db: MotionDB, sketch, seq, frm, sketched, lead: int, r: float, smoothing: float) -> dict:
    """A key frame up to its fit: the re-attached unit, Eq. 3's corrected angles and the
    target polylines; ``fit``: (key poses (B, P, 3), targets (B, P, 2), head poses
    (B, 4, 4), clearances (B, P)) of its B sketched locks, or None when none is sketched."""
    S, F, K, P, _ = db.points.shape
    L = P - 1
    cam = sketch.camera
    lk = np.arange(K)
    pts = np.asarray(db.points[seq, :, lk], np.float64)  # (K, F, P, 3)
    bnd = np.asarray(db.boundary[seq, :, lk], np.float64)  # (K, F, P, 2, 3)
    # every lock's frames onto the shot's head at the shot times they play at, so roots
    # stay on the scalp however the locks' matched frames differ
    shot_head = attached_heads(key_head_track(db, seq, frm, lead), frm)  # (K, F, 4, 4)
    pts, bnd = reattach(pts, bnd, np.asarray(db.head_pose[seq], np.float64), shot_head)
    clear = pose_clearance(db.clearance) if db.clearance is not None else np.zeros((K, P))
    prep = {"camera": cam, "pts": pts, "bnd": bnd, "shot_head": shot_head, "clear": clear}
    prep.update(offsets=np.zeros((K, L)), ks=np.flatnonzero(sketched), fit=None)
    ks = prep["ks"]
    if len(ks):
        row = {int(k): j for j, k in enumerate(sketch.lock_index.tolist())}
        stroke = np.stack([sketch.points[row[int(k)]] for k in ks])  # (B, P, 2) equal arc length
        fkey = frm[ks]
        key_pts = pts[ks, fkey]  # (B, P, 3)
        a_eq = eq1_angles(key_pts, cam)
        delta = wrap_angle(segment_angles(stroke) - a_eq)
        corr = rbf_correction(delta, r, smoothing)  # (B, L): Eq. 3 at the segments
        prep["offsets"][ks] = corr
        theta = a_eq + corr
        spacing = np.linalg.norm(np.diff(stroke, axis=1), axis=-1)  # (B, L) px
        root_uv, _ = cam.project(key_pts[:, 0])
        seg = spacing[..., None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        target = np.concatenate([root_uv[:, None], root_uv[:, None] + np.cumsum(seg, axis=1)], axis=1)
        prep.update(fkey=fkey, key_pts=key_pts, spacing=spacing)
        prep["fit"] = (key_pts, target, shot_head[ks, fkey], clear[ks])
    return prep


def _finish_key(db: MotionDB, prep: dict, fitted, long_strokes: str) -> tuple:
    """``deform_key``'s result from a prepared key frame and its locks' fit
    (``fit_to_stroke``'s four results, or None when no lock is sketched)."""
    pts, bnd, ks = prep["pts"], prep["bnd"], prep["ks"]
    K, F = pts.shape[:2]
    trouble = []
    if fitted is not None:
        new_key, alpha, outside, visible = fitted
        fkey, key_pts, spacing = prep["fkey"], prep["key_pts"], prep["spacing"]
        rot = segment_rotations(key_pts, new_key)  # (B, L, 3)
        p2, b2 = apply_segment_rotations(pts[ks], bnd[ks], rot[:, None])
        p2[np.arange(len(ks)), fkey] = new_key  # exactly the constructed pose at the key
        pts[ks], bnd[ks] = p2, recentre_boundary(p2, b2, fkey)
        for b in range(len(ks)):
            if not outside[b] or not visible[b]:
                why = "outside the head" if not outside[b] else "in front of the head"
                trouble.append(
                    (int(ks[b]), f"no 3D direction follows the stroke and stays {why}; the closest pose is used")
                )
            short = (1.0 - alpha[b]) * spacing[b].sum()  # px the tip falls short of the stroke's end
            if short >= 1.0:
                how = (
                    f"the lock follows the first {alpha[b] * 100:.0f}% of it"
                    if long_strokes == "follow"
                    else f"its shape is followed at {alpha[b] * 100:.0f}% of its length"
                )
                trouble.append(
                    (int(ks[b]), f"the stroke is {short:.0f} px longer than the lock can look from this camera: {how}")
                )
    if db.colliders is not None:
        pts, bnd = keep_poses_outside(pts, bnd, prep["shot_head"], db.colliders, prep["clear"][:, None])
    return pts.transpose(1, 0, 2, 3), bnd.transpose(1, 0, 2, 3, 4), prep["offsets"], trouble


def recentre_boundary(points: np.ndarray, boundary: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Boundary lines moved so their centre lies on the centerline at the key frame.

    The boundary lines follow the links through weak springs and lag behind them in
    motion, and the rendered lock is built around their centre: at a sketched key frame
    the drawn lock must be where the stroke is, so the lag is taken out there, and back in
    smoothly over the unit's other frames (weight (1 - |f - key| / F)^2).
    points: (B, F, P, 3), boundary: (B, F, P, 2, 3) float64, key: (B,) int64 -> boundary
    """
    F = points.shape[1]
    w = np.clip(1.0 - np.abs(np.arange(F)[None, :] - key[:, None]) / F, 0.0, 1.0) ** 2  # (B, F)
    lag = 0.5 * (boundary[..., 0, :] + boundary[..., 1, :]) - points  # (B, F, P, 3)
    return boundary - (w[..., None, None] * lag)[..., None, :]


def key_digest(shared: str, db: MotionDB, sketch, seq, frm, sketched, lead: int) -> str:
    """The digest of everything one key frame's ``deform_key`` reads: the shared part
    (colliders, clearance, r, smoothing), the chosen units' slices of the database, the
    sketch (strokes and camera) and the choices. seq, frm: (K,) int64; sketched: (K,) bool."""
    lk = np.arange(len(seq))
    return digest(
        shared,
        np.asarray(db.points[seq, :, lk]),
        np.asarray(db.boundary[seq, :, lk]),
        np.asarray(db.head_pose[seq]),
        sketch.camera,
        sketch.points,
        sketch.lock_index,
        seq,
        frm,
        sketched,
        int(lead),
        prefix=b"deform-key|",
    )


@node(
    "deform.rbf",
    version=6,
    category="Deform",
    frame_aware=True,
    # a graph saved before strokes too long were followed keeps them scaled, as computed then
    migrations={5: lambda p: {**p, "long_strokes": "scale"}},
)
class DeformRBF:
    """Paper Eq. 3: bend each key frame's matched unit onto its sketch, lengths kept, hair
    outside the head.

    Output DeformedUnits arrays: points (M, F, K, L+1, 3) float64, boundary
    (M, F, K, L+1, 2, 3) float64, head_pose (M, F, 4, 4) float64, angle_offsets (M, K, L).
    An evaluation of some shot frames only (the editor's viewed frame, ``run --frames``)
    fits just the key frames those frames are made from (``common.key_spans``, the
    transition's rule), bit for bit as in the whole shot; the other keys' points,
    boundary and angle offsets are NaN (their head poses and offsets, which come from the
    matches, are whole).
    """

    db = In(MotionDB, doc="the motion database")
    sketches = In(Sketches, doc="the key sketches")
    matches = In(MatchResult, doc="match.find's choices")
    r = Param(0.15, min=1e-3, max=10.0, scale="log", doc="RBF width, as a fraction of the lock's length")
    smoothing = Param(1e-6, min=0.0, max=10.0, doc="RBF regularisation: 0 interpolates the sketch exactly")
    long_strokes = Param(
        "follow",
        choices=SHORTEN,
        doc="a stroke longer than the lock can look: follow the drawn line as far as the lock reaches, "
        "or scale the stroke's shape down about the root",
    )
    units = Out(DeformedUnits, doc="one deformed unit per key frame")

    def compute(self, db, sketches, matches, *, r, smoothing, ctx, long_strokes="follow"):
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
        # Each key frame is a piece of its own, kept by the digest of what it is made of:
        # an edit of one sketch fits that key frame again, and the others are reused.
        shared = digest(
            db.colliders, db.clearance, float(r), float(smoothing), str(long_strokes), prefix=b"deform-shared|"
        )
        # a request for some shot frames needs only the key frames they are made from
        wanted = np.ones(M, bool) if ctx.frames is None else keys_shown(sketches.frames, ctx.frames)
        keys, digests, pieces = [], [], {}
        for m, sk in enumerate(sketches.sketches):
            lead = int(sk.lock_index[0])
            keys.append((sk, matches.sequence[m], matches.frame[m], matches.sketched[m], lead))
            digests.append(key_digest(shared, db, *keys[-1]))
            piece = ctx.lookup_piece(digests[-1]) if wanted[m] else None
            if piece is not None:
                pieces[m] = piece
        todo = [m for m in range(M) if wanted[m] and m not in pieces]
        if todo:
            ctx.progress(len(pieces) / M, f"fitting {len(todo)} key frame{'s' * (len(todo) > 1)}")
            for m, (points, boundary, offsets, trouble) in zip(
                todo, deform_keys(db, [keys[m] for m in todo], r, smoothing, long_strokes)
            ):
                pieces[m] = {"points": points, "boundary": boundary, "offsets": offsets, "trouble": trouble}
                ctx.store_piece(digests[m], pieces[m])
        for m, sk in enumerate(sketches.sketches):
            head[m] = key_head_track(db, matches.sequence[m], matches.frame[m], keys[m][4])
            if m not in pieces:  # a key frame no requested frame shows: not made
                pts[m], bnd[m], offs[m] = np.nan, np.nan, np.nan
                continue
            piece = pieces[m]
            pts[m], bnd[m], offs[m] = piece["points"], piece["boundary"], piece["offsets"]
            for k, why in piece["trouble"]:
                ctx.warn(f"key frame {sk.frame}, lock {db.lock_ids[k]!r}: {why}")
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
