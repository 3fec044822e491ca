"""Scale of the motion-database build: one process against local Dask clusters.

``hairgraph bench sim --designs N`` builds the default character's database of N
impulse designs x all its locks (the sim.batch node, OpenCL where present) in this
process, then on local clusters of 1 and 2 workers, each a fresh evaluation with no
cache, and reports link-steps per second and the ratios to the in-process run.
"""

from __future__ import annotations

import math
import statistics
import time

from .common import machine_info


def _graph(n_designs: int, duration: float, chunk: int):
    from ..api import new

    g = new()
    g.add("mesh.load_head", "head")
    g.add("hair.build_strands", "strands")
    # a grid of wind and forces around the head, sized to n designs
    directions = max(1, math.ceil(n_designs / 4))
    g.add(
        "impulse.design",
        "impulses",
        grid_kinds=["wind", "force"],
        grid_directions=min(directions, 256),
        grid_strengths=[1.0],
        grid_regions=["tip"],
        grid_starts=[0.05, 0.2][: max(1, math.ceil(n_designs / (2 * min(directions, 256))))] or [0.05],
    )
    g.add("sim.batch", "sim", duration=duration, chunk_designs=chunk)
    g.connect("head.head", "strands.head")
    g.connect("strands.model", "sim.model")
    g.connect("impulses.impulses", "sim.impulses")
    return g


def run_scale_bench(designs: int = 256, repeats: int = 3, duration: float = 1.0, workers=(1, 2)) -> dict:
    from ..distributed import DaskExecutor
    from ..evaluate import Evaluator

    probe = _graph(designs, duration, 32)
    model = probe.evaluate("strands.model")
    n_designs = probe.evaluate("impulses.impulses").n_designs
    K, L = model.n_locks, model.n_links
    steps = round(duration * 24) * 50
    link_steps = n_designs * K * steps * L
    results, ratios = {}, {}

    def timed(executor) -> float:
        times = []
        for _ in range(repeats):
            g = _graph(designs, duration, max(1, n_designs // 8))
            ev = Evaluator(g, executor=executor)
            ev.pull("strands.model")  # the hair model is not what is measured
            t0 = time.perf_counter()
            ev.pull("sim.db")
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    t_local = timed(None)
    results["in_process"] = {
        "seconds": t_local,
        "rate": link_steps / t_local,
        "unit": "link-steps/s",
        "repeats": repeats,
    }
    for n in workers:
        ex = DaskExecutor(n_workers=n)
        try:
            t = timed(ex)
        finally:
            ex.close()
        results[f"dask_{n}_workers"] = {
            "seconds": t,
            "rate": link_steps / t,
            "unit": "link-steps/s",
            "repeats": repeats,
        }
        ratios[f"dask_{n}_workers/in_process"] = t_local / t
    return {
        "bench": "sim-scale",
        "machine": machine_info(),
        "designs": n_designs,
        "locks": K,
        "links": L,
        "frames": round(duration * 24),
        "link_steps": link_steps,
        "results": results,
        "ratios": ratios,
    }
