"""The lazy evaluator: computes once, recomputes only downstream, isolates failures."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from hairgraph import Cancelled, NodeFailed
from hairgraph.evaluate import Evaluator
from hairgraph.graph import Graph


def _diamond(registry, counter):
    g = Graph(registry)
    g.add("test.source", "s", value=2.0, counter=counter.path, tag="s")
    g.add("test.add", "left", k=1.0, counter=counter.path, tag="left")
    g.add("test.add", "right", k=10.0, counter=counter.path, tag="right")
    g.add("test.add", "join", counter=counter.path, tag="join")
    g.add("test.source", "lonely", counter=counter.path, tag="lonely")
    g.connect("s.out", "left.a")
    g.connect("s.out", "right.a")
    g.connect("left.out", "join.a")
    g.connect("right.out", "join.b")
    return g


def test_counting_node_computes_once_across_pulls(registry, counter):
    g = _diamond(registry, counter)
    ev = Evaluator(g)
    for _ in range(3):
        assert ev.pull("join.out") == (2 + 1) + (2 + 10)
    assert counter() == {"s": 1, "left": 1, "right": 1, "join": 1}  # lonely never pulled


def test_changing_a_parameter_recomputes_only_downstream(registry, counter):
    g = _diamond(registry, counter)
    ev = Evaluator(g)
    ev.pull("join.out")
    g.set("right.k", 20.0)
    assert ev.pull("join.out") == 3 + 22
    assert counter() == {"s": 1, "left": 1, "right": 2, "join": 2}
    # setting the same value again dirties nothing
    g.set("right.k", 20.0)
    ev.pull("join.out")
    assert counter()["join"] == 2


def test_reverting_a_parameter_is_served_from_cache(registry, counter):
    g = _diamond(registry, counter)
    ev = Evaluator(g)
    ev.pull("join.out")
    g.set("s.value", 5.0)
    ev.pull("join.out")
    g.set("s.value", 2.0)
    res = ev.evaluate(["join.out"])
    assert res.stats["join"].cached == "memory"
    assert counter()["join"] == 2


def test_a_failing_node_reports_its_id_and_the_rest_still_evaluates(registry):
    g = Graph(registry)
    g.add("test.source", "s")
    g.add("test.fail", "broken", reason="the mesh is empty")
    g.add("test.add", "after")
    g.add("test.add", "fine", k=1.0)
    g.connect("s.out", "broken.a")
    g.connect("broken.out", "after.a")
    g.connect("s.out", "fine.a")
    res = Evaluator(g).evaluate()
    assert res.errors["broken"] == "the mesh is empty"
    assert "upstream node 'broken' failed" in res.errors["after"]
    assert res.values[("fine", "out")] == 2.0
    with pytest.raises(NodeFailed) as e:
        Evaluator(g).pull("after.out")
    assert e.value.node_id == "broken"


def test_cancellation_stops_a_long_node(registry):
    g = Graph(registry)
    g.add("test.slow", "slow", seconds=30.0)
    ev = Evaluator(g)
    progress = []
    ev.subscribe(lambda e, i: progress.append(i["fraction"]) if e == "node_progress" else None)
    threading.Timer(0.2, ev.cancel).start()
    t0 = time.perf_counter()
    with pytest.raises(Cancelled):
        ev.evaluate()
    assert time.perf_counter() - t0 < 5
    assert progress and all(0 <= f <= 1 for f in progress)
    # nothing half-done was cached: the next (uncancelled) run computes
    g.set("slow.seconds", 0.0)
    assert ev.pull("slow.out") == 1.0


def test_outside_state_fingerprint_dirties_the_node(registry, counter, tmp_path):
    data = tmp_path / "data.txt"
    data.write_text("abc")
    g = Graph(registry, path=tmp_path / "g.hgraph")
    g.add("test.read", "r", path="data.txt", counter=counter.path)
    ev = Evaluator(g)
    assert ev.pull("r.out") == 3.0
    assert ev.pull("r.out") == 3.0
    data.write_text("abcdefg")
    assert ev.pull("r.out") == 7.0
    assert counter() == {"read": 2}


def test_outputs_are_read_only_so_the_cache_cannot_be_corrupted(registry):
    g = Graph(registry)
    g.add("test.array", "arr", n=5)
    arr = Evaluator(g).pull("arr.out")
    with pytest.raises(ValueError):
        arr[0] = 1.0


def test_memory_budget_evicts(registry, counter):
    from hairgraph.cache import MemoryCache

    g = Graph(registry)
    g.add("test.array", "arr", n=1000, counter=counter.path)
    ev = Evaluator(g, memory=MemoryCache(budget_bytes=100))  # an 8 kB array never fits
    ev.pull("arr.out")
    ev.pull("arr.out")
    assert counter() == {"array": 2}


def test_a_long_chain_evaluates_without_recursion_limits(registry):
    g = Graph(registry)
    g.add("test.source", "n0", value=0.0)
    for i in range(1, 3000):
        g.add("test.add", f"n{i}", k=1.0)
        g.connect(f"n{i - 1}.out", f"n{i}.a")
    assert Evaluator(g).pull("n2999.out") == 2999.0


def test_side_effect_nodes_write_under_out_and_not_outside(registry, tmp_path):
    g = Graph(registry)
    g.add("test.source", "s", value=4.0)
    g.add("test.write", "w", file="sub/result.txt")
    g.connect("s.out", "w.a")
    Evaluator(g, out_dir=tmp_path / "out").pull("w.out")
    assert (tmp_path / "out" / "sub" / "result.txt").read_text() == "4.0"
    from hairgraph import ParamError

    with pytest.raises(ParamError, match="relative"):
        g.set("w.file", "/etc/passwd")
    with pytest.raises(ParamError, match="climbs out"):
        g.set("w.file", "../../escape.txt")


def test_arrays_on_wires(registry):
    g = Graph(registry)
    g.add("test.source", "s", value=1.5)
    g.add("test.array", "arr", n=4)
    g.add("test.sum", "total")
    g.connect("s.out", "arr.x")
    g.connect("arr.out", "total.arr")
    assert g.evaluate("total.out") == 6.0
    assert isinstance(g.evaluate("arr.out"), np.ndarray)


def _warned_chain(registry, counter):
    g = Graph(registry)
    g.add("test.source", "s", value=2.0, counter=counter.path, tag="s")
    g.add("test.warn", "warned", counter=counter.path, tag="warned", message="stroke too long")
    g.add("test.add", "after", k=1.0, counter=counter.path, tag="after")
    g.connect("s.out", "warned.a")
    g.connect("warned.out", "after.a")
    return g


def test_warnings_come_back_with_cached_results_memory_disk_and_not_needed(registry, counter, tmp_path):
    """A warning describes a node's result: a cached result gives it back (memory and
    disk hits alike, as events marked cached), and a node the walk did not need because
    what follows it came from a cache still reports it (EvalResult.kept_warnings)."""
    from hairgraph.cache import DiskCache

    disk = DiskCache(tmp_path / "cache")
    g = _warned_chain(registry, counter)
    ev = Evaluator(g, disk=disk)
    first = ev.evaluate(["warned.out", "after.out"])
    assert first.stats["warned"].warnings == ["stroke too long"] and first.stats["warned"].cached is None
    again = ev.evaluate(["warned.out"])  # the memory cache's bare path
    assert again.stats["warned"].cached == "memory" and again.stats["warned"].warnings == ["stroke too long"]

    fresh = Evaluator(_warned_chain(registry, counter), disk=disk)  # another process, say
    events = []
    fresh.subscribe(lambda event, info: events.append((event, dict(info))))
    res = fresh.evaluate(["warned.out"])
    assert res.stats["warned"].cached == "disk" and res.stats["warned"].warnings == ["stroke too long"]
    assert ("node_warning", {"node": "warned", "message": "stroke too long", "cached": True}) in events

    fresh = Evaluator(_warned_chain(registry, counter), disk=disk)
    res = fresh.evaluate(["after.out"])  # after is on the disk: warned is not needed
    assert "warned" not in res.stats and res.stats["after"].cached == "disk"
    assert res.kept_warnings == {"warned": ["stroke too long"]}
    assert counter() == {"s": 1, "warned": 1, "after": 1}  # nothing computed again for it

    # a change that computes the node again gives its new warnings, and no stale ones
    g.set("warned.message", "stroke far too long")
    res = ev.evaluate(["after.out"])
    assert res.stats["warned"].warnings == ["stroke far too long"] and res.kept_warnings == {}
