"""The evaluator's own overhead on synthetic graphs of trivial nodes.

A chain and a wide fan of 1,000 nodes each: cold evaluation, unchanged re-evaluation,
and re-evaluation after changing one parameter at the middle; the peer is the same
arithmetic as plain Python calls, so ``cold/direct`` is the engine's overhead factor
and ``change_mid/cold`` should track the dirtied fraction (about 0.5 for the chain,
1/1000 for the fan). Memory cache only: this measures the engine, not the disk.
Each shape's cold run is measured again computing one node at a time
(``node_threads=1``): the fan's nodes are independent, so the default scheduler runs
them as a pool would, and that row shows what its bookkeeping costs on nodes of
microseconds (a chain is run without it).
"""

from __future__ import annotations

from ..evaluate import Evaluator
from ..graph import Graph
from ..registry import Registry
from ..schema import In, Out, Param, node
from .common import machine_info, median_seconds


@node("bench.add", version=1, category="Bench")
class _Add:
    """x + k (a trivial node for measuring the engine)."""

    x = In(float, optional=True)
    k = Param(1.0, doc="the addend")
    y = Out(float)

    def compute(self, x, *, k):
        return {"y": (x or 0.0) + k}


def _registry() -> Registry:
    r = Registry()
    r.register(_Add, source="bench")
    return r


def build_chain(n: int) -> Graph:
    g = Graph(_registry())
    prev = None
    for i in range(n):
        nid = g.add("bench.add", f"n{i}", k=float(i % 7))
        if prev:
            g.connect(f"{prev}.y", f"{nid}.x")
        prev = nid
    return g


def build_fan(n: int) -> Graph:
    g = Graph(_registry())
    g.add("bench.add", "src", k=1.0)
    for i in range(n - 1):
        g.add("bench.add", f"n{i}", k=float(i % 7))
        g.connect("src.y", f"n{i}.x")
    return g


def _direct_chain(n: int) -> float:
    x = 0.0
    for i in range(n):
        x = _Add().compute(x, k=float(i % 7))["y"]
    return x


def _measure(build, n: int, mid: str, repeats: int, node_threads: int | None = None) -> dict:
    out = {}
    colds, unchanged, changed = [], [], []
    counts = []
    for r in range(repeats):
        g = build(n)
        ev = Evaluator(g, node_threads=node_threads)
        t, _ = median_seconds(lambda ev=ev: ev.evaluate(), 1)
        colds.append(t)
        t, _ = median_seconds(lambda ev=ev: ev.evaluate(), 1)
        unchanged.append(t)
        g.set(f"{mid}.k", 100.0 + r)
        before = sum(ev.compute_counts.values())
        t, _ = median_seconds(lambda ev=ev: ev.evaluate(), 1)
        changed.append(t)
        counts.append(sum(ev.compute_counts.values()) - before)
    import statistics

    out["cold"] = statistics.median(colds)
    out["unchanged"] = statistics.median(unchanged)
    out["change_mid"] = statistics.median(changed)
    out["recomputed"] = int(statistics.median(counts))
    return out


def run_engine_bench(repeats: int = 7, n: int = 1000) -> dict:
    results, ratios = {}, {}
    direct, _ = median_seconds(lambda: _direct_chain(n), repeats)
    results["direct_python_chain"] = {"seconds": direct, "rate": n / direct, "unit": "nodes/s", "repeats": repeats}
    extra = {}
    for shape, build, mid in (("chain", build_chain, f"n{n // 2}"), ("fan", build_fan, f"n{n // 2}")):
        m = _measure(build, n, mid, repeats)
        for phase in ("cold", "unchanged", "change_mid"):
            nodes = n if phase != "change_mid" else max(m["recomputed"], 1)
            results[f"{shape}_{phase}"] = {
                "seconds": m[phase],
                "rate": nodes / m[phase],
                "unit": "nodes/s",
                "repeats": repeats,
            }
        # The same cold run computing one node at a time: what the scheduler that runs
        # independent nodes at once (Evaluator.node_threads) costs on nodes this small.
        one = _measure(build, n, mid, repeats, node_threads=1)["cold"]
        results[f"{shape}_cold_one_node_thread"] = {
            "seconds": one,
            "rate": n / one,
            "unit": "nodes/s",
            "repeats": repeats,
        }
        ratios[f"{shape}_cold/{shape}_cold_one_node_thread"] = m["cold"] / one
        extra[f"{shape}_recomputed_after_change"] = m["recomputed"]
        ratios[f"{shape}_cold/direct_python"] = m["cold"] / direct
        ratios[f"{shape}_change_mid/{shape}_cold"] = m["change_mid"] / m["cold"]
        ratios[f"{shape}_unchanged/{shape}_cold"] = m["unchanged"] / m["cold"]
    targets = {
        "cold_under_50ms": all(results[f"{s}_cold"]["seconds"] < 0.05 for s in ("chain", "fan")),
        "unchanged_under_2ms": all(results[f"{s}_unchanged"]["seconds"] < 0.002 for s in ("chain", "fan")),
    }
    return {
        "bench": "engine",
        "machine": machine_info(),
        "nodes": n,
        "results": results,
        "ratios": ratios,
        **extra,
        "targets_met": targets,
    }
