"""match.find: the key frames' units and frames retrieved, unsketched locks following, the threshold rule."""

import dataclasses

import numpy as np
import pytest

from hairgraph import EvalContext
from hairgraph_nodes.match._eq1 import eq1, exact_angles_from_uv
from hairgraph_nodes.match.find import MatchFind
from tests.support.match_scenes import CTX, make_scene


@pytest.mark.parametrize("mode", ["per_lock", "joint"])
def test_retrieves_the_projected_noisy_frame(setup, mode):
    """Sketches made by projecting known frames with a few pixels of noise, resampled from
    23 and 31 points, retrieve those frames. Jointly: 3 and 2 locks at 2 px. On its own a
    single lock is ambiguous (its swing toward the camera is invisible), so per lock the
    sketched locks are ones swinging across the view, at 1 px."""
    db, sk, proj, truth = setup
    if mode == "per_lock":  # locks facing the camera, whose swings show in the image
        sk, proj = make_scene(db, [2, 3], [2, 3], 2.0)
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


def test_unit_errors_give_every_units_best_error_and_agree_with_the_choice(setup):
    db, _, _, _ = setup
    sk, proj = make_scene(db, [2, 3], [2, 3], 2.0)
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


def _errors(proj, m, locks, angles, th):
    """Every candidate's exact Eq. 1 error for key m's ``locks`` ((J,) int, their sketch
    ``angles`` (J, L)) jointly, and whether it is under th: (N,) float64, (N,) bool."""
    exact = exact_angles_from_uv(proj.uv[m])
    err, ok = eq1(angles[None], exact(np.arange(proj.uv.shape[1] * proj.uv.shape[2]), locks), th)
    return err.mean(axis=1), ok.all(axis=1)


def _with_speeds(proj, speed):
    return dataclasses.replace(proj, hair_speed=np.asarray(speed, np.float32).reshape(proj.uv.shape[1:3]))


def test_near_ties_go_to_the_stillest_frame_and_no_further(setup):
    """Within tie_tolerance of Eq. 1's best error, the frame whose hair moves least wins;
    a stiller frame further off never does, and 0 gives Eq. 1's best (the paper). A
    loose th lets many frames qualify in this small random database."""
    _, sk, proj, truth = setup
    th = 3.0
    e, ok = _errors(proj, 0, sk.sketches[0].lock_index, sk.sketches[0].angles(), th)
    order = np.flatnonzero(ok)[np.argsort(e[ok], kind="stable")]
    best, second, far = order[0], order[1], order[len(order) // 2]
    gap, far_gap = e[second] - e[best], e[far] - e[best]
    assert 0 < gap < far_gap and best == truth[0][0] * 5 + truth[0][1]
    speed = np.full(e.shape, 0.5)
    speed[best], speed[second], speed[far] = 1.0, 0.2, 0.0
    still = _with_speeds(proj, speed)

    def chosen(tol):
        mr = MatchFind().compute(still, sk, th=th, mode="joint", tie_tolerance=tol, ctx=CTX)["matches"]
        k = int(sk.sketches[0].lock_index[0])
        return int(mr.sequence[0, k]) * 5 + int(mr.frame[0, k]), float(mr.error[0, k])

    assert chosen(0.0) == (best, pytest.approx(e[best]))
    assert chosen(0.5 * gap)[0] == best  # the second is not within the tolerance
    assert chosen(0.5 * (gap + far_gap)) == (second, pytest.approx(e[second]))
    assert chosen(1.01 * far_gap)[0] == far
    # without hair speeds (a projection made elsewhere) there is nothing to break ties by
    unknown = dataclasses.replace(proj, hair_speed=None)
    mr = MatchFind().compute(unknown, sk, th=th, mode="joint", tie_tolerance=1.0, ctx=CTX)["matches"]
    assert mr.sequence[0, sk.sketches[0].lock_index[0]] == truth[0][0]


@pytest.mark.parametrize("th", [3.0, 0.01], ids=["under_th", "none_under_th"])
@pytest.mark.parametrize("mode", ["per_lock", "joint"])
def test_the_tie_break_finds_what_scoring_every_candidate_finds(setup, mode, th):
    """The screened search's stillest-within-tolerance choice is the one an exhaustive
    pass over every candidate gives, for random hair speeds; where no candidate is under
    th, among every candidate within the tolerance of the smallest error."""
    _, sk, proj, _ = setup
    rng = np.random.default_rng(3)
    speed = rng.random(proj.uv.shape[1] * proj.uv.shape[2])
    still = _with_speeds(proj, speed)
    tol = 0.05
    mr = MatchFind().compute(still, sk, th=th, mode=mode, tie_tolerance=tol, ctx=CTX)["matches"]
    for m, s in enumerate(sk.sketches):
        groups = [s.lock_index] if mode == "joint" else [s.lock_index[j : j + 1] for j in range(len(s.lock_index))]
        for j, locks in enumerate(groups):
            angles = s.angles() if mode == "joint" else s.angles()[j : j + 1]
            e, o = _errors(proj, m, locks, angles, th)
            if not o.any():  # none under th: by error alone
                o = np.ones_like(o)
            assert mr.under_threshold[m, int(locks[0])] == (th > 1)
            near = np.flatnonzero(o & (e <= e[o].min() + tol))
            want = near[np.lexsort((near, e[near], speed[near]))[0]]
            k = int(locks[0])
            assert int(mr.sequence[m, k]) * 5 + int(mr.frame[m, k]) == want


def test_a_graph_saved_before_the_tie_break_keeps_eq1s_best(tmp_path):
    import hairgraph
    from tests.conftest import ROOT
    from tests.support.old_saves import saved_before

    assert hairgraph.load(ROOT / "graphs" / "head_turn.hgraph").get("find.tie_tolerance") > 0
    old = saved_before(tmp_path, "head_turn", "find", 3, ("tie_tolerance",))
    assert hairgraph.load(old).get("find.tie_tolerance") == 0.0
