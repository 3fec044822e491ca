"""The generators under tools/ still make the files the project ships: each, run into a
temporary folder, reproduces the checked-in layouts, built-in heads, example graphs and
their sketches (a change to a generator, or to what it calls, must come with the files it
now makes; a hand edit of a generated file must go into its generator)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import ROOT
from tests.support.tools import load_tool

GRAPHS = ROOT / "graphs"
LAYOUTS = ROOT / "nodes" / "hair" / "layouts"
ASSETS = ROOT / "nodes" / "mesh" / "assets"


def _json(path):
    return json.loads(path.read_text(encoding="utf-8"))


def test_make_layouts_reproduces_the_builtin_layouts(tmp_path):
    load_tool("make_layouts").main(tmp_path)
    for name in ("default.json", "second.json"):
        assert _json(tmp_path / name) == _json(LAYOUTS / name), name


def test_make_builtin_heads_reproduces_the_meshes_and_faces(tmp_path):
    from PIL import Image

    load_tool("make_builtin_heads").main(tmp_path)
    for style in ("head", "head2"):
        assert (tmp_path / f"{style}.ply").read_bytes() == (ASSETS / f"{style}.ply").read_bytes(), style
        made, shipped = tmp_path / f"{style}_face.png", ASSETS / f"{style}_face.png"
        if made.read_bytes() != shipped.read_bytes():  # another PNG encoder: the same pixels will do
            np.testing.assert_array_equal(np.asarray(Image.open(made)), np.asarray(Image.open(shipped)))


def test_make_motion_db_reproduces_its_graph(tmp_path):
    # It only writes the graph; running that graph (the simulations) is test_example_graphs'.
    load_tool("make_motion_db").main(tmp_path)
    assert _json(tmp_path / "motion_db.hgraph") == _json(GRAPHS / "motion_db.hgraph")


def test_make_graphs_reproduces_the_example_graphs_and_their_sketches(tmp_path):
    load_tool("make_graphs").main(tmp_path)
    made = sorted(p.name for p in (tmp_path / "sketches").iterdir())
    shipped = sorted(p.name for p in (GRAPHS / "sketches").iterdir())
    assert made == shipped
    for name in made:
        a, b = tmp_path / "sketches" / name, GRAPHS / "sketches" / name
        if name.endswith(".json"):
            assert _json(a) == _json(b), name
        else:  # the SVG key (its sidecar is the .svg.json above)
            assert a.read_text(encoding="utf-8") == b.read_text(encoding="utf-8"), name
    for name in ("wind_demo.hgraph", "head_turn.hgraph", "second_character.hgraph"):
        assert _json(tmp_path / name) == _json(GRAPHS / name), name


@pytest.mark.parametrize("name", ["make_graphs", "make_layouts", "make_builtin_heads", "make_motion_db"])
def test_generators_say_how_to_run_them(name):
    doc = load_tool(name).__doc__
    assert f"tools/{name}.py" in doc and "--out" in doc
