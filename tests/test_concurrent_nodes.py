"""The evaluator computes independent nodes at once (``node_threads``): two branches
overlap, the results and the report's order are those of one node at a time, a failure
blocks only what depends on it, a cancellation stops the nodes in flight and is raised,
and the modules a node type declares are imported before any node computes."""

from __future__ import annotations

import sys
import threading

import pytest

from hairgraph import In, Out, Param, node
from hairgraph.errors import Cancelled, GraphError
from hairgraph.evaluate import NODE_THREADS_ENV, Evaluator, default_node_threads
from hairgraph.graph import Graph
from hairgraph.registry import Registry

# Two nodes that each wait for the other: they finish only if they run at the same time.
MEET_TIMEOUT_S = 10.0


@node("conc_test.source", category="Test")
class Source:
    """A number."""

    value = Param(1.0, min=-1e9, max=1e9, doc="the number")
    out = Out(float, doc="the number")

    def compute(self, *, value):
        return {"out": float(value)}


@node("conc_test.meet", category="Test")
class Meet:
    """Its input plus one, once as many nodes as the shared barrier names have arrived;
    ``fail`` raises instead, after arriving."""

    a = In(float, doc="a number")
    barrier = Param("", doc="the name of the barrier in BARRIERS ('' none)")
    fail = Param(False, doc="raise after arriving")
    out = Out(float, doc="a + 1")

    def compute(self, a, *, barrier, fail):
        if barrier:
            BARRIERS[barrier].wait(MEET_TIMEOUT_S)  # BrokenBarrierError: the other never came
        if fail:
            raise ValueError("failed on purpose")
        return {"out": a + 1.0}


@node("conc_test.cancel", category="Test")
class CancelEverything:
    """Raises Cancelled once the slow node beside it is running."""

    a = In(float, doc="a number")
    out = Out(float, doc="never made")

    def compute(self, a):
        STARTED.wait(MEET_TIMEOUT_S)
        raise Cancelled("cancelled")


@node("conc_test.slow", category="Test")
class Slow:
    """Runs until the evaluation is cancelled (or a few seconds pass)."""

    a = In(float, doc="a number")
    out = Out(float, doc="a")

    def compute(self, a, *, ctx):
        STARTED.set()
        for _ in range(int(MEET_TIMEOUT_S / 0.01)):
            ctx.check_cancelled()
            threading.Event().wait(0.01)
        return {"out": a}


@node("conc_test.needs_module", category="Test", imports=("hairgraph_conc_test_module",))
class NeedsModule:
    """Whether its declared module was imported before its compute started."""

    a = In(float, doc="a number")
    out = Out(bool, doc="imported before the compute")

    def compute(self, a):
        return {"out": "hairgraph_conc_test_module" in sys.modules}


BARRIERS: dict[str, threading.Barrier] = {}
STARTED = threading.Event()


@pytest.fixture
def registry():
    r = Registry()
    for cls in (Source, Meet, CancelEverything, Slow, NeedsModule):
        r.register(cls)
    BARRIERS.clear()
    STARTED.clear()
    return r


def two_branches(registry, **left):
    """src -> left -> left_after, src -> right: left and right are independent."""
    g = Graph(registry)
    g.add("conc_test.source", "src")
    g.add("conc_test.meet", "left", **left)
    g.add("conc_test.meet", "left_after")
    g.add("conc_test.meet", "right", barrier="b")
    g.connect("src.out", "left.a")
    g.connect("left.out", "left_after.a")
    g.connect("src.out", "right.a")
    return g


def test_independent_branches_compute_at_the_same_time(registry):
    BARRIERS["b"] = threading.Barrier(2)
    g = two_branches(registry, barrier="b")
    res = Evaluator(g, node_threads=2).evaluate()
    assert res.ok, res.errors
    assert res.values[("left_after", "out")] == 3.0 and res.values[("right", "out")] == 2.0


def test_one_thread_computes_one_node_at_a_time(registry, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "MEET_TIMEOUT_S", 0.3)
    BARRIERS["b"] = threading.Barrier(2)
    g = two_branches(registry, barrier="b")
    res = Evaluator(g, node_threads=1).evaluate()
    # the first to arrive waits alone: one node at a time never meets
    assert not res.ok and "BrokenBarrierError" in next(iter(res.errors.values()))


def test_the_report_lists_nodes_in_the_same_order_however_they_overlap(registry):
    orders = []
    for threads in (1, 2, 1, 2):
        BARRIERS["b"] = threading.Barrier(threads)
        g = two_branches(registry, barrier="b")
        g.set("left.barrier", "b" if threads == 2 else "")
        res = Evaluator(g, node_threads=threads).evaluate()
        assert res.ok, res.errors
        orders.append(list(res.stats))
    assert all(o == orders[0] for o in orders)


def test_a_failure_blocks_only_what_depends_on_it(registry):
    BARRIERS["b"] = threading.Barrier(2)
    g = two_branches(registry, barrier="b", fail=True)
    res = Evaluator(g, node_threads=2).evaluate()
    assert res.failed_roots() == ["left"]
    assert res.stats["left_after"].status == "blocked"
    assert res.values[("right", "out")] == 2.0


def test_a_cancellation_stops_the_nodes_in_flight_and_is_raised(registry):
    g = Graph(registry)
    g.add("conc_test.source", "src")
    g.add("conc_test.cancel", "cancel")
    g.add("conc_test.slow", "slow")
    g.connect("src.out", "cancel.a")
    g.connect("src.out", "slow.a")
    ev = Evaluator(g, node_threads=2)
    with pytest.raises(Cancelled):
        ev.evaluate()
    assert ev.compute_counts.get("slow") == 1  # it ran, and was stopped rather than left running
    assert ev.memory.get(ev.key("slow")) is None


def test_declared_modules_are_imported_before_any_node_computes(registry, tmp_path, monkeypatch):
    (tmp_path / "hairgraph_conc_test_module.py").write_text("VALUE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "hairgraph_conc_test_module", raising=False)
    g = Graph(registry)
    g.add("conc_test.source", "src")
    g.add("conc_test.needs_module", "needs")
    g.connect("src.out", "needs.a")
    assert Evaluator(g, node_threads=2).pull("needs.out") is True
    monkeypatch.delitem(sys.modules, "hairgraph_conc_test_module")


def test_the_node_threads_setting(monkeypatch):
    monkeypatch.setenv(NODE_THREADS_ENV, "3")
    assert default_node_threads() == 3
    for bad in ("0", "two"):
        monkeypatch.setenv(NODE_THREADS_ENV, bad)
        with pytest.raises(GraphError, match=NODE_THREADS_ENV):
            default_node_threads()
