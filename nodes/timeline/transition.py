"""The ``timeline.transition`` node: the shot, each key's unit blended into the next by
paper Eq. 4.

Each key frame's deformed unit is placed so that its matched frame falls on the key
frame (per lock, since locks may match different frames); it plays forward from there
and, toward the next key, that key's unit plays into its own key frame (a unit holds
its first or last frame beyond its few frames, its clock slowing into the hold and out
of it over ``ease_frames``: ``_clock``). Between key frames k_i and k_(i+1) the
two are blended with weight S(t), t = (frame - k_i) / (k_(i+1) - k_i), S from Eq. 4
with the transition's c, in angle space so that every segment keeps its length. Before
the first key the first unit holds its first frame; after the last key its unit plays
out and the hair then settles back to the modelled style (the rest pose every design
starts from) over ``settle_frames``, eased by the same S(t). Blends, in-betweens and the
settling are then kept outside the head and the user colliders the hair model carries
(``keep_outside``, segment lengths kept; poses already outside are left bit for bit, so
the key frames stay on their sketches). Where the units' heads move, the poses are
sampled and blended relative to the head each lock rides on and put on the shot's head
(interpolated at the same fractional frame) at the end, so every root stays on the
scalp. The camera per frame comes from the camera track, whose length is the shot's.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Animation, CameraTrack, HairModel
from hairgraph.types.sketch import DeformedUnits

from ..common.colliders import keep_poses_outside, pose_clearance
from ..common.key_spans import surrounding_keys
from ..common.unit_heads import attached_heads
from ._blend import blend_frames, blend_head, blend_poses, transition_s
from ._clock import ease_width, played_out, unit_frames

EASE_FRAMES = 4.0  # the default ease: see _clock


def shot_weights(key_frames: np.ndarray, n_frames: int, cs: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each shot frame: the unit blended from (a), into (b), and the weight S.

    returns: a (T,) int64, b (T,) int64, w (T,) float64 (b == a and w == 0 outside keys)
    """
    t = np.arange(n_frames)
    a, b, inside = surrounding_keys(key_frames, t)  # the rule deform.rbf's key frames follow too
    w = np.zeros(n_frames)
    for j in range(len(key_frames) - 1):
        sel = inside & (a == j)
        tau = (t[sel] - key_frames[j]) / float(key_frames[j + 1] - key_frames[j])
        w[sel] = transition_s(tau, cs[j])
    return a, b, w


def assemble(units: DeformedUnits, n_frames: int, cs: list[float], rate: float = 1.0, frames=None, ease: float = 0.0):
    """(points (T, K, L+1, 3), boundary (T, K, L+1, 2, 3), head (T, 4, 4)) float64, the
    shot's frames, or the shot frames ``frames`` ((N,) int; then N for T) only: each
    frame is made from the units alone, so a part of the shot is those frames bit for bit.

    ``rate``: unit frames per shot frame. 1 plays a unit at the speed it was simulated
    (the paper); below 1 stretches its few frames over more of the shot, the in-between
    poses blended in angle space, so a key's motion does not come as a burst between
    long, slow transitions. The matched frame still falls exactly on its key frame.
    ``ease``: shot frames over which a unit's clock slows into its holds and speeds up
    out of them (``_clock``; 0: held hard, as the paper's short units are).
    """
    kf = units.key_frames
    M, F, K = units.points.shape[:3]
    width = ease_width(ease * rate, F)
    a, b, w = shot_weights(kf, n_frames, cs)
    t = np.arange(n_frames)
    if frames is not None:
        a, b, w, t = a[frames], b[frames], w[frames], t[frames]
    lk = np.arange(K)
    heads = np.asarray(units.head_pose, np.float64)
    # A unit whose head moves is blended in head space: each lock's frames taken off the
    # head they ride on (common.unit_heads), sampled and blended there, and put on the
    # shot's head at the end, so every root stays on the scalp, whatever frame each lock
    # shows, at fractional frames and between two units. One head for every unit and
    # frame (a still head: most databases) leaves the world poses as they are, bit for bit.
    moving = not np.allclose(heads, heads[:1, :1], rtol=0.0, atol=1e-12)
    points, boundary = units.points, units.boundary
    if moving:
        ride = np.stack([attached_heads(heads[m], units.key_offset[m]) for m in range(M)])  # (M, K, F, 4, 4)
        ride = ride.transpose(0, 2, 1, 3, 4)  # (M, F, K, 4, 4), as the points
        inv = np.linalg.inv(ride)
        R, p = inv[..., None, :3, :3], inv[..., None, :3, 3]
        points = np.einsum("mfkpij,mfkpj->mfkpi", R, np.asarray(points, np.float64)) + p
        boundary = np.einsum("mfkpij,mfkpsj->mfkpsi", R, np.asarray(boundary, np.float64)) + p[..., None, :]

    def sample(unit):  # the unit's (fractional) frame each lock shows at each shot frame
        x = unit_frames(units.key_offset[unit], t - kf[unit], rate, F, width)  # (T, K)
        i0 = np.floor(x).astype(np.int64)
        i1 = np.minimum(i0 + 1, F - 1)
        u = unit[:, None]
        p0, p1 = points[u, i0, lk[None]], points[u, i1, lk[None]]
        b0, b1 = boundary[u, i0, lk[None]], boundary[u, i1, lk[None]]
        if rate == 1.0 and width == 0.0:  # whole frames: no blending, the exact simulated poses
            return p0, b0
        pb, bb = blend_poses(p0, p1, b0, b1, x - i0)
        if width == 0.0:
            return pb, bb
        # eased: a whole unit frame (each key frame's matched one, the holds) is that
        # frame's pose bit for bit, not a blend with weight 0
        whole = (x == i0)[..., None, None]
        return np.where(whole, p0, pb), np.where(whole[..., None], b0, bb)

    def head_at(unit):  # the shot's head over the unit, at lock 0's (fractional) frame
        x = unit_frames(units.key_offset[unit, :1], t - kf[unit], rate, F, width)[:, 0]
        if not moving:
            return heads[unit, np.rint(x).astype(np.int64)]
        i0 = np.floor(x).astype(np.int64)
        return blend_head(heads[unit, i0], heads[unit, np.minimum(i0 + 1, F - 1)], x - i0)

    pa, ba = sample(a)
    pb, bb = sample(b)
    # blended only where the weight is not 0: the key frames and the frames outside the
    # transitions keep their units' poses exactly
    mix = np.flatnonzero(w > 0)
    pts, bnd = blend_frames(pa, ba, pb[mix], bb[mix], w[mix], mix)
    head = blend_head(head_at(a), head_at(b), w)
    if moving:
        R, p = head[:, None, None, :3, :3], head[:, None, None, :3, 3]
        pts = np.einsum("tkpij,tkpj->tkpi", R, pts) + p
        bnd = np.einsum("tkpij,tkpsj->tkpsi", R, bnd) + p[..., None, :]
    return pts, bnd, head


