"""Landing a lock on its stroke: the key pose built segment by segment through the camera.

This module owns the 3D construction behind ``deform.rbf``'s key frames. The target is
an image polyline with the stroke's segment angles (after Eq. 3's correction) and the
stroke's equal-arc-length spacing, started at the lock's projected root. Each segment
j, from the point already placed, must reach the camera ray through its target pixel:
the sphere of the segment's length about its start meets that ray in at most two
points, a near and a far one (the one-parameter family of 3D directions with the same
projected angle, cut down to those that also give the right image length). Where both
exist the one that stays outside the head (by the point's clearance), is not hidden
behind the head from the camera, and turns the segment least from the matched unit's
is taken. Where the ray is out of reach the segment points at the ray's closest point,
which keeps its image angle exactly but draws it shorter. A lock whose stroke is longer
than it can look is shortened in one of two ways (``shorten``), each the most the
construction reaches (``largest_reachable_fraction``): "follow" lays the lock along the
drawn line for as much of it as the lock reaches (the first fraction beta of the
stroke's length), so the lock lies where it was drawn and its tip ends short of the
stroke's; "scale" scales the stroke about the root (the image spacing times alpha < 1)
so that its whole shape, the quantity Eq. 1 measures, is kept, at a place nothing was
drawn. The segment lengths are never changed. Pure numpy, vectorised over locks.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types import Camera, Colliders
from hairgraph.types.sketch import segment_angles, wrap_angle

from ..common.arc_length import points_at_arc_length, polyline_lengths, resample_equal_arc
from ..common.colliders import push_onto_sphere
from ..common.vectors import cross

OCCLUSION_SAMPLES = 24
OCCLUDED_DEPTH = 5e-4  # m: a sight line this far inside the head is blocked
NEAR_POINT_GAP = 0.01  # m: the sight line's last centimetre is the lock's own neighbourhood
GUESS_BRACKET = 1.0 / 64.0  # a too-long stroke's first fan of fractions: its guess +- this fraction
SHORTEN = ("follow", "scale")  # how a too-long stroke is shortened (see the module's docstring)


def pixel_rays(uv: np.ndarray, cam: Camera) -> np.ndarray:
    """(..., 2) pixels -> (..., 3) float64 unit world directions from the camera centre."""
    b = cam.basis()
    f = cam.focal_pixels()
    x = (np.asarray(uv, np.float64)[..., 0] - 0.5 * cam.width) / f
    y = (np.asarray(uv, np.float64)[..., 1] - 0.5 * cam.height) / f
    d = b[2] + x[..., None] * b[0] + y[..., None] * b[1]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


class HeadFrame:
    """World <-> head space for B locks (each at its own frame), and the colliders there.

    pose: (B, 4, 4) float64 head transforms (head space -> world); colliders: Colliders or None
    """

    def __init__(self, pose: np.ndarray, colliders: Colliders | None):
        pose = np.asarray(pose, np.float64)
        self.R = pose[:, :3, :3]
        self.t = pose[:, :3, 3]
        self.colliders = colliders

    def subset(self, idx) -> HeadFrame:
        pose = np.zeros((len(idx), 4, 4))
        pose[:, :3, :3], pose[:, :3, 3], pose[:, 3, 3] = self.R[idx], self.t[idx], 1.0
        return HeadFrame(pose, self.colliders)

    def to_head(self, x: np.ndarray) -> np.ndarray:
        """(B, ..., 3) world -> (B, ..., 3) head space."""
        x = np.asarray(x, np.float64)
        flat = x.reshape(x.shape[0], -1, 3) - self.t[:, None]
        return np.einsum("bni,bij->bnj", flat, self.R).reshape(x.shape)

    def to_world(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, np.float64)
        flat = x.reshape(x.shape[0], -1, 3)
        return (np.einsum("bij,bnj->bni", self.R, flat) + self.t[:, None]).reshape(x.shape)

    def distance(self, x_world: np.ndarray) -> np.ndarray:
        """(B, ..., 3) world points -> (B, ...) float64 signed distance (+inf without colliders)."""
        if self.colliders is None:
            return np.full(np.shape(x_world)[:-1], np.inf)
        return self.colliders.distance(self.to_head(x_world))

    def occluded(self, eye: np.ndarray, x_world: np.ndarray) -> np.ndarray:
        """(B, 3) world points -> (B,) bool: the head blocks the sight line from ``eye``."""
        if self.colliders is None:
            return np.zeros(np.shape(x_world)[:-1], bool)
        v = np.asarray(x_world, np.float64) - eye
        dist = np.linalg.norm(v, axis=-1, keepdims=True)
        stop = np.maximum(dist - NEAR_POINT_GAP, 0.0) / np.maximum(dist, 1e-300)  # fraction of the way
        s = np.linspace(0.0, 1.0, OCCLUSION_SAMPLES)
        pts = eye + v[:, None, :] * (s[None, :, None] * stop[:, None, :])
        return np.any(self.distance(pts) < -OCCLUDED_DEPTH, axis=-1)


def _candidates(p, ray, eye, length):
    """Where a segment of ``length`` from p meets each ray: near, far and whether reached.

    p: (B, 3), ray: (B, 3) unit, eye: (3,), length: (B,) -> near, far (B, 3), reach (B,)
    """
    w = p - eye
    b = (ray * w).sum(-1)
    disc = b * b - (w * w).sum(-1) + length * length
    reach = (disc >= 0.0) & (b + np.sqrt(np.maximum(disc, 0.0)) > 0.0)
    root = np.sqrt(np.maximum(disc, 0.0))
    near = eye + np.maximum(b - root, 0.0)[:, None] * ray
    far = eye + (b + root)[:, None] * ray
    # out of reach: toward the foot of the perpendicular on the ray (the image angle is kept)
    foot = eye + b[:, None] * ray
    to = foot - p
    closest = p + to * (length / np.maximum(np.linalg.norm(to, axis=-1), 1e-300))[:, None]
    near = np.where(reach[:, None], near, closest)
    far = np.where(reach[:, None], far, closest)
    # a near root behind the camera is no candidate: use the far one twice
    near = np.where(((b - root) > 0.0)[:, None], near, far)
    return near, far, reach


def push_out(p: np.ndarray, parent: np.ndarray, length: np.ndarray, frame: HeadFrame, clear: np.ndarray):
    """World points on the spheres |x - parent| = length moved out of the colliders
    (``push_onto_sphere``, in head space). (B, 3) -> (B, 3) float64."""
    x = push_onto_sphere(frame.to_head(p), frame.to_head(parent), length, frame.colliders, clear)
    return frame.to_world(x)


def along_polyline(poly: np.ndarray, s: np.ndarray, lengths=None) -> np.ndarray:
    """Points at arc lengths s along polylines (clamped to their ends).

    poly: (B, P, 2) float64, s: (B, Q) float64 -> (B, Q, 2) float64; lengths: the
    polylines' ``polyline_lengths`` when known (a construction asks thousands of times)
    """
    lengths = polyline_lengths(poly) if lengths is None else lengths
    return points_at_arc_length(poly, np.clip(s, 0.0, lengths[1][:, -1:]), lengths)


def plan_advances(own, length, depth, focal, total, reach_margin=0.95):
    """How much of the stroke (image arc length) each segment should cover.

    own: (B, L) float64 px, the matched pose's image segment lengths; length: (B, L) m;
    depth: (B, L) m, the segments' depths; focal: px; total: (B,) px, the stroke's length
    returns: (B, L) float64 px, in proportion to ``own`` (so each segment keeps its tilt
    toward or away from the camera, and a lock leaving the scalp foreshortened is not
    forced flat against it) but never past what the segment can show lying parallel to
    the image (``reach_margin`` of focal * length / depth): water-filling, the share of
    the capped segments going to the others, so a stroke the whole lock can reach is
    reached.
    """
    cap = reach_margin * focal * length / np.maximum(depth, 1e-9)
    lo = np.zeros(len(own))
    hi = np.maximum(cap / own, 0.0).max(axis=1) + 1.0
    for _ in range(40):  # bisection on the common scale of the uncapped segments
        mid = 0.5 * (lo + hi)
        short = np.minimum(mid[:, None] * own, cap).sum(1) < total
        lo, hi = np.where(short, mid, lo), np.where(short, hi, mid)
    return np.minimum(hi[:, None] * own, cap)


def build_along_rays(
    points: np.ndarray,
    target_uv: np.ndarray,
    cam: Camera,
    frame: HeadFrame,
    clear: np.ndarray,
    alpha: np.ndarray,
    extent: np.ndarray | None = None,
):
    """One construction pass at image scale ``alpha`` (about the projected root), along
    the first ``extent`` of the (scaled) target's length.

    points: (B, P, 3) float64 world, the matched pose (root first); target_uv: (B, P, 2)
    float64 pixels, the target polyline, its first point on the projected root;
    clear: (B, P) float64; alpha: (B,) float64; extent: (B,) float64 in (0, 1], None: 1
    returns: new points (B, P, 3) float64, reached (B,) bool (every segment met its
    ray), outside (B,) bool, visible (B,) bool (for every placed point), covered (B,)
    float64 (px of the scaled stroke the segments advanced along)

    The targets are absolute (not relative to the point just placed), so a segment that
    had to leave its ray to stay outside the head lets the next ones come back onto the
    stroke.
    """
    B, P, _ = points.shape
    eye = np.asarray(cam.position, np.float64)
    orig_dir = np.diff(points, axis=1)
    length = np.linalg.norm(orig_dir, axis=-1)
    orig_dir = orig_dir / np.maximum(length, 1e-300)[..., None]
    # Eq. 1 compares shapes at equal image arc length, so which link lands where along
    # the stroke is free: see plan_advances; each segment then takes its planned share of
    # what is left of the stroke, or as much of it as it can reach.
    own_uv, depth = cam.project(points)
    own = np.maximum(np.linalg.norm(np.diff(own_uv, axis=1), axis=-1), 1e-9)  # (B, L)
    poly = target_uv[:, :1] + alpha[:, None, None] * (target_uv - target_uv[:, :1])
    lengths = polyline_lengths(poly)
    total = lengths[0].sum(1) if extent is None else lengths[0].sum(1) * extent
    plan = plan_advances(own, length, 0.5 * (depth[:, 1:] + depth[:, :-1]), cam.focal_pixels(), total)
    plan_left = np.cumsum(plan[:, ::-1], axis=1)[:, ::-1]
    sigma = np.zeros(B)
    out = np.empty_like(points)
    out[:, 0] = points[:, 0]
    reached = np.ones(B, bool)
    outside = np.ones(B, bool)
    visible = np.ones(B, bool)
    for j in range(P - 1):
        want = (total - sigma) * plan[:, j] / np.maximum(plan_left[:, j], 1e-12) if j < P - 2 else total - sigma
        lo, hi = np.zeros(B), want.copy()
        w = out[:, j] - eye

        def reachable(adv, j=j, w=w, sigma=sigma):
            r = pixel_rays(along_polyline(poly, (sigma + adv)[:, None], lengths)[:, 0], cam)
            b = (r * w).sum(-1)
            return b * b - (w * w).sum(-1) + length[:, j] ** 2 >= 0.0

        full = reachable(want)
        if not np.all(full):  # the largest advance whose ray the segment still meets
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                ok = reachable(mid)
                lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        adv = np.where(full, want, lo)
        sigma = sigma + adv
        ray = pixel_rays(along_polyline(poly, sigma[:, None], lengths)[:, 0], cam)
        near, far, reach = _candidates(out[:, j], ray, eye, length[:, j])
        score, ok_out, ok_vis = [], [], []
        for c in (near, far):
            o = frame.distance(c) >= clear[:, j + 1] - 1e-6
            v = ~frame.occluded(eye, c)
            turn = 1.0 - ((c - out[:, j]) / length[:, j, None] * orig_dir[:, j]).sum(-1)
            score.append(4.0 * ~o + 2.0 * ~v + turn)
            ok_out.append(o)
            ok_vis.append(v)
        take_far = score[1] < score[0]
        placed = np.where(take_far[:, None], far, near)
        placed_out = np.where(take_far, ok_out[1], ok_out[0])
        if frame.colliders is not None and not np.all(placed_out):
            # neither point on the ray is outside: the nearest outside point of the sphere
            bad = np.flatnonzero(~placed_out)
            sub = frame.subset(bad)
            placed[bad] = push_out(placed[bad], out[bad, j], length[bad, j], sub, clear[bad, j + 1])
            placed_out[bad] = sub.distance(placed[bad]) >= clear[bad, j + 1] - 1e-5
        out[:, j + 1] = placed
        reached &= full if j == P - 2 else reach
        outside &= placed_out
        visible &= np.where(take_far, ok_vis[1], ok_vis[0])
    reached &= sigma >= total - 1e-6
    return out, reached, outside, visible, sigma


def smooth_polyline(poly: np.ndarray, per_segment: int = 8) -> np.ndarray:
    """A natural cubic spline through each polyline's points, by arc length, sampled densely.

    poly: (B, P, 2) float64 -> (B, (P-1)*per_segment+1, 2) float64. A lock's points land on
    this curve between the stroke's points: on the curve, not on the polyline's straight
    pieces, the lock's chords and the stroke's are chords of one smooth curve, and their
    angles in Eq. 1's measure agree far better than chords cutting a polyline's corners.
    """
    from scipy.interpolate import CubicSpline

    seg = np.linalg.norm(np.diff(poly, axis=1), axis=-1)
    out = np.empty((poly.shape[0], (poly.shape[1] - 1) * per_segment + 1, 2))
    for b in range(poly.shape[0]):
        cum = np.concatenate([[0.0], np.cumsum(np.maximum(seg[b], 1e-9))])
        t = np.interp(np.linspace(0, poly.shape[1] - 1, out.shape[1]), np.arange(poly.shape[1]), cum)
        out[b] = CubicSpline(cum, poly[b], axis=0, bc_type="natural")(t)
    return out


def _fit_once(points, target_uv, cam, frame, clear, scale_bits, shorten):
    """The construction, shortened where the stroke is too long: (points, fraction,
    outside, visible, smoothed target), the fraction (B,) float64 the scale or the extent
    used (1 where the whole stroke is reached)."""
    target_uv = smooth_polyline(target_uv)
    B = points.shape[0]
    fraction = np.ones(B)
    best, reached, outside, visible, covered = build_along_rays(points, target_uv, cam, frame, clear, fraction)
    short = ~reached
    if np.any(short):  # the stroke is longer than the lock can look: follow part of it, or scale it
        idx = np.flatnonzero(short)
        total = polyline_lengths(target_uv[idx])[0].sum(1)
        guess = np.clip(covered[idx] / np.maximum(total, 1e-12), 2e-3, 1.0 - 1e-6)
        keep, fraction[idx] = largest_reachable_fraction(
            points[idx], target_uv[idx], cam, frame.subset(idx), clear[idx], guess, 0.5**scale_bits, shorten=shorten
        )
        best[idx], outside[idx], visible[idx] = keep[0], keep[2], keep[3]
    return best, fraction, outside, visible, target_uv


def largest_reachable_fraction(
    points, target_uv, cam, frame, clear, guess, width, *, shorten="scale", per_round=16, rounds=6
):
    """The largest fraction of each lock's stroke its construction reaches whole: of the
    stroke's length from the root (``shorten`` "follow") or of its image scale about the
    root ("scale").

    points: (B, P, 3), target_uv: (B, P, 2), clear: (B, P) float64 as ``build_along_rays``;
    guess: (B,) float64, where the fraction likely lies (the length the lock covered of
    the whole stroke over the stroke's); width: the bracket's width to stop at
    returns: the construction at that fraction (``build_along_rays``'s first four
    results) and the fraction (B,) float64, at least 1e-3

    A bisection of the fraction builds the lock a dozen times, one after the other, and
    a build costs numpy's call overhead more than its arithmetic; here every round builds
    many fractions of every lock in one call: the first round 1e-3 (kept if nothing else
    is reached), a tight fan about the guess and an even spread over (0, 1); each later
    round an even spread inside the bracket (the largest fraction reached, the smallest
    failed) it left, until the bracket is ``width`` wide: two or three calls where the
    bisection made a dozen.
    """
    if shorten not in SHORTEN:
        raise ValueError(f"shorten: {shorten!r} is not one of {SHORTEN}")
    B = len(points)
    lo, hi = np.full(B, 1e-3), np.ones(B)
    keep = None
    fan = 1.0 + GUESS_BRACKET * np.linspace(-1.0, 1.0, per_round)
    spread = np.arange(1, per_round + 1) / (per_round + 1)
    scales = np.concatenate([np.full((B, 1), 1e-3), guess[:, None] * fan, np.broadcast_to(spread, (B, per_round))], 1)
    scales = np.clip(scales, 1e-3, 1.0)
    active = np.arange(B)  # the locks whose bracket is still wider than ``width``
    for _ in range(rounds):
        # Only the open brackets are built again: each lock's rounds are its own, so its
        # scale is the same bits whatever other locks it is fitted with.
        A, K = len(active), scales.shape[1]
        lock = np.repeat(active, K)
        built = (points[lock], target_uv[lock], cam, frame.subset(lock), clear[lock])
        if shorten == "scale":
            res = build_along_rays(*built, scales.ravel())
        else:
            res = build_along_rays(*built, np.ones(len(lock)), scales.ravel())
        ok = res[1].reshape(A, K)
        if keep is None:  # the first round's first scale is 1e-3: the fallback, as reached or not
            keep = [np.asarray(r).reshape((A, K) + np.shape(r)[1:])[:, 0].copy() for r in res[:4]]
            ok[:, 0] = True
        lo_a, hi_a = lo[active], hi[active]
        # the smallest failed scale above lo narrows hi; the largest reached scale below it raises lo
        hi_a = np.minimum(hi_a, np.where(~ok & (scales > lo_a[:, None]), scales, np.inf).min(1))
        reached = np.where(ok & (scales < hi_a[:, None]) & (scales >= lo_a[:, None]), scales, -np.inf)
        best = reached.argmax(1)
        rows = np.flatnonzero(reached[np.arange(A), best] > lo_a)
        if len(rows):
            pick = rows * K + best[rows]
            for dst, src in zip(keep, res[:4]):
                dst[active[rows]] = np.asarray(src)[pick]
            lo_a[rows] = scales[rows, best[rows]]
        lo[active], hi[active] = lo_a, hi_a
        open_ = hi_a - lo_a > width
        if not open_.any():
            break
        active = active[open_]
        scales = lo[active, None] + (hi[active] - lo[active])[:, None] * spread
    return keep, lo


def fit_to_stroke(
    points: np.ndarray,
    target_uv: np.ndarray,
    cam: Camera,
    frame: HeadFrame,
    clear: np.ndarray,
    *,
    scale_bits: int = 12,
    shorten: str = "scale",
):
    """The key pose of B locks whose projections follow their target polylines.

    points: (B, P, 3) float64 world, the matched unit's pose at the key frame
    target_uv: (B, P, 2) float64 pixels, the target polyline at equal arc length (Eq. 1's
        measure), starting at the projected root, root first
    clear: (B, P) float64, metres each point stays outside the colliders
    shorten: "follow" or "scale", how a stroke longer than the lock can look is
        shortened (the module's docstring)
    returns: points (B, P, 3) float64 (segment lengths as given), fraction (B,) float64
        (of the stroke's length followed, or the image scale used: 1 where the stroke is
        reachable), outside (B,) bool, visible (B,) bool (False: no direction kept that
        lock outside the head / in sight); a too-long stroke's fraction is found to
        within 2^-scale_bits

    The construction puts the lock's points on the stroke's curve; ``polish`` then fits
    Eq. 1's measure itself, where the lock's chords and the stroke's differ: against the
    part of the stroke followed, resampled at equal arc length, or the scaled stroke.
    """
    if shorten not in SHORTEN:
        raise ValueError(f"shorten: {shorten!r} is not one of {SHORTEN}")
    target_uv = np.asarray(target_uv, np.float64)
    best, fraction, outside, visible, curve = _fit_once(points, target_uv, cam, frame, clear, scale_bits, shorten)
    scale = fraction if shorten == "scale" else np.ones_like(fraction)
    goal = target_uv[:, :1] + scale[:, None, None] * (target_uv - target_uv[:, :1])
    if shorten == "follow":
        cut = np.flatnonzero(fraction < 1.0)
        if len(cut):  # the followed part of the stroke's curve, at equal arc length
            lengths = polyline_lengths(curve[cut])
            s = np.linspace(0.0, 1.0, target_uv.shape[1])[None, :] * (fraction[cut] * lengths[0].sum(1))[:, None]
            goal[cut] = points_at_arc_length(curve[cut], s, lengths)
    return polish(best, goal, cam, frame, clear), fraction, outside, visible


COLLISION_PX_PER_MM = 20.0  # weight of a clearance violation against a pixel of misfit
ANGLE_PX_PER_RAD = 100.0  # weight of an Eq. 1 angle misfit against a pixel
CLEARANCE_STEP = 1e-6  # m: the head distance's difference step in the polish's Jacobian
# a lock whose sum of squared residuals is this low (px^2: a hundredth of a pixel over its
# points) is done: further steps cannot show
INVISIBLE_MISFIT = 1e-2
# and one under SLOW_BELOW px^2 (a tenth of a pixel over its points) whose last step
# gained under SLOW_GAIN of its misfit is creeping along a plateau: what is left shows
# nowhere (on the shipped graphs' key frames it stops 40% of the iterations sooner)
SLOW_BELOW = 0.5
SLOW_GAIN = 1e-2
INITIAL_DAMPING = 1e-3  # Levenberg-Marquardt's first damping, relative to J^T J's diagonal


class PolishProblem:
    """``polish``'s least-squares problem over B locks: the unknowns, the residual, its Jacobian.

    x: (B, 2L) float64, each segment's turn as two angles about axes perpendicular to it
    (lengths fixed); residuals (B, 4L) float64 per lock: the equal-arc-length resampled
    projection's misfit to the target points (2L, pixels), Eq. 1's angle misfits (L, a
    hundredth of a radian weighing as a pixel) and clearance violations (L, weighed as
    COLLISION_PX_PER_MM pixels per millimetre). points: (B, P, 3) float64 world;
    target_uv: (B, P, 2) float64; clear: (B, P) float64.
    """

    def __init__(self, points: np.ndarray, target_uv: np.ndarray, cam: Camera, frame: HeadFrame, clear: np.ndarray):
        self.B, P, _ = points.shape
        self.L = P - 1
        self.n = 2 * self.L  # unknowns per lock
        seg0 = np.diff(points, axis=1)
        self.length = np.linalg.norm(seg0, axis=-1)  # (B, L)
        self.d0 = seg0 / np.maximum(self.length, 1e-300)[..., None]
        # two unit axes perpendicular to each segment span its rotation vector's plane
        helper = np.where(np.abs(self.d0[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
        e1 = np.cross(self.d0, helper)
        self.e1 = e1 / np.linalg.norm(e1, axis=-1, keepdims=True)
        self.e2 = np.cross(self.d0, self.e1)
        self.root = points[:, :1]
        self.target_uv, self.target_angles = target_uv, segment_angles(target_uv)
        self.cam, self.frame, self.clear = cam, frame, clear
        self.every = np.arange(self.B)

    def pose(self, x: np.ndarray, lock=None) -> np.ndarray:
        """x: (N, 2L) the angles of the locks ``lock`` ((N,) int; None: all B) -> (N, P, 3) world."""
        lock = self.every if lock is None else lock
        rv = x.reshape(-1, self.L, 2)
        axis = rv[..., :1] * self.e1[lock] + rv[..., 1:] * self.e2[lock]
        seg = rotate_by(self.d0[lock], axis) * self.length[lock][..., None]
        root = self.root[lock]
        return np.concatenate([root, root + np.cumsum(seg, axis=1)], axis=1)

    def residuals(self, x: np.ndarray, lock=None, head: HeadFrame | None = None) -> np.ndarray:
        """x: (N, 2L) -> (N, 4L) float64, as ``pose``; head: the locks' HeadFrame (None: all B)."""
        lock = self.every if lock is None else lock
        head = self.frame if head is None else head
        q = self.pose(x, lock)
        uv, _ = self.cam.project(q)
        eq = resample_equal_arc(uv)
        fit = (eq - self.target_uv[lock])[:, 1:].reshape(-1, 2 * self.L)
        turn = wrap_angle(segment_angles(eq) - self.target_angles[lock]) * ANGLE_PX_PER_RAD
        if head.colliders is None:
            hit = np.zeros((len(lock), self.L))
        else:
            hit = np.maximum(self.clear[lock] - head.distance(q), 0.0)[:, 1:] * (1000.0 * COLLISION_PX_PER_MM)
        return np.concatenate([fit, turn, hit], axis=1)

    def jacobian(self, x: np.ndarray, lock=None) -> np.ndarray:
        """The residuals' derivatives, lock by lock, by the chain rule.

        x: (N, 2L) float64 angles of the locks ``lock`` ((N,) int; None: all B) -> (N, 4L,
        2L) float64, d row / d angle.

        Each segment's direction turns by its rotation vector (the left Jacobian of SO(3)
        gives the turn of a small change of it), a point moves with every segment before
        it, the pinhole projection and the equal-arc-length resampling (each resampled
        point a blend of the two projected points about it, at a fraction set by the arc
        lengths) are differentiated exactly; only the head's distance is differenced, in
        3D (CLEARANCE_STEP), since its colliders are a sampled field. It costs a few
        residual evaluations, where forward differences of the angles cost 2L;
        tests/nodes/deform/test_fit.py checks it against scipy's differencing.
        """
        lock = self.every if lock is None else np.asarray(lock)
        N, L = len(lock), self.L
        P, n = L + 1, 2 * L
        rv = x.reshape(N, L, 2)
        e1, e2 = self.e1[lock], self.e2[lock]
        omega = rv[..., :1] * e1 + rv[..., 1:] * e2  # (N, L, 3)
        seg = rotate_by(self.d0[lock], omega) * self.length[lock][..., None]  # as ``pose``
        root = self.root[lock]
        q = np.concatenate([root, root + np.cumsum(seg, axis=1)], axis=1)  # (N, P, 3)

        # d seg_j / d x_jc = J_l(omega_j) e_c x seg_j, J_l = I + A [w]x + B [w]x^2
        th2 = (omega * omega).sum(-1)
        th = np.sqrt(th2)
        small = th < 1e-4  # the series, where the closed forms lose their digits
        safe2 = np.where(small, 1.0, th2)
        A = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / safe2)
        Bc = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / (safe2 * np.where(small, 1.0, th)))
        E = np.stack([e1, e2], axis=-2)  # (N, L, 2, 3)
        w = omega[..., None, :]
        wxe = cross(w, E)
        t = E + A[..., None, None] * wxe + Bc[..., None, None] * cross(w, wxe)
        dseg = cross(t, seg[..., None, :])  # (N, L, 2, 3)
        # point k moves with segments j < k: (N, P, 3, n), column 2 j + c
        before = np.arange(L)[None, :] < np.arange(P)[:, None]  # (P, L)
        dq = np.where(before[None, :, None, :, None], dseg.transpose(0, 3, 1, 2)[:, None], 0.0).reshape(N, P, 3, n)

        # the pinhole projection
        uv, _ = self.cam.project(q)
        b = self.cam.basis()
        c = (q - np.asarray(self.cam.position, np.float64)) @ b.T
        z = np.where(np.abs(c[..., 2]) < 1e-12, 1e-12, c[..., 2])
        f = self.cam.focal_pixels()
        d_uv = (f / z)[..., None, None] * (b[:2] - (c[..., :2] / z[..., None])[..., None] * b[2])  # (N, P, 2, 3)
        duv = d_uv @ dq  # (N, P, 2, n)

        # the equal-arc-length resampling (points_at_arc_length's segments and fractions)
        sl, cum = polyline_lengths(uv)  # (N, L), (N, P)
        u = (uv[:, 1:] - uv[:, :-1]) / np.where(sl > 0, sl, 1.0)[..., None]
        dsl = (u[..., None, :] @ (duv[:, 1:] - duv[:, :-1]))[..., 0, :]  # (N, L, n)
        dcum = np.concatenate([np.zeros((N, 1, n)), np.cumsum(dsl, axis=1)], axis=1)  # (N, P, n)
        frac = np.arange(P) / (P - 1)
        s = cum[:, -1:] * frac
        i = np.clip((cum[:, None, :] <= s[:, :, None]).sum(-1) - 1, 0, P - 2)  # (N, P)
        row = np.arange(N)[:, None]
        sl_i = sl[row, i]
        wt = np.where(sl_i > 0, (s - cum[row, i]) / np.where(sl_i > 0, sl_i, 1.0), 0.0)  # (N, P)
        moved = frac[None, :, None] * dcum[:, -1:] - dcum[row, i] - wt[..., None] * dsl[row, i]
        moved = np.where((sl_i > 0)[..., None], moved, 0.0)  # (N, P, n): d fraction x segment length
        deq = (1.0 - wt)[..., None, None] * duv[row, i] + wt[..., None, None] * duv[row, i + 1]
        deq += u[row, i][..., None] * moved[:, :, None, :]  # (N, P, 2, n)
        eq = points_at_arc_length(uv, s, (sl, cum))

        d_fit = deq[:, 1:].reshape(N, n, n)
        d = eq[:, 1:] - eq[:, :-1]  # (N, L, 2)
        dd = deq[:, 1:] - deq[:, :-1]
        r2 = (d * d).sum(-1)
        d_turn = (d[..., :1] * dd[..., 1, :] - d[..., 1:] * dd[..., 0, :]) / np.where(r2 > 0, r2, np.inf)[..., None]
        d_turn = d_turn * ANGLE_PX_PER_RAD  # (N, L, n)

        d_hit = np.zeros((N, L, n))
        if self.frame.colliders is not None:
            head = self.frame.subset(lock)
            probe = q[:, 1:, None, :] + CLEARANCE_STEP * np.concatenate([np.zeros((1, 3)), np.eye(3)])  # (N, L, 4, 3)
            dist = head.distance(probe.reshape(N, 4 * L, 3)).reshape(N, L, 4)
            grad = (dist[..., 1:] - dist[..., :1]) / CLEARANCE_STEP  # (N, L, 3)
            inside = self.clear[lock][:, 1:] - dist[..., 0] > 0.0
            d_hit = np.where(inside[..., None], -(grad[..., None, :] @ dq[:, 1:])[..., 0, :], 0.0)
            d_hit *= 1000.0 * COLLISION_PX_PER_MM
        return np.concatenate([d_fit, d_turn, d_hit], axis=1)


