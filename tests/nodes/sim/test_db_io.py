"""sim._db_io, the motion database on disk: compact, faithful where matching looks, the colliders kept."""

from __future__ import annotations

import numpy as np

from hairgraph_nodes.sim._db_io import load_motion_db, oct_decode, oct_encode, save_motion_db
from tests.support.sim_fixtures import designs, simulate


def _angles(points):
    seg = np.diff(points.astype(np.float64), axis=-2)
    return seg / np.linalg.norm(seg, axis=-1, keepdims=True), np.linalg.norm(seg, axis=-1)


def test_octahedral_directions_round_trip():
    u = np.random.default_rng(0).normal(size=(1000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    back = oct_decode(oct_encode(u))
    assert np.degrees(np.arccos(np.clip((u * back).sum(1), -1, 1))).max() < 0.01


def test_round_trip_keeps_segment_angles_and_lengths(db, tmp_path):
    size = save_motion_db(db, tmp_path / "m.hgdb")
    back = load_motion_db(tmp_path / "m.hgdb")
    raw = db.points.nbytes + db.velocities.nbytes + db.boundary.nbytes
    if db.colliders is not None:  # the head's distance grid travels too (the neck's included)
        raw += db.colliders.sdf.nbytes
    assert size < raw / 8  # the compact encoding
    (d0, l0), (d1, l1) = _angles(db.points), _angles(back.points)
    assert np.degrees(np.arccos(np.clip((d0 * d1).sum(-1), -1, 1))).max() < 0.2
    assert np.abs(l1 / l0 - 1).max() < 1e-5
    assert np.abs(back.velocities - db.velocities).max() < 0.02 * np.abs(db.velocities).max() + 1e-6
    assert np.abs(back.boundary - db.boundary).max() < 2e-3
    assert np.array_equal(back.unit_design, db.unit_design) and back.lock_ids == db.lock_ids
    assert back.designs.names == db.designs.names


def test_the_same_unit_is_nearest_after_the_round_trip(db, tmp_path):
    # a query shape from each unit's middle frame, bent a little: nearest unit and frame by
    # mean segment-angle difference (what matching measures) is the same on both databases
    save_motion_db(db, tmp_path / "m.hgdb")
    back = load_motion_db(tmp_path / "m.hgdb")
    rng = np.random.default_rng(1)
    d0, _ = _angles(db.points)
    d1, _ = _angles(back.points)
    for s in range(db.n_units):
        q = d0[s, 2] + rng.normal(scale=0.05, size=d0[s, 2].shape)
        q /= np.linalg.norm(q, axis=-1, keepdims=True)

        def nearest(d, q=q):
            err = np.arccos(np.clip((d * q).sum(-1), -1, 1)).mean(axis=(-1, -2))
            return np.unravel_index(np.argmin(err), err.shape)

        assert nearest(d0) == nearest(d1)


def test_database_file_keeps_the_colliders(hair, tmp_path):
    db = simulate(hair, designs([{"kind": "wind", "magnitude": 0.0}]), duration=0.25)
    save_motion_db(db, tmp_path / "c.hgdb")
    back = load_motion_db(tmp_path / "c.hgdb")
    # the head grid is stored compactly (every other node, 0.2 mm steps, clamped 1 cm outside):
    # near the head the distances agree to a fraction of a millimetre (0.7 mm worst, by the nose)
    pts = hair.rest_points.reshape(-1, 3)
    pts = pts + np.random.default_rng(0).normal(scale=0.01, size=pts.shape)
    d0, n0 = db.colliders.sdf_distance(pts)
    d1, n1 = back.colliders.sdf_distance(pts)
    near = d0 < 8e-3
    err = np.abs(d1 - d0)[near]
    assert near.sum() > 50 and err.max() < 1e-3 and np.median(err) < 2e-4
    assert back.colliders.names == db.colliders.names
    np.testing.assert_array_equal(back.colliders.capsules, db.colliders.capsules)
    np.testing.assert_array_equal(back.clearance, db.clearance)
    # a file written before contact existed (no collider members) still loads
    import dataclasses

    old = dataclasses.replace(db, colliders=None, clearance=None)
    save_motion_db(old, tmp_path / "old.hgdb")
    back = load_motion_db(tmp_path / "old.hgdb")
    assert back.colliders is None and back.clearance is None
