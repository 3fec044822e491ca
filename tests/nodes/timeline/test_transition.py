"""timeline.transition: blends placed between the key frames, cuts, settling, playback rate, colliders."""

import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph.types import CameraTrack, Colliders
from hairgraph.types.sketch import DeformedUnits
from hairgraph_nodes.timeline.transition import Transition


class Model:
    """Two locks of 2 links hanging straight down at rest (the style they settle to)."""

    lock_ids = ("a", "b")
    groups = ("bangs", "side")
    thickness = np.array([0.004, 0.005])
    n_locks, n_links = 2, 2
    rest_points = np.array([[[0, 0, 0], [0, -0.01, 0], [0, -0.02, 0]]] * 2, dtype=np.float64)
    link_rotations = np.tile([0.0, 0.0, 0.0, 1.0], (2, 2, 1))  # local -y is already down
    boundary_offsets = np.zeros((2, 3, 2, 3))
    colliders = None
    clearance = None


def units():
    """Two keys (frames 10 and 30), F = 3 frames, K = 2 locks of 2 links, straight locks
    whose angle encodes (key, unit frame): key 0 points along +x, key 1 along +y."""
    M, F, K, L = 2, 3, 2, 2
    pts = np.zeros((M, F, K, L + 1, 3))
    for m in range(M):
        for f in range(F):
            ang = m * np.pi / 2 + 0.05 * f
            d = np.array([np.cos(ang), np.sin(ang), 0.0]) * 0.01
            pts[m, f, :, 1] = d
            pts[m, f, :, 2] = 2 * d
    bnd = np.stack([pts, pts], axis=-2)
    return DeformedUnits(
        key_frames=np.array([10, 30]),
        points=pts,
        boundary=bnd,
        head_pose=np.tile(np.eye(4), (M, F, 1, 1)),
        key_offset=np.array([[1, 1], [0, 2]]),
        sequence=np.zeros((M, K), np.int64),
        angle_offsets=np.zeros((M, K, L)),
        lock_ids=("a", "b"),
    )


def track(T):
    z = np.zeros((T, 3))
    return CameraTrack(z + [0, 0, 1], z, z + [0, 1, 0], np.full(T, 30.0), 64, 48, 24.0)


def angle(p):
    d = p[..., 1, :] - p[..., 0, :]
    return np.arctan2(d[..., 1], d[..., 0])


HARD = {"ease_frames": 0.0}  # units held hard at their ends, as the paper's: the frames below are exact


def test_transition_places_blends_and_settles():
    u = units()
    anim = Transition().compute(
        u,
        track(40),
        Model(),
        c=1.0,
        c_per_transition=[],
        settle_frames=0,
        playback_rate=1.0,
        ctx=EvalContext("t"),
        **HARD,
    )["animation"]
    assert anim.points.shape == (40, 2, 3, 3) and anim.points.dtype == np.float32
    assert anim.boundary.shape == (40, 2, 3, 2, 3) and anim.head_pose.shape == (40, 4, 4)
    assert anim.drawing.tolist() == list(range(40)) and anim.camera.n_frames == 40
    assert anim.groups == ("bangs", "side") and anim.fps == 24.0
    a = angle(anim.points.astype(np.float64))  # (T, K)
    # at each key frame: that key's unit at its matched frame, per lock
    assert np.allclose(a[10], [0.05, 0.05], atol=1e-6)
    assert np.allclose(a[30], [np.pi / 2, np.pi / 2 + 0.1], atol=1e-6)
    # before the first key: unit 0 played backwards to its first frame and held
    assert np.allclose(a[0], [0.0, 0.0], atol=1e-6) and np.allclose(a[9], [0.0, 0.0], atol=1e-6)
    # after the last key: the last unit plays out and holds its end frame
    assert np.allclose(a[39], [np.pi / 2 + 0.1, np.pi / 2 + 0.1], atol=1e-6)
    # halfway between keys, S = 1/2: the mean of the two held poses (angle space)
    assert np.isclose(a[20, 0], 0.5 * (0.1 + np.pi / 2), atol=1e-6)
    # lengths fixed on every frame
    seg = np.linalg.norm(np.diff(anim.points.astype(np.float64), axis=2), axis=-1)
    assert np.allclose(seg, 0.01, rtol=1e-6)


def test_small_c_is_a_cut_and_per_transition_c():
    u = units()
    anim = Transition().compute(
        u, track(40), Model(), c=1.0, c_per_transition=[1e-3], settle_frames=0, playback_rate=1.0, ctx=EvalContext("t")
    )["animation"]
    a = angle(anim.points.astype(np.float64))
    assert np.isclose(a[15, 0], 0.1, atol=2e-2) and np.isclose(a[25, 0], np.pi / 2, atol=2e-2)
    with pytest.raises(NodeInputError, match="c_per_transition"):
        Transition().compute(
            u,
            track(40),
            Model(),
            c=1.0,
            c_per_transition=[1.0, 2.0],
            settle_frames=0,
            playback_rate=1.0,
            ctx=EvalContext("t"),
        )
    with pytest.raises(NodeInputError, match="shot has 20 frames"):
        Transition().compute(
            u, track(20), Model(), c=1.0, c_per_transition=[], settle_frames=0, playback_rate=1.0, ctx=EvalContext("t")
        )