def polish(points: np.ndarray, target_uv: np.ndarray, cam: Camera, frame: HeadFrame, clear: np.ndarray):
    """Refine constructed key poses so Eq. 1's measure of their projection meets the target.

    The construction puts the lock's points on the stroke's curve, but its chords and the
    stroke's differ where their points do; a least-squares fit (``levenberg_marquardt``)
    of ``PolishProblem`` over every segment's direction (two angles each, lengths fixed)
    drives the equal-arc-length resampled projection onto the target points, with a
    clearance violation weighed as COLLISION_PX_PER_MM pixels per millimetre, so it never
    buys fit by entering the head.
    points: (B, P, 3) float64 world (constructed); target_uv: (B, P, 2) float64;
    clear: (B, P) float64 -> points (B, P, 3) float64, each lock kept only if better
    """
    problem = PolishProblem(points, target_uv, cam, frame, clear)
    x0 = np.zeros((problem.B, problem.n))
    x, cost = levenberg_marquardt(problem, x0)
    before = (problem.residuals(x0) ** 2).sum(1)
    return np.where((cost < before)[:, None, None], problem.pose(x), points)


def levenberg_marquardt(problem: PolishProblem, x0: np.ndarray, *, max_iterations: int = 80, ftol: float = 1e-10):
    """Minimise every lock's sum of squared residuals at once: B small problems, one solver.

    x0: (B, 2L) float64 -> x (B, 2L) float64, cost (B,) float64 (sum of squares at x).

    scipy's solvers take one problem at a time: the locks' problems, handed over as one
    block-diagonal one, made its trust-region steps iterative sparse solves (LSMR) that
    cost more than everything else of the fit. Here each lock's step is a dense 2L x 2L
    solve, all locks in one batched call, and each lock has its own damping (Marquardt's
    scaling by the diagonal of J^T J, Nielsen's update from the gain ratio) and stops on
    its own when a step gains less than ``ftol`` of its cost, its misfit is invisible
    (INVISIBLE_MISFIT) or small and creeping (SLOW_BELOW, SLOW_GAIN); a step that does
    not lower the cost is never taken.
    """
    B, n = x0.shape
    x = x0.copy()
    r = problem.residuals(x)
    cost = (r * r).sum(1)
    damping = np.full(B, INITIAL_DAMPING)
    grow = np.full(B, 2.0)
    active = np.ones(B, bool)
    eye = np.eye(n)
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        J = problem.jacobian(x[idx], idx)  # (N, 4L, 2L)
        Jt = J.transpose(0, 2, 1)
        g = (Jt @ r[idx][..., None])[..., 0]
        H = Jt @ J
        diag = np.einsum("nii->ni", H)
        scale = np.maximum(diag, 1e-12 * diag.max(axis=1, keepdims=True) + 1e-300)
        A = H + damping[idx, None, None] * scale[:, :, None] * eye
        step = -np.linalg.solve(A, g[..., None])[..., 0]
        xt = x[idx] + step
        rt = problem.residuals(xt, idx, problem.frame.subset(idx))
        ct = (rt * rt).sum(1)
        # predicted fall of the sum of squares for the damped Gauss-Newton step
        predicted = np.maximum((step * (damping[idx, None] * scale * step - g)).sum(1), 1e-300)
        gain = (cost[idx] - ct) / predicted
        better = ct < cost[idx]
        fell = cost[idx] - np.where(better, ct, cost[idx])
        acc = idx[better]
        x[acc], r[acc] = xt[better], rt[better]
        damping[acc] *= np.maximum(1.0 / 3.0, 1.0 - (2.0 * gain[better] - 1.0) ** 3)
        grow[acc] = 2.0
        rej = idx[~better]
        damping[rej] *= grow[rej]
        grow[rej] *= 2.0
        done = (better & (fell <= ftol * cost[idx])) | (damping[idx] > 1e12) | (np.abs(g).max(1) < 1e-12)
        done |= better & (ct <= INVISIBLE_MISFIT)
        done |= better & (ct <= SLOW_BELOW) & (fell <= SLOW_GAIN * cost[idx])
        cost[acc] = ct[better]
        active[idx[done]] = False
    return x, cost


