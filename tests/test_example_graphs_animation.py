"""The three sketch-to-animation example graphs run headless (reduced database) through
``hairgraph run``, and their report.json lists one match per key frame and sketched lock."""

import json
from pathlib import Path

import numpy as np
import pytest

import hairgraph
from hairgraph.cli import main
from hairgraph.evaluate import Evaluator
from tests.support.small_graphs import set_args, small_graph

GRAPHS = Path(__file__).resolve().parent.parent / "graphs"
# The graphs' own test overrides: 8 wind designs, half a second, 8 links, small frames


def sketched(graph: str) -> list[tuple[int, str]]:
    g = hairgraph.load(GRAPHS / graph)
    rows = []
    for p in g.get("sketches.paths"):
        path = GRAPHS / p
        doc = json.loads((path.with_name(path.name + ".json") if path.suffix == ".svg" else path).read_text())
        if path.suffix == ".svg":
            import re

            locks = re.findall(r'<path id="([^"]+)"', path.read_text())
        else:
            locks = list(doc["strands"])
        rows += [(doc["frame"], lock) for lock in locks]
    return sorted(rows)


@pytest.mark.parametrize("graph", ["wind_demo.hgraph", "head_turn.hgraph", "second_character.hgraph"])
def test_graph_runs_headless_and_reports_matches(graph, tmp_path):
    args = ["run", str(GRAPHS / graph), "--out", str(tmp_path), "--no-cache", "--quiet", *set_args(GRAPHS / graph)]
    assert main(args) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    rows = report["matches"]
    assert sorted((r["key_frame"], r["lock"]) for r in rows) == sketched(graph)
    for r in rows:
        assert set(r) == {"key_frame", "lock", "sequence", "frame", "error", "under_threshold"}
        assert 0 <= r["sequence"] < 8 * 2 and 0 <= r["frame"] < 5 and r["error"] >= 0
    ids = {n["id"] for n in report["nodes"]}
    assert {"project", "find", "deform", "transition", "twos"} <= ids


def test_wind_demo_animation_and_changing_c_rematches_nothing():
    g = small_graph(GRAPHS / "wind_demo.hgraph")
    ev = Evaluator(g)
    r = ev.evaluate(["twos.held"])
    assert r.ok, r.errors
    anim = r.outputs["transition"]["animation"]
    assert anim.points.shape == (120, 31, 9, 3) and anim.camera.n_frames == 120
    assert np.all(np.isfinite(anim.points))
    seg = np.linalg.norm(np.diff(anim.points.astype(np.float64), axis=2), axis=-1)
    assert np.allclose(seg, seg[0], rtol=1e-4)  # every lock keeps its link lengths on every frame
    assert r.outputs["twos"]["held"].drawing[:4].tolist() == [0, 0, 2, 2]
    g.set("transition.c", 0.25)
    r2 = ev.evaluate(["twos.held"])
    recomputed = {nid for nid, st in r2.stats.items() if st.cached is None}
    assert recomputed == {"transition", "twos"}


def test_an_unchanged_rerun_reports_every_node_and_the_matches(tmp_path):
    args = ["run", str(GRAPHS / "wind_demo.hgraph"), "--cache", str(tmp_path / "cache"), "--quiet"]
    args += set_args(GRAPHS / "wind_demo.hgraph")
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 0
    cold = json.loads((out / "report.json").read_text())
    assert main([*args, "--out", str(out)]) == 0  # the same run again: nothing to do
    warm = json.loads((out / "report.json").read_text())
    assert [n["id"] for n in warm["nodes"]] == [n["id"] for n in cold["nodes"]]  # every node, in order
    assert len(warm["nodes"]) == len(hairgraph.load(GRAPHS / "wind_demo.hgraph").nodes)
    assert all(n["cached"] for n in warm["nodes"])
    assert warm["matches"] == cold["matches"] and warm["matches"]
