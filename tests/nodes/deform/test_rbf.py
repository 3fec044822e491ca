"""deform.rbf: paper Eq. 3 by hand; key frames land on their strokes in Eq. 1's measure,
segment lengths kept to 1e-6, hair outside the head and in sight, every lock re-attached
to the shot's head, and a clear warning where a stroke asks for the impossible."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hairgraph import EvalContext
from hairgraph.types import Colliders
from hairgraph.types.sketch import MatchResult, Sketch, Sketches, segment_angles, wrap_angle
from hairgraph_nodes.common.arc_length import resample_equal_arc
from hairgraph_nodes.common.cameras import make_camera
from hairgraph_nodes.deform._fit import HeadFrame
from hairgraph_nodes.deform._rbf import gaussian, rbf_correction, rbf_weights
from hairgraph_nodes.deform.rbf import DeformRBF
from hairgraph_nodes.match._synthetic import synthetic_db

CAM = make_camera([0.05, 0.0, 0.5], [0.0, -0.05, 0.0], [0.0, 1.0, 0.0], 30.0, 1280, 720)
OBLIQUE = make_camera([0.35, 0.12, 0.3], [0.0, -0.04, 0.0], [0.1, 1.0, 0.0], 35.0, 1280, 720)
S, F, K, L = 6, 5, 4, 12


def sphere(radius: float) -> Colliders:
    return Colliders(
        np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0, np.array([[0, 0, 0, 0, 0, 0, radius]]), ("head",)
    )


def with_head(db, radius=0.105, clear=0.002):
    return dataclasses.replace(db, colliders=sphere(radius), clearance=np.full((K, L + 1), clear))


def match(seq_unit=2, frame=1, sketched=(1, 2), mode="joint", seq=None):
    sk = np.zeros((1, K), bool)
    sk[0, list(sketched)] = True
    return MatchResult(
        key_frames=np.array([20]),
        sequence=np.full((1, K), seq_unit) if seq is None else np.asarray(seq)[None],
        frame=np.full((1, K), frame),
        error=np.zeros((1, K)),
        under_threshold=np.ones((1, K), bool),
        sketched=sk,
        follows=np.array([[1, 1, 2, 2]]),
        lock_ids=tuple(f"lock_{k:02d}" for k in range(K)),
        th=0.6,
        mode=mode,
    )


def stroke_from(db, cam, locks, bend, unit=2, frame=1, noise=0.0, seed=0):
    """The animator's strokes: the unit's locks at ``frame`` seen through ``cam``, each
    bent by a smooth sweep of ``bend`` rad toward the tip, started on the projected root,
    drawn at equal arc length (plus a hand's wobble of ``noise`` px)."""
    uv, _ = cam.project(np.asarray(db.points[unit, frame], np.float64))
    uv = resample_equal_arc(uv[list(locks)])
    ang = segment_angles(uv) + np.linspace(0, 1, L) * np.asarray(bend, float)[:, None]
    seg = np.linalg.norm(np.diff(uv, axis=1), axis=-1).mean(1, keepdims=True)
    pts = np.concatenate(
        [uv[:, :1], uv[:, :1] + np.cumsum(seg[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1), 1)], 1
    )
    pts[:, 1:] += np.random.default_rng(seed).normal(0.0, noise, pts[:, 1:].shape)
    pts = resample_equal_arc(pts)
    return Sketch(
        frame=20,
        camera=cam,
        lock_ids=tuple(f"lock_{k:02d}" for k in locks),
        lock_index=np.array(locks),
        points=pts,
        raw=tuple(pts),
    )


def run(db, sk, mr):
    ctx = EvalContext("deform")
    units = DeformRBF().compute(db, Sketches((sk,), db.lock_ids, L), mr, r=0.15, smoothing=1e-6, ctx=ctx)["units"]
    return units, ctx


def fit_at_key(units, sk, frame=1):
    key = units.points[0, frame, sk.lock_index]
    uv, _ = sk.camera.project(key)
    eq = resample_equal_arc(uv)
    px = np.linalg.norm(eq - (sk.points - sk.points[:, :1] + uv[:, :1]), axis=-1).mean(1)
    e1 = np.abs(wrap_angle(segment_angles(eq) - sk.angles())).mean(1)
    return px, e1


def test_eq3_hand_computed_two_centres():
    # L = 2: centres 1/4 and 3/4, r = 1/2: phi_12 = exp(-1) ; weights solve [[1, e^-1], [e^-1, 1]] w = d
    d = np.array([0.2, -0.1])
    e = np.exp(-1.0)
    w = rbf_weights(d, 0.5, 0.0)
    assert np.allclose(w, np.linalg.solve([[1, e], [e, 1]], d))
    assert np.allclose(rbf_correction(d, 0.5, 0.0), d)  # interpolates at the centres
    mid = rbf_correction(d, 0.5, 0.0, x=np.array([0.5]))
    assert np.isclose(mid[0], (w[0] + w[1]) * np.exp(-0.25))
    assert np.allclose(gaussian(np.array([0.0]), np.array([0.0, 0.5]), 0.5), [[1.0, e]])
    assert np.all(np.abs(rbf_correction(d, 0.5, 10.0)) < np.abs(d))  # smoothing shrinks toward 0


@pytest.mark.parametrize("cam", [CAM, OBLIQUE], ids=["front", "oblique"])
@pytest.mark.parametrize("noise", [0.0, 1.0], ids=["clean", "noisy"])
def test_key_frame_lands_on_the_stroke_lengths_kept(cam, noise):
    db = synthetic_db(S, F, K, L, seed=3)
    sk = stroke_from(db, cam, [1, 2], [0.5, -0.4], noise=noise, seed=4)
    units, ctx = run(db, sk, match())
    px, e1 = fit_at_key(units, sk)
    assert px.max() < 1.0 and e1.max() < 0.01, (px, e1)
    l0 = np.linalg.norm(np.diff(np.asarray(db.points[2], np.float64), axis=2), axis=-1)  # (F, K, L)
    l1 = np.linalg.norm(np.diff(units.points[0], axis=2), axis=-1)
    assert np.abs(l1 / l0 - 1).max() < 1e-6  # every frame, every lock
    assert np.allclose(units.points[0][:, [0, 3]], db.points[2][:, [0, 3]], atol=1e-7)  # unsketched: unbent
    # the drawn lock (the boundary lines' centre) is where the centerline is at the key frame
    centre = units.boundary[0, 1, [1, 2]].mean(axis=-2)
    assert np.abs(centre - units.points[0, 1, [1, 2]]).max() < 1e-9
    # the unit's other frames turn with the key frame's correction: bent, smoothly
    moved = np.linalg.norm(units.points[0, :, 1, -1] - db.points[2, :, 1, -1], axis=-1)
    assert np.all(moved > 1e-3)
    assert not [w for w in ctx.warnings if "lock_01" in w and "longer" in w]


def test_locks_drawn_across_the_face_stay_outside_and_in_front():
    db = with_head(synthetic_db(S, F, K, L, seed=3))
    sk = stroke_from(db, CAM, [1, 2], [-1.2, 1.2])  # swept hard across the head
    units, ctx = run(db, sk, match())
    d = db.colliders.signed_distance(units.points[0].reshape(-1, 3))[0].reshape(F, K, L + 1)
    assert d[:, :, 2:].min() > 0.001 - 1e-6  # outside the head by the poses' clearance, every frame
    key = units.points[0, 1, [1, 2]]
    frame = HeadFrame(np.tile(np.eye(4), (2, 1, 1)), db.colliders)
    hidden = [frame.occluded(np.asarray(CAM.position), key[:, j]) for j in range(L + 1)]
    assert not np.any(hidden)  # in front of the head from the camera, where they were drawn
    px, e1 = fit_at_key(units, sk)
    assert e1.max() < 0.01  # Eq. 1's shape always
    for j, lock in enumerate(sk.lock_ids):  # and the stroke itself, unless a warning says why not
        if not any(repr(lock) in w for w in ctx.warnings):
            assert px[j] < 1.0
    assert px[0] < 1.0  # the lock swept across the face reaches its stroke


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(N, 2) points, (Q, 2) polyline -> (N,) float64 px to the nearest point of the line."""
    a, ab = line[:-1], np.diff(line, axis=0)
    t = np.clip(((points[:, None] - a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0.0, 1.0)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * ab[None]), axis=-1).min(1)


@pytest.mark.parametrize("long_strokes", ["follow", "scale"])
def test_a_stroke_longer_than_the_lock_is_followed_or_scaled_with_a_warning(long_strokes):
    """Three times as long as the lock can look: "follow" lays the lock along the drawn
    line as far as it reaches (its tip short of the stroke's end, which the warning
    gives as a share of the stroke); "scale" keeps the stroke's whole shape (Eq. 1's
    measure) at the length the lock has."""
    db = synthetic_db(S, F, K, L, seed=3)
    sk = stroke_from(db, CAM, [1], [0.3])
    sk = dataclasses.replace(sk, points=sk.points[:, :1] + 3.0 * (sk.points - sk.points[:, :1]))  # three times as long
    ctx = EvalContext("deform")
    units = DeformRBF().compute(
        db,
        Sketches((sk,), db.lock_ids, L),
        match(sketched=(1,)),
        r=0.15,
        smoothing=1e-6,
        long_strokes=long_strokes,
        ctx=ctx,
    )["units"]
    warned = [w for w in ctx.warnings if "key frame 20, lock 'lock_01'" in w and "longer than the lock" in w]
    assert len(warned) == 1
    px, e1 = fit_at_key(units, sk)
    if long_strokes == "scale":
        assert e1.max() < 0.01  # Eq. 1's shape, at the length the lock has
        return
    uv, _ = sk.camera.project(units.points[0, 1, 1])
    on_line = _distance_to_polyline(resample_equal_arc(uv[None])[0], sk.points[0])
    assert on_line.max() < 1.0  # every point of the lock on the drawn line
    drawn = np.linalg.norm(np.diff(sk.points[0], axis=0), axis=-1).sum()
    share = float(warned[0].rsplit("first ", 1)[1].split("%")[0]) / 100.0
    assert 0.2 < share < 0.5  # a third of the stroke, about
    lock_len = np.linalg.norm(np.diff(uv, axis=0), axis=-1).sum()
    assert abs(lock_len / drawn - share) < 0.02  # the part of the stroke the warning names
    assert px.max() > 5.0 and e1.max() > 0.01  # not the whole stroke's shape: a part of the line


def test_per_lock_units_are_reattached_to_the_shots_head():
    db = synthetic_db(S, F, K, L, seed=3)
    pose = np.asarray(db.head_pose, np.float64).copy()
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_rotvec([0.0, 0.6, 0.0]).as_matrix()
    pose[4] = turn  # unit 4: the head turned
    moved_pts = np.einsum("ij,sfkpj->sfkpi", turn[:3, :3], np.asarray(db.points[4:5], np.float64))
    pts = np.asarray(db.points, np.float64).copy()
    pts[4] = moved_pts[0]
    db = dataclasses.replace(db, points=pts.astype(np.float32), head_pose=pose.astype(np.float32))
    sk = stroke_from(db, CAM, [1], [0.2])
    units, _ = run(db, sk, match(sketched=(1,), mode="per_lock", seq=[2, 2, 4, 4]))  # locks 2, 3 from unit 4
    # the shot's head is unit 2's (the lead's, at rest): locks 2 and 3 keep their roots on it
    assert np.allclose(units.points[0, :, 2:, 0], db.points[2, :, 2:, 0], atol=1e-6)
    assert np.allclose(units.head_pose[0], np.eye(4), atol=1e-6)


def test_key_frames_fitted_together_are_the_same_bits_as_each_alone():
    # deform.rbf fits the locks of every key frame seen through one camera in one call: a
    # key frame's unit must not depend on which others it was fitted with (its piece is
    # reused whatever the next edit changes)
    from hairgraph_nodes.deform.rbf import deform_key, deform_keys

    db = with_head(synthetic_db(S, F, K, L, seed=3))
    across = stroke_from(db, CAM, [1, 2], [-1.2, 1.2])  # pushed out of the head on the way
    long = stroke_from(db, CAM, [1], [0.3])
    long = dataclasses.replace(long, points=long.points[:, :1] + 3.0 * (long.points - long.points[:, :1]))
    seq, frm = np.full(K, 2), np.full(K, 1)
    keys = [
        (across, seq, frm, np.isin(np.arange(K), [1, 2]), 1),
        (long, seq, frm, np.isin(np.arange(K), [1]), 1),
        (across, np.full(K, 3), frm, np.isin(np.arange(K), [1, 2]), 1),
    ]
    together = deform_keys(db, keys, 0.15, 1e-6)
    for key, joint in zip(keys, together):
        alone = deform_key(db, *key[:4], 0.15, 1e-6, key[4])
        for a, b in zip(alone[:3], joint[:3]):
            assert np.array_equal(a, b)
        assert alone[3] == joint[3]
    assert any("longer than the lock" in why for _, why in together[1][3])  # the scale search ran


def test_a_graph_saved_before_long_strokes_were_followed_keeps_them_scaled(tmp_path):
    import hairgraph
    from tests.conftest import ROOT
    from tests.support.old_saves import saved_before

    assert hairgraph.load(ROOT / "graphs" / "head_turn.hgraph").get("deform.long_strokes") == "follow"
    old = saved_before(tmp_path, "head_turn", "deform", 5, ("long_strokes",))
    assert hairgraph.load(old).get("deform.long_strokes") == "scale"
