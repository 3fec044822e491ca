"""The render benchmark: seconds per frame of ``render.toon`` at 1280x720 on the demo scene.

The demo-like scene is the built-in head with the default layout (31 locks of 16
links) swaying, seen from the front (``_demo``); ``render.thickness`` and
``render.toon`` run as the pipeline runs them. Nothing is written to disk. Used by
``hairgraph bench pipeline``; returns the bench format's ``results`` entries.
"""

from __future__ import annotations

import os
import statistics
import time


def render_bench(repeats: int = 3, frames: int = 8, width: int = 1280, height: int = 720) -> dict:
    """{"render_toon_1280x720": {"seconds", "rate", "unit", "repeats"}, "render_thickness": ...}:
    medians over ``repeats`` runs of ``frames`` distinct drawings each; seconds per frame."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from hairgraph import EvalContext

    from ._demo import demo_animation, demo_model
    from .thickness import Thickness
    from .toon import Toon

    head, model = demo_model()
    anim = demo_animation(model, frames, width=width, height=height)
    tp = Thickness.__hairgraph_node__.default_params()
    rp = {**Toon.__hairgraph_node__.default_params(), "width": width, "height": height}
    ctx = EvalContext("bench.render")
    thick, toon = [], []
    for _ in range(max(1, int(repeats))):
        t0 = time.perf_counter()
        meshes = Thickness().compute(anim, **tp)["meshes"]
        t1 = time.perf_counter()
        Toon().compute(meshes, anim, head, ctx=ctx, **rp)
        t2 = time.perf_counter()
        thick.append((t1 - t0) / frames)
        toon.append((t2 - t1) / frames)

    def entry(samples):
        s = statistics.median(samples)
        return {"seconds": s, "rate": 1.0 / s if s > 0 else float("inf"), "unit": "frames/s", "repeats": len(samples)}

    return {f"render_toon_{width}x{height}": entry(toon), "render_thickness": entry(thick)}