def rest_pose(model: HairModel) -> tuple[np.ndarray, np.ndarray]:
    """The modelled style: centerline (K, L+1, 3) and boundary (K, L+1, 2, 3), float64."""
    from scipy.spatial.transform import Rotation

    K, L = model.n_locks, model.n_links
    link = np.minimum(np.arange(L + 1), L - 1)
    R = Rotation.from_quat(model.link_rotations.reshape(-1, 4)).as_matrix().reshape(K, L, 3, 3)
    offsets = np.einsum("kjab,kjsb->kjsa", R[:, link], model.boundary_offsets)
    return model.rest_points.astype(np.float64), model.rest_points[:, :, None, :] + offsets


def settle(
    pts,
    bnd,
    head,
    units: DeformedUnits,
    model: HairModel,
    n_frames: int,
    settle_frames: int,
    c: float,
    rate: float = 1.0,
    frames=None,
    ease: float = 0.0,
):
    """After the last key's unit has played out (every lock past its unit's last frame),
    ease from it to the rest pose over ``settle_frames`` with S(t). -> (pts, bnd, head).
    ``frames``: the shot frames ((N,) int) the poses are, when not the whole shot."""
    if settle_frames <= 0:
        return pts, bnd, head
    F = units.points.shape[1]
    start = int(
        units.key_frames[-1] + np.ceil(played_out(units.key_offset[-1], rate, F, ease_width(ease * rate, F)).max())
    )
    t = np.arange(n_frames) if frames is None else np.asarray(frames)
    tau = np.clip((t - start) / float(settle_frames), 0.0, 1.0)
    w = np.where(t > start, transition_s(tau, c), 0.0)
    mix = np.flatnonzero(w > 0)  # the settling frames; the others are left exactly as they are
    if not len(mix):
        return pts, bnd, head
    rest_p, rest_b = rest_pose(model)
    K, n = pts.shape[1], len(mix)
    # the style rides on the head where the last unit left it (a head move stays made)
    R, p = head[mix, None, None, :3, :3], head[mix, None, None, :3, 3]
    rp = np.einsum("tkjab,kjb->tkja", np.broadcast_to(R, (n, K, 1, 3, 3)), rest_p) + p
    rb = np.einsum("tkjab,kjsb->tkjsa", np.broadcast_to(R, (n, K, 1, 3, 3)), rest_b) + p[..., None, :]
    pts2, bnd2 = blend_frames(pts, bnd, rp, rb, w[mix], mix)
    return pts2, bnd2, head