def segment_rotations(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """The smallest rotation of each segment from one pose to another, as rotation vectors.

    before, after: (B, P, 3) float64 -> (B, P-1, 3) float64 (rad, world axes)
    """
    a = np.diff(before, axis=1)
    b = np.diff(after, axis=1)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-300)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-300)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    ang = np.arctan2(s, (a * b).sum(-1))
    return axis / np.maximum(s, 1e-300)[..., None] * ang[..., None]


def rotate_by(v: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues: vectors (..., 3) by rotation vectors (..., 3) (broadcast). -> (..., 3)."""
    ang = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    k = rotvec / np.maximum(ang, 1e-300)
    c, s = np.cos(ang), np.sin(ang)
    return v * c + cross(k, v) * s + k * (k * v).sum(-1, keepdims=True) * (1.0 - c)


def apply_segment_rotations(points: np.ndarray, boundary: np.ndarray, rotvec: np.ndarray):
    """Turn each segment of a pose by its rotation and re-chain it from the root.

    points: (..., P, 3) float64; boundary: (..., P, 2, 3) float64; rotvec: (..., P-1, 3)
    returns: points, boundary of the same shapes; segment lengths kept; each boundary
    point's offset turns with link min(j, L-1)
    """
    seg = rotate_by(np.diff(points, axis=-2), rotvec)
    root = points[..., :1, :]
    out = np.concatenate([root, root + np.cumsum(seg, axis=-2)], axis=-2)
    P = points.shape[-2]
    link = np.minimum(np.arange(P), P - 2)
    off = boundary - points[..., None, :]
    bnd = out[..., None, :] + rotate_by(off, rotvec[..., link, None, :])
    return out, bnd
