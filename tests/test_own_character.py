"""A user's own head, as heads come from other tools (another unit, off-centre, not
watertight, in each file format), through wind_demo with ``fit_height`` and
``fit_to_head``: every root within 1 mm of the head's surface and no more than 1% of the
finished shot's centerline points (past the first two) more than 1 mm inside the head."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import hairgraph
from hairgraph.evaluate import Evaluator
from tests.conftest import ROOT
from tests.support import quality as q

SMALL = {  # a small database: the rules, not the look, are under test
    "impulses.grid_directions": 2,
    "impulses.grid_strengths": [1.0, 2.0],
    "impulses.grid_elevations_deg": [0.0],
    "impulses.grid_starts": [0.0],
    "sim.duration": 0.5,
}


def users_head() -> trimesh.Trimesh:
    """The second built-in head as someone's file: 27 units tall, off-centre, a few
    faces missing (not watertight), a hair clip at the back as a second part."""
    m = trimesh.load(ROOT / "nodes" / "mesh" / "assets" / "head2.ply", process=False)
    m = trimesh.Trimesh(m.vertices * 137.0 + [40.0, -12.0, 7.5], m.faces[10:], process=False)
    assert not m.is_watertight
    clip = trimesh.creation.icosphere(subdivisions=2, radius=3.0)
    clip.apply_translation([40.0, -8.0, -5.5])  # at the back of the head
    return trimesh.util.concatenate([m, clip])


@pytest.mark.parametrize("ext", ["obj", "glb", "ply", "stl"])
def test_own_head_through_wind_demo(tmp_path, ext):
    path = tmp_path / f"head.{ext}"
    users_head().export(path)
    g = hairgraph.load(ROOT / "graphs" / "wind_demo.hgraph")
    for k, v in SMALL.items():
        g.set(k, v)
    g.set("head.path", str(path))
    g.set("head.fit_height", 0.2)
    g.set("head.recenter", True)
    g.set("strands.fit_to_head", True)
    r = Evaluator(g).evaluate(["head.head", "strands.model", "transition.animation"])
    assert r.ok, r.errors
    head, model, anim = r.outputs["head"]["head"], r.outputs["strands"]["model"], r.outputs["transition"]["animation"]
    assert np.ptp(head.vertices[:, 1]) == pytest.approx(0.2, rel=1e-9)
    assert np.abs(head.vertices.min(0) + head.vertices.max(0)).max() < 1e-9  # recentred
    roots = np.asarray(model.rest_points[:, 0], np.float64)
    assert np.abs(q.signed_distance(roots, head.vertices, head.faces)).max() < 1e-3
    assert q.inside_stats(anim, head)["inside_fraction"] <= 0.01
