"""Presets: parameter presets for one node type, subgraph presets used as one node."""

from __future__ import annotations

import json

import pytest

from hairgraph import InputError
from hairgraph.fileformat import dumps, load, save
from hairgraph.graph import Graph
from hairgraph.presets import load_presets_into, subgraph_preset_from

PARAMS_PRESET = {
    "format": "hgpreset",
    "version": 1,
    "kind": "params",
    "name": "big",
    "node_type": "test.add",
    "params": {"k": 100.0},
}

SUBGRAPH_PRESET = {
    "format": "hgpreset",
    "version": 1,
    "kind": "subgraph",
    "name": "plus_two_steps",
    "type_id": "preset.plus_two_steps",
    "doc": "x + first + second",
    "nodes": {
        "first": {"type": "test.add", "params": {"k": 1.0}},
        "second": {"type": "test.add", "params": {"k": 10.0}},
    },
    "edges": [["first", "out", "second", "a"]],
    "inputs": {"x": ["first", "a"]},
    "outputs": {"y": ["second", "out"]},
    "params": {"step": ["second", "k"]},
}


def _write(folder, name, doc):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(json.dumps(doc))


def test_parameter_preset_applies_validated_values(registry, tmp_path):
    _write(tmp_path, "big.hgpreset", PARAMS_PRESET)
    load_presets_into(registry, tmp_path)
    g = Graph(registry)
    g.add("test.add", "a")
    g.apply_preset("a", "big")
    assert g.get("a.k") == 100.0
    with pytest.raises(InputError, match="no parameter preset"):
        g.apply_preset("a", "missing")


def test_subgraph_preset_is_one_node_in_a_graph_and_round_trips(registry, tmp_path):
    graphs = tmp_path / "graphs"
    _write(graphs / "presets", "plus.hgpreset", SUBGRAPH_PRESET)
    load_presets_into(registry, graphs / "presets")
    nt = registry.get("preset.plus_two_steps")
    assert list(nt.inputs) == ["x"] and list(nt.outputs) == ["y"] and nt.params["step"].default == 10.0
    g = Graph(registry)
    g.add("test.source", "s", value=5.0)
    g.add("preset.plus_two_steps", "p", step=20.0)
    g.connect("s.out", "p.x")
    assert g.evaluate("p.y") == 5 + 1 + 20
    save(g, graphs / "uses_preset.hgraph")
    # the file finds its preset in presets/ beside it, with a plain registry
    plain = registry.child()
    plain._types.pop("preset.plus_two_steps")
    g2 = load(graphs / "uses_preset.hgraph", plain)
    assert dumps(g2) == dumps(g) and g2.evaluate("p.y") == 26.0


def test_selection_saved_as_subgraph_preset(registry, tmp_path):
    g = Graph(registry)
    g.add("test.source", "s", value=1.0)
    g.add("test.add", "a", k=2.0)
    g.add("test.add", "b", k=3.0)
    g.add("test.add", "c")
    g.connect("s.out", "a.a")
    g.connect("a.out", "b.a")
    g.connect("b.out", "c.a")
    doc = subgraph_preset_from(g, ["a", "b"], "two_adds")
    _write(tmp_path, "two.hgpreset", doc)
    load_presets_into(registry, tmp_path)
    h = Graph(registry)
    h.add("test.source", "s", value=1.0)
    h.add("preset.two_adds", "p")
    h.connect("s.out", "p.a_a")
    assert h.evaluate("p.b_out") == g.evaluate("b.out") == 6.0


@pytest.mark.parametrize(
    "over,match",
    [
        ({"kind": "macro"}, "'kind'"),
        ({"type_id": "mesh.load_head"}, "preset.name"),
        ({"nodes": {"first": {"type": "os.system"}}}, "unknown node type"),
        ({"inputs": {"x": ["nowhere", "a"]}}, "not a free input"),
        ({"outputs": {}}, "at least one output"),
        ({"name": "../evil"}, "slug"),
        ({"version": 7}, "newer hairgraph"),
    ],
)
def test_bad_presets_are_refused_with_the_file_named(registry, tmp_path, over, match):
    _write(tmp_path, "bad.hgpreset", {**SUBGRAPH_PRESET, **over})
    with pytest.raises(InputError, match=match) as e:
        load_presets_into(registry, tmp_path)
    assert "bad.hgpreset" in str(e.value)


def test_shipped_presets_load_and_a_graph_can_use_them(tmp_path):
    from hairgraph.catalog import default_registry
    from hairgraph.fileformat import graph_registry_for
    from tests.conftest import ROOT

    reg = graph_registry_for(ROOT / "graphs" / "any.hgraph", default_registry())
    assert "soft_hair" in reg.param_presets["hair.build_strands"]
    nt = reg.get("preset.character_hair")
    assert set(nt.outputs) == {"model", "head"} and nt.params["links"].default == 16
    g = Graph(reg)
    g.add("preset.character_hair", "hair", links=4)
    model = g.evaluate("hair.model")
    assert model.n_links == 4 and model.n_locks >= 20
    g2 = Graph(reg)
    g2.add("hair.build_strands", "strands")
    g2.apply_preset("strands", "soft_hair")
    assert g2.get("strands.stiffness") == 0.012


def test_subgraph_preset_fields_are_declared_on_the_node_type(registry, tmp_path):
    import dataclasses

    from hairgraph.schema import NodeType

    declared = {f.name: f.default for f in dataclasses.fields(NodeType)}
    assert declared["content_hash"] == "" and declared["preset_document"] is None
    code = registry.get("test.add")
    assert code.content_hash == "" and code.preset_document is None
    _write(tmp_path, "plus.hgpreset", SUBGRAPH_PRESET)
    load_presets_into(registry, tmp_path)
    nt = registry.get("preset.plus_two_steps")
    assert len(nt.content_hash) == 16 and nt.preset_document["type_id"] == "preset.plus_two_steps"
    # editing the preset changes the hash (it is part of its nodes' cache keys)
    _write(tmp_path, "plus.hgpreset", {**SUBGRAPH_PRESET, "doc": "edited"})
    load_presets_into(registry, tmp_path)
    assert registry.get("preset.plus_two_steps").content_hash != nt.content_hash