@node(
    "timeline.transition",
    version=5,
    category="Timeline",
    frame_aware=True,
    # a graph saved before the eased holds keeps its units held hard, as computed then
    migrations={1: lambda p: {**p, "settle_frames": 0}, 4: lambda p: {**p, "ease_frames": 0.0}},
)
class Transition:
    """Blend each key frame's unit into the next with S(t) (paper Eq. 4), into an Animation.

    Output Animation (T = the camera track's frames): points (T, K, L+1, 3) float32,
    boundary (T, K, L+1, 2, 3) float32, head_pose (T, 4, 4) float32, drawing arange(T).
    An evaluation of some frames only (the editor's viewed frame, ``run --frames``) makes
    just those, bit for bit as in the whole shot; the others are NaN.
    """

    units = In(DeformedUnits, doc="one deformed unit per key frame (deform.rbf)")
    camera = In(CameraTrack, doc="the camera per frame; its length is the shot's")
    model = In(HairModel, doc="the hair model: lock groups and thickness")
    c = Param(1.0, min=1e-3, max=1e3, scale="log", doc="Eq. 4: large: close to linear; small: close to a step")
    c_per_transition = Param([], kind="list", doc="c for each transition between consecutive keys (empty: c for all)")
    playback_rate = Param(
        1.0, min=0.05, max=1.0, doc="unit frames per shot frame: 1 plays units as simulated; less stretches them"
    )
    settle_frames = Param(
        24, min=0, max=100_000, doc="after the last key: frames to settle back to the style (0: hold)"
    )
    ease_frames = Param(
        EASE_FRAMES,
        min=0.0,
        max=1000.0,
        unit="frames",
        doc="shot frames over which a unit slows into holding its first or last frame, and out of it (0: held hard)",
    )
    animation = Out(Animation, doc="T frames of K locks, with the camera per frame")

    def compute(
        self, units, camera, model, *, c, c_per_transition, playback_rate, settle_frames, ctx, ease_frames=EASE_FRAMES
    ):
        T = camera.n_frames
        kf = units.key_frames
        M = units.n_keys
        if M == 0:
            raise NodeInputError("units: no key frames")
        if tuple(model.lock_ids) != tuple(units.lock_ids):
            raise NodeInputError("model: another hair model than the units' (lock ids differ)")
        if kf.min() < 0 or kf.max() >= T:
            raise NodeInputError(f"camera: the shot has {T} frames but a key frame is at {int(kf.max())}")
        if c_per_transition:
            if len(c_per_transition) != M - 1:
                raise NodeInputError(
                    f"c_per_transition: {len(c_per_transition)} values for the {M - 1} transitions between {M} keys"
                )
            if not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 1e-3 <= v <= 1e3 for v in c_per_transition
            ):
                raise NodeInputError("c_per_transition: expected numbers in [0.001, 1000]")
            cs = [float(v) for v in c_per_transition]
        else:
            cs = [float(c)] * max(M - 1, 0)
        ctx.progress(0.0, f"{T} frames")
        c_settle = cs[-1] if cs else float(c)

        def poses(frames):
            """The shot frames ``frames``: blended, settled, kept outside the colliders."""
            ease = float(ease_frames)
            pts, bnd, head = assemble(units, T, cs, playback_rate, frames, ease)
            pts, bnd, head = settle(
                pts, bnd, head, units, model, T, settle_frames, c_settle, playback_rate, frames, ease
            )
            if model.colliders is not None and model.clearance is not None:
                pts, bnd = keep_poses_outside(
                    pts,
                    bnd,
                    np.broadcast_to(head[:, None], pts.shape[:2] + (4, 4)),
                    model.colliders,
                    pose_clearance(model.clearance),
                )
            return pts, bnd, head

        # Every frame is made on its own: the two halves of the frames asked for on two
        # threads (numpy lets go of the GIL in its loops), the same bits as all at once.
        wanted = ctx.shot_frames(T)
        halves = np.array_split(wanted, 2) if len(wanted) >= 16 else [wanted]
        with ThreadPoolExecutor(max_workers=len(halves)) as pool:
            parts = list(pool.map(poses, halves))
        made = [np.concatenate([part[i] for part in parts]) for i in range(3)]
        if len(wanted) == T:
            pts, bnd, head = made
        else:  # the frames not asked for are not made: NaN, never a pose that looks real
            pts, bnd, head = (np.full((T,) + m.shape[1:], np.nan) for m in made)
            for whole, part in zip((pts, bnd, head), made):
                whole[wanted] = part
        ctx.progress(1.0)
        anim = Animation(
            points=pts.astype(np.float32),
            boundary=bnd.astype(np.float32),
            head_pose=head.astype(np.float32),
            camera=camera,
            lock_ids=tuple(model.lock_ids),
            groups=tuple(model.groups),
            thickness=np.asarray(model.thickness, np.float32),
            fps=float(camera.fps),
            drawing=np.arange(T, dtype=np.int32),
        )
        return {"animation": anim}
