"""``hairgraph bench NAME``: each benchmark measured against its peer in the same run.

This package owns running a named benchmark and shaping its result as docs/CONTRACTS.md's JSON
object ``{"bench", "machine", "results": {KEY: {"seconds", "rate", "unit", "repeats"}},
"ratios"}`` (seconds are medians over repeats: these machines are small and noisy).
The benchmarks themselves are its modules, outside the node library they measure:
``engine`` (``hairgraph bench engine``), ``hc16`` and ``scale`` (``sim``, the HC16
workload and the distributed scale run), ``pipeline`` and ``render`` (``pipeline``);
the editor's is ``hairgraph.editor.bench`` (``editor``, Qt).
"""

from __future__ import annotations

from ..errors import InputError
from .common import machine_info, median_seconds

__all__ = ["machine_info", "median_seconds", "run", "format_text"]


def run(name: str, *, repeats: int | None = None, options: dict | None = None) -> dict:
    options = options or {}
    if name == "engine":
        from .engine import run_engine_bench

        return run_engine_bench(repeats=repeats or 7)
    if name == "sim" and options.get("designs"):
        from .scale import run_scale_bench

        return run_scale_bench(designs=options["designs"], repeats=repeats or 3)
    if name == "sim":
        try:
            from .hc16 import run_hc16
        except ImportError as e:
            raise InputError(f"the sim benchmark needs the simulation nodes: {e}") from None
        kwargs = {"repeats": repeats or 3, "save": options.get("save")}
        if options.get("chains"):
            kwargs["chains"] = options["chains"]
        return run_hc16(**kwargs)
    if name == "pipeline":
        try:
            from .pipeline import run_pipeline_bench
        except ImportError:
            raise InputError(
                "the pipeline benchmark needs the matching and render nodes, not in this version"
            ) from None
        return run_pipeline_bench(repeats=repeats or 3)
    if name == "editor":
        try:
            from ..editor.bench import run_editor_bench  # Qt, imported only for this benchmark
        except ImportError as e:
            raise InputError(f"the editor benchmark needs PySide6: {e}") from None
        return run_editor_bench(repeats=repeats or 3)
    raise InputError(f"unknown benchmark {name!r}")


def format_text(result: dict) -> str:
    lines = [f"bench {result['bench']} on {result['machine'].get('cpu')} ({result['machine'].get('cores')} cores)"]
    for k, r in result["results"].items():
        lines.append(
            f"  {k:<28} {r['seconds'] * 1e3:10.3f} ms  {r['rate']:14.1f} {r['unit']}  (median of {r['repeats']})"
        )
    for k, v in result.get("ratios", {}).items():
        lines.append(f"  {k:<40} {v:10.3f}")
    for k, v in result.items():
        if k not in ("bench", "machine", "results", "ratios"):
            lines.append(f"  {k}: {v}")
    return "\n".join(lines)
