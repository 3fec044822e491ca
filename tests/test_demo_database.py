"""The demo's motion database on disk: under the paper's 5 MB, and every sketch still
matches the same unit and frame after the round trip through the file."""

from __future__ import annotations

from hairgraph import EvalContext
from hairgraph.evaluate import Evaluator
from hairgraph.fileformat import load
from hairgraph_nodes.match.find import MatchFind
from hairgraph_nodes.match.project import MatchProject
from hairgraph_nodes.sim._db_io import load_motion_db, save_motion_db
from tests.conftest import ROOT


def test_demo_database_under_5_mb_with_the_same_matches(tmp_path):
    g = load(ROOT / "graphs" / "wind_demo.hgraph")
    ev = Evaluator(g)
    db, sketches, matches = ev.pull("sim.db", "sketches.sketches", "find.matches")
    assert db.n_units >= 256 and len(db.lock_ids) == 31
    size = save_motion_db(db, tmp_path / "demo.hgdb")
    assert size < 5_000_000, f"{size / 1e6:.2f} MB"
    back = load_motion_db(tmp_path / "demo.hgdb")
    ctx = EvalContext("t")
    projection = MatchProject().compute(db=back, sketches=sketches, **g.nodes["project"].params, ctx=ctx)["projection"]
    again = MatchFind().compute(projection=projection, sketches=sketches, **g.nodes["find"].params, ctx=ctx)["matches"]

    def choices(m):
        return [(r["key_frame"], r["lock"], r["sequence"], r["frame"]) for r in m.report_entries()["matches"]]

    assert choices(again) == choices(matches)
