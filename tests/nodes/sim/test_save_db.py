"""sim.save_db: the database saved under --out (and sim.load_db reading it back)."""

from __future__ import annotations

from hairgraph import EvalContext
from hairgraph_nodes.sim.load_db import LoadDB
from hairgraph_nodes.sim.save_db import SaveDB


def test_nodes_save_under_out_and_load_back(db, tmp_path):
    out = tmp_path / "out"
    path = SaveDB().compute(db, file="dbs/demo.hgdb", ctx=EvalContext("save", out_dir=out))["path"]
    assert path.startswith(str(out))
    ctx = EvalContext("load", base_dir=out)
    loaded = LoadDB().compute(file="dbs/demo.hgdb", ctx=ctx)["db"]
    assert loaded.points.shape == db.points.shape
    assert LoadDB().fingerprint({"file": "dbs/demo.hgdb"}, ctx) is not None