def test_after_the_last_key_the_hair_settles_back_to_its_style():
    u = units()
    anim = Transition().compute(
        u,
        track(60),
        Model(),
        c=1.0,
        c_per_transition=[],
        settle_frames=10,
        playback_rate=1.0,
        ctx=EvalContext("t"),
        **HARD,
    )["animation"]
    a = angle(anim.points.astype(np.float64))
    # the last unit plays out (its last frame shows at frame 30 + 2 - 2 = 30 for lock b, 32 for lock a) ...
    assert np.allclose(a[32], [np.pi / 2 + 0.1, np.pi / 2 + 0.1], atol=1e-6)
    # ... then eases to hanging straight down and stays there
    assert np.allclose(a[42:], -np.pi / 2, atol=1e-9)
    turn = np.diff(np.unwrap(a[32:43, 0]))  # the short way round, one direction, no overshoot
    assert np.all(turn > 0) or np.all(turn < 0)
    seg = np.linalg.norm(np.diff(anim.points.astype(np.float64), axis=2), axis=-1)
    assert np.allclose(seg, 0.01, rtol=1e-6)


def test_a_slower_playback_keeps_the_key_and_stretches_the_unit():
    u = units()
    kw = {"c": 1.0, "c_per_transition": [], "settle_frames": 0, "ctx": EvalContext("t"), **HARD}
    fast = angle(Transition().compute(u, track(40), Model(), playback_rate=1.0, **kw)["animation"].points.astype(float))
    slow = angle(Transition().compute(u, track(40), Model(), playback_rate=0.5, **kw)["animation"].points.astype(float))
    # at each key frame: the matched frame, whatever the rate
    assert np.allclose(slow[10], fast[10], atol=1e-6) and np.allclose(slow[30], fast[30], atol=1e-6)
    # after the last key lock a (matched at unit frame 0) reaches unit frame 2 two frames
    # later at rate 1, four frames later at rate 1/2, passing through the in-between pose
    assert np.isclose(fast[32, 0], np.pi / 2 + 0.1, atol=1e-6)
    assert np.isclose(slow[34, 0], np.pi / 2 + 0.1, atol=1e-6)
    assert np.isclose(slow[31, 0], np.pi / 2 + 0.025, atol=1e-6)  # unit frame 0.5: halfway in angle
    seg = np.linalg.norm(
        np.diff(
            Transition().compute(u, track(40), Model(), playback_rate=0.5, **kw)["animation"].points.astype(float),
            axis=2,
        ),
        axis=-1,
    )
    assert np.allclose(seg, 0.01, rtol=1e-6)


class ModelWithBall(Model):
    """The same locks, and a ball where the blend between the keys would sweep their tips."""

    colliders = Colliders(
        np.zeros((0, 0, 0), np.float32),
        np.zeros(3),
        1.0,
        np.array([[0.0141, 0.0141, 0, 0.0141, 0.0141, 0, 0.004]]),
        ("ball",),
    )
    clearance = np.full((2, 3), 0.004)


def test_blends_stay_outside_the_colliders_and_keys_stay_put():
    u = units()
    kw = {"c": 1.0, "c_per_transition": [], "settle_frames": 0, "playback_rate": 1.0, "ctx": EvalContext("t")}
    free = Transition().compute(u, track(40), Model(), **kw)["animation"].points.astype(np.float64)
    kept = Transition().compute(u, track(40), ModelWithBall(), **kw)["animation"].points.astype(np.float64)
    ball = ModelWithBall.colliders
    assert ball.signed_distance(free[:, :, 2])[0].min() < 0  # without it the tips go through the ball
    d = ball.signed_distance(kept[:, :, 1:].reshape(-1, 3))[0]
    assert d.min() > 0.001 - 1e-5  # poses made without the simulation keep 1 mm
    assert np.allclose(np.linalg.norm(np.diff(kept, axis=2), axis=-1), 0.01, rtol=1e-6)
    assert np.array_equal(kept[[10, 30]], free[[10, 30]])  # the key frames (outside already) untouched


def test_key_frames_and_held_frames_are_the_units_poses_exactly():
    """Only frames with a blend weight go through the blend: each key frame is its unit's
    matched pose bit for bit, and the frames before the settling are left as they are."""
    from hairgraph_nodes.timeline.transition import assemble, settle

    u = units()
    pts, bnd, head = assemble(u, 60, [1.0])
    for m, key in enumerate(u.key_frames):  # per lock, the unit frame matched to the key
        for k in range(2):
            assert np.array_equal(pts[key, k], u.points[m, u.key_offset[m, k], k])
            assert np.array_equal(bnd[key, k], u.boundary[m, u.key_offset[m, k], k])
    for t in range(10):  # before the first key: its unit, from its first frame on
        for k in range(2):
            assert np.array_equal(pts[t, k], u.points[0, max(0, u.key_offset[0, k] + t - 10), k])
    settled, _, _ = settle(pts, bnd, head, u, Model(), 60, 10, 1.0)
    start = 30 + 2  # the last unit (key offsets 0 and 2, 3 frames) has played out 2 frames after its key
    assert np.array_equal(settled[: start + 1], pts[: start + 1])
    assert not np.allclose(settled[start + 1], pts[start + 1])
    assert np.allclose(angle(settled[start + 10 :]), -np.pi / 2)  # the style: hanging straight down


