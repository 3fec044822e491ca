"""The graph model: typed connections, cycles, missing inputs, parameter checks, events."""

from __future__ import annotations

import pytest

from hairgraph import GraphError, ParamError
from hairgraph.graph import Graph


def test_readable_unique_ids(registry):
    g = Graph(registry)
    assert g.add("test.source") == "source"
    assert g.add("test.source") == "source_2"
    assert g.add("test.add", "sum-1") == "sum-1"
    with pytest.raises(GraphError, match="already a node"):
        g.add("test.add", "sum-1")
    with pytest.raises(GraphError, match="slug"):
        g.add("test.add", "bad id!")


def test_wrong_type_is_refused_with_the_types_named(registry):
    g = Graph(registry)
    g.add("test.source", "s")
    g.add("test.sum", "total")
    with pytest.raises(GraphError) as e:
        g.connect("s.out", "total.arr")
    assert "float" in str(e.value) and "ndarray" in str(e.value) and "total" in str(e.value)


def test_cycle_and_double_input_are_refused(registry):
    g = Graph(registry)
    g.add("test.source", "s")
    g.add("test.add", "a")
    g.add("test.add", "b")
    g.connect("s.out", "a.a")
    g.connect("a.out", "b.a")
    with pytest.raises(GraphError, match="cycle"):
        g.connect("b.out", "a.b")
    with pytest.raises(GraphError, match="already connected"):
        g.connect("s.out", "b.a")
    with pytest.raises(GraphError, match="no output"):
        g.connect("s.nope", "b.b")
    with pytest.raises(GraphError, match="no node"):
        g.connect("ghost.out", "b.b")


def test_missing_required_input_is_reported(registry):
    g = Graph(registry)
    g.add("test.add", "a")
    with pytest.raises(GraphError, match="not connected") as e:
        g.validate()
    assert e.value.node == "a" and e.value.field == "a"


@pytest.mark.parametrize(
    "ref,value,match",
    [
        ("s.value", "3", "expected a number"),
        ("s.value", 1e12, "above the maximum"),
        ("s.value", float("nan"), "finite"),
        ("s.nope", 1, "no parameter"),
        ("s.value", True, "expected a number"),
    ],
)
def test_parameter_values_are_checked(registry, ref, value, match):
    g = Graph(registry)
    g.add("test.source", "s")
    with pytest.raises(ParamError, match=match):
        g.set(ref, value)


def test_events_name_what_is_dirty(registry):
    g = Graph(registry)
    events = []
    g.subscribe(lambda ev, info: events.append((ev, set(info["dirty"]))))
    g.add("test.source", "s")
    g.add("test.add", "a")
    g.add("test.add", "other")
    g.connect("s.out", "a.a")
    events.clear()
    g.set("s.value", 5.0)
    assert events == [("param_changed", {"s", "a"})]
    g.remove("a")
    assert events[-1] == ("node_removed", {"a"})
    assert [e.as_list() for e in g.edges] == []


def test_rename_moves_the_wires_and_keeps_the_cache(registry, counter):
    from hairgraph.evaluate import Evaluator

    g = Graph(registry)
    g.add("test.source", "s", value=2.0, counter=counter.path, tag="s")
    g.add("test.add", "a", k=1.0, counter=counter.path, tag="a")
    g.connect("s.out", "a.a")
    ev = Evaluator(g)
    assert ev.pull("a.out") == 3.0
    events = []
    g.subscribe(lambda e, i: events.append((e, i.get("old"), i.get("node"))) if e == "node_renamed" else None)
    g.rename("s", "hair_source")
    assert events == [("node_renamed", "s", "hair_source")]
    assert [e.as_list() for e in g.edges] == [["hair_source", "out", "a", "a"]]
    assert ev.pull("a.out") == 3.0 and counter() == {"s": 1, "a": 1}  # nothing recomputed
    g.set("hair_source.value", 5.0)
    assert ev.pull("a.out") == 6.0
    with pytest.raises(GraphError, match="already a node"):
        g.rename("hair_source", "a")
    with pytest.raises(GraphError, match="slug"):
        g.rename("a", "not ok")
    g.add("test.add", "b")
    g.connect("a.out", "b.a")
    with pytest.raises(GraphError, match="cycle"):  # the topology followed the rename
        g.connect("b.out", "a.b")
