"""match.project / match.find: paper Eq. 1 by hand, the threshold rule, wrapping, retrieval."""

import numpy as np
import pytest

from hairgraph import EvalContext
from hairgraph.types.sketch import Sketch, Sketches, angle_codes, wrap_angle
from hairgraph_nodes.camera._pinhole import make_camera, project
from hairgraph_nodes.match._eq1 import eq1, exact_angles_from_uv, search, search_loop_reference
from hairgraph_nodes.match._synthetic import synthetic_db
from hairgraph_nodes.match.find import MatchFind
from hairgraph_nodes.match.project import MatchProject
from hairgraph_nodes.sketch._resample import resample_polyline

CTX = EvalContext("match")
CAM = make_camera([0.0, -0.05, 0.7], [0.0, -0.05, 0.0], [0.0, 1.0, 0.0], 22.0, 1280, 720)


def test_wrap_to_minus_pi_pi_closed_above():
    w = wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 2 * np.pi + 0.1, -0.1]))
    assert np.allclose(w, [np.pi, np.pi, np.pi, 0.1, -0.1])
    assert np.all(w > -np.pi) and np.all(w <= np.pi)


def test_eq1_hand_computed():
    s = np.array([0.0, 0.5, 1.0])
    d = np.array([0.1, 0.3, 1.0])
    err, ok = eq1(s, d, th=0.25)
    assert np.isclose(err, (0.1 + 0.2 + 0.0) / 3)
    assert bool(ok) is True
    err, ok = eq1(s, d, th=0.2)  # 0.2 is not below 0.2: every difference must be under th
    assert not ok
    # wrapping: 3.1 and -3.1 are 0.083 rad apart, not 6.2
    err, ok = eq1(np.array([3.1]), np.array([-3.1]), th=0.1)
    assert np.isclose(err, 2 * np.pi - 6.2) and ok


def test_codes_wrap_like_angles():
    a, b = np.array([3.1, -3.1, 0.5]), np.array([-3.1, 3.1, -0.5])
    d = (angle_codes(a) - angle_codes(b)).astype(np.uint16)
    q = np.minimum(d, (-d).astype(np.uint16)) * (2 * np.pi / 65536)
    assert np.allclose(q, np.abs(wrap_angle(a - b)), atol=2e-4)


def _sketch_from_db(db, s, f, locks, frame, rng, noise_px, n_points):
    uv, _ = project(np.asarray(db.points[s, f], np.float64), CAM)
    L = db.points.shape[3] - 1
    pts = []
    for k in locks:
        t = np.linspace(0, L, n_points)
        dense = np.stack([np.interp(t, np.arange(L + 1), uv[k, :, i]) for i in range(2)], 1)
        dense[1:] += rng.normal(0.0, noise_px, dense[1:].shape)
        pts.append(resample_polyline(dense, L))
    return Sketch(
        frame=frame,
        camera=CAM,
        lock_ids=tuple(db.lock_ids[k] for k in locks),
        lock_index=np.asarray(locks, np.int64),
        points=np.stack(pts),
        raw=tuple(pts),
    )


def _make(db, locks_a, locks_b, noise_px):
    return _make_at(db, [(23, 3), (42, 0)], locks_a, locks_b, noise_px)


def _make_at(db, truth, locks_a, locks_b, noise_px):
    rng = np.random.default_rng(0)
    sks = [
        _sketch_from_db(db, *truth[0], locks_a, 10, rng, noise_px, 23),
        _sketch_from_db(db, *truth[1], locks_b, 50, rng, noise_px, 31),
    ]
    sk = Sketches(tuple(sks), db.lock_ids, 16)
    return sk, MatchProject().compute(db, sk, ctx=CTX)["projection"]


@pytest.fixture(scope="module")
def setup():
    db = synthetic_db(60, 5, 6, 16, seed=5)
    sk, proj = _make(db, [1, 2, 3], [2, 3], 2.0)
    return db, sk, proj, [(23, 3), (42, 0)]


def test_projection_shapes(setup):
    db, sk, proj, _ = setup
    assert proj.uv.shape == (2, 60, 5, 6, 17, 2) and proj.uv.dtype == np.float32
    assert proj.codes.shape == (2, 6, 16, 300) and proj.codes.dtype == np.uint16
    assert proj.behind.tolist() == [0, 0]
    uv, _ = project(np.asarray(db.points[7, 2, 3], np.float64), CAM)
    assert np.allclose(proj.uv[0, 7, 2, 3], uv, atol=1e-3)


