"""deform.rbf: paper Eq. 3 by hand, sketch angles followed, segment lengths kept to 1e-6."""

import numpy as np

from hairgraph import EvalContext
from hairgraph.types.sketch import MatchResult, Sketch, Sketches, wrap_angle
from hairgraph_nodes.camera._pinhole import make_camera, project
from hairgraph_nodes.deform._bend import bend, projected_angles, solve_phi
from hairgraph_nodes.deform._rbf import gaussian, rbf_correction, rbf_weights
from hairgraph_nodes.deform.rbf import DeformRBF
from hairgraph_nodes.match._synthetic import synthetic_db

CAM = make_camera([0.05, 0.0, 0.5], [0.0, -0.05, 0.0], [0.0, 1.0, 0.0], 30.0, 1280, 720)
TOL_RAD = 1e-4  # the stated tolerance: deformed key-frame angles within 1e-4 rad of the sketch's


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


def test_bend_keeps_lengths_and_hits_target_angles():
    rng = np.random.default_rng(0)
    pts = np.cumsum(rng.normal(0.0, 0.01, (4, 9, 3)) + [0.0, -0.01, 0.0], axis=1)
    target = projected_angles(pts, CAM) + rng.uniform(-0.8, 0.8, (4, 8))
    phi = solve_phi(pts, target, CAM)
    out, _ = bend(pts, phi, CAM)
    l0 = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
    assert np.abs(np.linalg.norm(np.diff(out, axis=1), axis=-1) / l0 - 1).max() < 1e-12
    assert np.abs(wrap_angle(projected_angles(out, CAM) - target)).max() < 1e-9


def test_deform_follows_sketch_and_keeps_lengths():
    S, F, K, L = 6, 5, 4, 12
    db = synthetic_db(S, F, K, L, seed=3)
    # the animator bends locks 1 and 2 of a database frame by a smooth sweep, and draws them
    s_uv, _ = project(np.asarray(db.points[2, 1], np.float64), CAM)
    ang = projected_angles(np.asarray(db.points[2, 1], np.float64), CAM)[[1, 2]] + np.linspace(0, 0.6, L) * [[1], [-1]]
    seg = np.linalg.norm(np.diff(s_uv[[1, 2]], axis=1), axis=-1).mean(1, keepdims=True)
    pts = np.concatenate(
        [s_uv[[1, 2], :1], s_uv[[1, 2], :1] + np.cumsum(seg[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1), 1)],
        1,
    )
    sk = Sketch(
        frame=20, camera=CAM, lock_ids=("lock_01", "lock_02"), lock_index=np.array([1, 2]), points=pts, raw=tuple(pts)
    )
    sks = Sketches((sk,), db.lock_ids, L)
    seq = np.array([[2, 2, 2, 2]])
    frm = np.array([[1, 1, 1, 1]])
    mr = MatchResult(
        key_frames=np.array([20]),
        sequence=seq,
        frame=frm,
        error=np.zeros((1, K)),
        under_threshold=np.ones((1, K), bool),
        sketched=np.array([[False, True, True, False]]),
        follows=np.array([[1, 1, 2, 2]]),
        lock_ids=db.lock_ids,
        th=0.6,
        mode="per_lock",
    )
    du = DeformRBF().compute(db, sks, mr, r=0.15, smoothing=1e-6, ctx=EvalContext("d"))["units"]
    assert du.points.shape == (1, F, K, L + 1, 3) and du.boundary.shape == (1, F, K, L + 1, 2, 3)
    got = projected_angles(du.points[0, 1, [1, 2]], CAM)
    assert np.abs(wrap_angle(got - sk.angles())).max() < TOL_RAD
    l0 = np.linalg.norm(np.diff(np.asarray(db.points[2], np.float64), axis=2), axis=-1)  # (F, K, L)
    l1 = np.linalg.norm(np.diff(du.points[0], axis=2), axis=-1)
    assert np.abs(l1 / l0 - 1).max() < 1e-6  # every frame, every lock
    assert np.allclose(du.points[0][:, [0, 3]], db.points[2][:, [0, 3]], atol=1e-7)  # unsketched: unbent
    # boundary points stay attached: their distance to the centerline point is kept
    b0 = np.linalg.norm(
        np.asarray(db.boundary[2], np.float64) - np.asarray(db.points[2], np.float64)[..., None, :], axis=-1
    )
    b1 = np.linalg.norm(du.boundary[0] - du.points[0][..., None, :], axis=-1)
    assert np.allclose(b0, b1, atol=1e-9)
    # the bend is spread over the unit: first and last frames are bent too, smoothly
    moved = np.linalg.norm(du.points[0, :, 1, -1] - db.points[2, :, 1, -1], axis=-1)
    assert np.all(moved > 1e-3)
