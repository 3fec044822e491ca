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
from tests.support.tools import load_tool

SMALL = {  # a small database: the rules, not the look, are under test
    "impulses.grid_directions": 2,
    "impulses.grid_strengths": [1.0, 2.0],
    "impulses.grid_elevations_deg": [0.0],
    "impulses.grid_starts": [0.0],
    "sim.duration": 0.5,
}


def users_head() -> trimesh.Trimesh:
    """The second built-in head (its head part, without the neck) as someone's file: 27
    units tall, off-centre, a few faces missing (not watertight), a hair clip at the back
    as a second part."""
    from hairgraph_nodes.mesh.load_head import builtin_head_part

    v, f = builtin_head_part("builtin:head2")
    m = trimesh.Trimesh(v * 137.0 + [40.0, -12.0, 7.5], f[10:], process=False)
    assert not m.is_watertight
    clip = trimesh.creation.icosphere(subdivisions=2, radius=3.0)
    clip.apply_translation([40.0, -8.0, -5.5])  # at the back of the head
    return trimesh.util.concatenate([m, clip])


def wind_demo_on(path):
    """wind_demo (small database) on the head file at ``path``, as a user would set it up."""
    g = hairgraph.load(ROOT / "graphs" / "wind_demo.hgraph")
    for k, v in SMALL.items():
        g.set(k, v)
    g.set("head.path", str(path))
    g.set("head.fit_height", 0.2)
    g.set("head.recenter", True)
    g.set("strands.fit_to_head", True)
    g.set("sketches.paths", g.get("sketches.paths")[:2])  # two keys: the head, not the sketches, is under test
    return g


@pytest.mark.parametrize("ext", ["obj", "glb", "ply", "stl"])
def test_own_head_through_wind_demo(tmp_path, ext):
    path = tmp_path / f"head.{ext}"
    users_head().export(path)
    g = wind_demo_on(path)
    r = Evaluator(g).evaluate(["head.head", "strands.model", "transition.animation"])
    assert r.ok, r.errors
    head, model, anim = r.outputs["head"]["head"], r.outputs["strands"]["model"], r.outputs["transition"]["animation"]
    assert np.ptp(head.vertices[:, 1]) == pytest.approx(0.2, rel=1e-9)
    assert np.abs(head.vertices.min(0) + head.vertices.max(0)).max() < 1e-9  # recentred
    roots = np.asarray(model.rest_points[:, 0], np.float64)
    assert np.abs(q.signed_distance(roots, head.vertices, head.faces)).max() < 1e-3
    assert q.inside_stats(anim, head)["inside_fraction"] <= 0.01


def test_a_textured_glb_heads_colours_appear_in_the_rendered_frame(tmp_path):
    """A user's GLB head with a green base-colour texture: the key frame drawn by
    render.toon shows that green on the face (lit and in shadow), not the flat skin."""
    import dataclasses

    from PIL import Image

    maker = load_tool("make_user_head")
    path = tmp_path / "head.glb"
    maker.write_user_head(path, texture=np.full((64, 64, 3), (40, 200, 60), np.uint8))
    g = wind_demo_on(path)
    report = load_tool("quality_report")
    head, shown = g.evaluate("head.head", "twos.held")
    assert head.texture is not None and head.uv is not None
    image = report.render_key_frames(g, shown, head, [0], full=False)[0]
    px = image.reshape(-1, 3).astype(int)
    green = (px[:, 1] > px[:, 0] + 60) & (px[:, 1] > px[:, 2] + 60)
    assert green.sum() > 2000  # the face, in the texture's colour under the bands
    plain = report.render_key_frames(g, shown, dataclasses.replace(head, uv=None, texture=None), [0], full=False)[0]
    p2 = plain.reshape(-1, 3).astype(int)
    assert ((p2[:, 1] > p2[:, 0] + 60) & (p2[:, 1] > p2[:, 2] + 60)).sum() == 0
    Image.fromarray(image)  # a valid image
