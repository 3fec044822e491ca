"""The motion database on disk: compact, faithful where matching looks, refuses junk."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.sim._db_io import load_motion_db, oct_decode, oct_encode, save_motion_db
from hairgraph_nodes.sim.load_db import LoadDB
from hairgraph_nodes.sim.save_db import SaveDB
from tests.support.sim_fixtures import designs, simulate


@pytest.fixture(scope="session")
def db(hair):
    imp = designs(
        [
            {"kind": "wind", "direction": [1, 0, 0.3], "magnitude": 4.0},
            {"kind": "force", "direction": [0, 0, 1], "magnitude": 3e-3, "region": "tip"},
            {"kind": "head_move", "rotation_deg": [0, 35, 0], "duration": 0.3},
        ]
    )
    return simulate(hair, imp, duration=1.0)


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


def test_nodes_save_under_out_and_load_back(db, tmp_path):
    out = tmp_path / "out"
    path = SaveDB().compute(db, file="dbs/demo.hgdb", ctx=EvalContext("save", out_dir=out))["path"]
    assert path.startswith(str(out))
    ctx = EvalContext("load", base_dir=out)
    loaded = LoadDB().compute(file="dbs/demo.hgdb", ctx=ctx)["db"]
    assert loaded.points.shape == db.points.shape
    assert LoadDB().fingerprint({"file": "dbs/demo.hgdb"}, ctx) is not None


@pytest.mark.parametrize("content", [b"", b"not a zip", b"PK\x03\x04garbage"])
def test_junk_files_are_refused(tmp_path, content):
    (tmp_path / "bad.hgdb").write_bytes(content)
    with pytest.raises(NodeInputError, match="bad.hgdb"):
        LoadDB().compute(file="bad.hgdb", ctx=EvalContext("load", base_dir=tmp_path))