@pytest.mark.parametrize("rate, ease", [(1.0, 0.0), (0.6, 0.0), (1.0, 4.0), (0.6, 3.0)])
def test_any_part_of_the_shot_is_those_frames_of_the_whole_bit_for_bit(rate, ease):
    """The node makes the shot in parts (two halves, on two threads): every frame is
    made from the units alone, so parts give the whole shot's bits, colliders included."""
    from hairgraph_nodes.common.colliders import keep_poses_outside, pose_clearance
    from hairgraph_nodes.timeline.transition import assemble, settle

    u, model, T = units(), ModelWithBall(), 60
    whole = settle(*assemble(u, T, [0.7], rate, None, ease), u, model, T, 12, 0.7, rate, None, ease)
    pts, bnd = keep_poses_outside(
        whole[0],
        whole[1],
        np.broadcast_to(whole[2][:, None], whole[0].shape[:2] + (4, 4)),
        model.colliders,
        pose_clearance(model.clearance),
    )
    for frames in (np.arange(7, 41), np.array([3, 31, 59])):
        part = settle(*assemble(u, T, [0.7], rate, frames, ease), u, model, T, 12, 0.7, rate, frames, ease)
        assert np.array_equal(part[0], whole[0][frames]) and np.array_equal(part[2], whole[2][frames])
    kw = {"c": 0.7, "c_per_transition": [], "settle_frames": 12, "playback_rate": rate, "ease_frames": ease}
    kw["ctx"] = EvalContext("t")
    anim = Transition().compute(u, track(T), model, **kw)["animation"]
    assert np.array_equal(anim.points, pts.astype(np.float32))
    assert np.array_equal(anim.boundary, bnd.astype(np.float32))
    assert np.array_equal(anim.head_pose, whole[2].astype(np.float32))


def test_eased_holds_keep_the_keys_and_spread_the_start_over_the_ease():
    """A unit's clock slows into its holds and out of them (ease_frames) instead of
    stopping dead: each key frame is still its unit's matched pose bit for bit, the hair
    still reaches the unit's last frame, and the jolt where a unit leaves a hold is
    spread over the ease (lock a turns 0.05 rad a unit frame; before the first key it
    plays alone, from its unit's first frame into the key's, frame 1)."""
    from hairgraph_nodes.timeline.transition import assemble

    u = units()
    kw = {"c": 1.0, "c_per_transition": [], "settle_frames": 0, "playback_rate": 1.0, "ctx": EvalContext("t")}
    hard = Transition().compute(u, track(48), Model(), **kw, **HARD)["animation"]
    eased = Transition().compute(u, track(48), Model(), **kw, ease_frames=2.0)["animation"]
    assert np.array_equal(eased.points[[10, 30]], hard.points[[10, 30]])
    pts = assemble(u, 48, [1.0], 1.0, None, 2.0)[0]
    for m, key in enumerate(u.key_frames):
        for k in range(2):
            assert np.array_equal(pts[key, k], u.points[m, u.key_offset[m, k], k])
    a_hard, a_eased = (angle(x.points.astype(np.float64))[:, 0] for x in (hard, eased))
    alone = slice(0, 11)  # up to the first key: no blend, lock a's unit alone
    jolt_hard = np.abs(np.diff(a_hard[alone], 2)).max()
    jolt_eased = np.abs(np.diff(a_eased[alone], 2)).max()
    assert np.isclose(jolt_hard, 0.05, atol=1e-6)  # from standing to 0.05 rad a frame at once
    assert jolt_eased <= 0.05 / 2.0 + 1e-6  # the clock's rate grows by at most rate / ease a frame
    # after the last key (lock a matched on its unit's first frame): under way more
    # gently, and at the unit's last frame all the same
    assert a_eased[31] < a_hard[31] - 0.01
    assert np.allclose(a_eased[36:], np.pi / 2 + 0.1, atol=1e-6)


def test_a_graph_saved_before_the_eased_holds_keeps_them_hard(tmp_path):
    import hairgraph
    from tests.conftest import ROOT
    from tests.support.old_saves import saved_before

    assert hairgraph.load(ROOT / "graphs" / "wind_demo.hgraph").get("transition.ease_frames") > 0
    old = saved_before(tmp_path, "wind_demo", "transition", 4, ("ease_frames",))
    assert hairgraph.load(old).get("transition.ease_frames") == 0.0