@pytest.mark.parametrize("mode", ["per_lock", "joint"])
def test_retrieves_the_projected_noisy_frame(setup, mode):
    """Sketches made by projecting known frames with a few pixels of noise, resampled from
    23 and 31 points, retrieve those frames. Jointly: 3 and 2 locks at 2 px. On its own a
    single lock is ambiguous (its swing toward the camera is invisible), so per lock the
    sketched locks are ones swinging across the view, at 1 px."""
    db, sk, proj, truth = setup
    if mode == "per_lock":  # locks facing the camera, whose swings show in the image
        sk, proj = _make(db, [2, 3], [2, 3], 2.0)
    mr = MatchFind().compute(proj, sk, th=0.6, mode=mode, ctx=CTX)["matches"]
    for m, (s, f) in enumerate(truth):
        for k in sk.sketches[m].lock_index:
            assert (mr.sequence[m, k], mr.frame[m, k]) == (s, f)
            assert mr.under_threshold[m, k] and 0 < mr.error[m, k] < 0.2
    rows = mr.report_entries()["matches"]
    assert len(rows) == sum(len(x.lock_ids) for x in sk.sketches)
    assert rows[0]["key_frame"] == 10 and (rows[0]["sequence"], rows[0]["frame"]) == truth[0]
    assert set(rows[0]) == {"key_frame", "lock", "sequence", "frame", "error", "under_threshold"}


def test_unsketched_follow_nearest_sketched(setup):
    db, sk, proj, _ = setup
    mr = MatchFind().compute(proj, sk, th=0.6, mode="per_lock", ctx=CTX)["matches"]
    roots = proj.roots
    for m, s in enumerate(sk.sketches):
        for k in range(6):
            if k in s.lock_index:
                assert mr.follows[m, k] == k and mr.sketched[m, k]
            else:
                near = s.lock_index[np.argmin(np.linalg.norm(roots[s.lock_index] - roots[k], axis=1))]
                assert mr.follows[m, k] == near and mr.sequence[m, k] == mr.sequence[m, near]


def test_no_candidate_under_threshold_flagged_best_given(setup):
    db, sk, proj, _ = setup
    ctx = EvalContext("find")
    mr = MatchFind().compute(proj, sk, th=0.01, mode="joint", ctx=ctx)["matches"]
    assert not mr.under_threshold.any()
    assert (mr.sequence[0, 1], mr.frame[0, 1]) == (23, 3)  # still the best one
    assert ctx.warnings and "no database frame" in ctx.warnings[0]
    assert all(r["under_threshold"] is False for r in mr.report_entries()["matches"])


@pytest.mark.parametrize("th", [0.05, 0.3, 1.0, 3.14])
def test_fast_search_equals_plain_loop(setup, th):
    db, sk, proj, _ = setup
    rng = np.random.default_rng(9)
    ang = rng.uniform(-np.pi, np.pi, (1, 16)) * 0.2 + np.pi / 2  # some arbitrary hanging shape
    for locks in (np.array([2]), np.array([0, 3])):
        a = np.repeat(ang, len(locks), 0)
        fast = search(proj.codes[0], exact_angles_from_uv(proj.uv[0]), locks, a, th)
        ref = search_loop_reference(proj.uv[0], locks, a, th)
        assert fast[0] == ref[0] and fast[2] == ref[2] and np.isclose(fast[1], ref[1], rtol=0, atol=1e-12)


def test_unit_errors_give_every_units_best_error_and_agree_with_the_choice(setup):
    db, _, _, _ = setup
    sk, proj = _make(db, [2, 3], [2, 3], 2.0)
    mr = MatchFind().compute(proj, sk, th=0.6, mode="per_lock", ctx=CTX)["matches"]
    assert mr.unit_errors.shape == (2, 60, 6)
    for m, sketch in enumerate(sk.sketches):
        for j, k in enumerate(sketch.lock_index.tolist()):
            # the plain definition: each unit's best frame by Eq. 1 for this lock alone
            exact = exact_angles_from_uv(proj.uv[m])(np.arange(300), np.array([k]))[:, 0]  # (N, L)
            err, _ = eq1(sketch.angles()[j][None], exact, 0.6)
            best = err.reshape(60, 5).min(axis=1)
            assert np.allclose(mr.unit_errors[m, :, k], best, atol=2e-4)
            assert int(np.argmin(mr.unit_errors[m, :, k])) == mr.sequence[m, k]
        unsketched = [k for k in range(6) if k not in sketch.lock_index]
        assert np.all(np.isnan(mr.unit_errors[m][:, unsketched]))


def test_strict_refuses_a_lock_no_candidate_matches_within_th(setup):
    from hairgraph import NodeInputError

    db, sk, proj, _ = setup
    lax = MatchFind().compute(proj, sk, th=0.01, mode="per_lock", strict=False, ctx=EvalContext("find"))["matches"]
    assert not lax.under_threshold.any()  # not strict: the best is kept, flagged
    first = int(sk.sketches[0].lock_index[0])
    with pytest.raises(NodeInputError) as e:
        MatchFind().compute(proj, sk, th=0.01, mode="per_lock", strict=True, ctx=EvalContext("find"))
    msg = str(e.value)
    assert "\n" not in msg
    assert f"key frame 10, lock {db.lock_ids[first]}:" in msg and "th=0.01" in msg
    assert f"{lax.error[0, first]:.4f} rad" in msg


def test_strict_passes_when_every_lock_is_under_threshold(setup):
    db, sk, proj, truth = setup
    ctx = EvalContext("find")
    mr = MatchFind().compute(proj, sk, th=0.6, mode="joint", strict=True, ctx=ctx)["matches"]
    assert mr.under_threshold[mr.sketched].all() and not ctx.warnings
    assert (mr.sequence[0, 1], mr.frame[0, 1]) == truth[0]
