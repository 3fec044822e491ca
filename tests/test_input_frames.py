"""NodeType.input_frames: a node that shows other frames of its input than it makes (a
hold) asks its inputs for those frames; a node reached along several paths is made for
all the frames they ask; None (the whole shot) above all; a broken input_frames costs
time, never a wrong frame."""

from __future__ import annotations

import pytest

from hairgraph import In, Out, Param, node
from hairgraph.evaluate import Evaluator
from hairgraph.graph import Graph
from hairgraph.registry import Registry

SHOT = 10


@node("frames_test.source", category="Test", frame_aware=True)
class Source:
    """The shot frames it was asked to make."""

    out = Out(list, doc="the frames made")

    def compute(self, *, ctx):
        return {"out": ctx.shot_frames(SHOT).tolist()}


@node("frames_test.hold", category="Test", frame_aware=True)
class Hold:
    """Frame t shows its input's frame t - back (or, with ``whole``, needs the whole shot)."""

    a = In(list, doc="the input's frames")
    back = Param(1, min=0, max=5, doc="frames back")
    mode = Param("back", choices=("back", "whole", "broken"), doc="what input_frames answers")
    out = Out(list, doc="the input's frames, as made")

    def input_frames(self, params, frames):
        if params["mode"] == "broken":
            raise ValueError("no frames today")
        return None if params["mode"] == "whole" else [t - int(params["back"]) for t in frames]

    def compute(self, a, *, back, mode, ctx):
        return {"out": list(a)}


@node("frames_test.same", category="Test", frame_aware=True)
class Same:
    """Shows the frames it makes."""

    a = In(list, doc="the input's frames")
    out = Out(list, doc="the input's frames, as made")

    def compute(self, a, *, ctx):
        return {"out": list(a)}


@pytest.fixture
def graph():
    r = Registry()
    for cls in (Source, Hold, Same):
        r.register(cls)
    g = Graph(r)
    g.add("frames_test.source", "src")
    g.add("frames_test.hold", "hold")
    g.add("frames_test.same", "same")
    g.connect("src.out", "hold.a")
    g.connect("src.out", "same.a")
    return g


def test_a_hold_asks_its_input_for_the_frames_it_shows(graph):
    res = Evaluator(graph).evaluate(["hold"], frames=[5, 8])
    assert res.ok, res.errors
    assert res.outputs["src"]["out"] == [4, 7]


def test_a_node_on_two_paths_is_made_for_what_both_ask(graph):
    graph.set("hold.back", 2)
    res = Evaluator(graph).evaluate(["hold", "same"], frames=[5])
    assert res.outputs["src"]["out"] == [3, 5]


def test_the_whole_shot_above_all(graph):
    graph.set("hold.mode", "whole")
    res = Evaluator(graph).evaluate(["hold", "same"], frames=[5])
    assert res.outputs["src"]["out"] == list(range(SHOT))


def test_a_broken_input_frames_warns_and_makes_its_inputs_whole(graph):
    graph.set("hold.mode", "broken")
    ev = Evaluator(graph)
    events = []
    ev.subscribe(lambda event, info: events.append((event, info)))
    res = ev.evaluate(["hold"], frames=[5])
    assert res.ok, res.errors
    assert res.outputs["src"]["out"] == list(range(SHOT))
    ((node_id, message),) = [(i["node"], i["message"]) for e, i in events if e == "node_warning"]
    assert node_id == "hold" and "no frames today" in message and "whole shot" in message
