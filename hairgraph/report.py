"""``report.json``: what a run did, node by node, and the matches it used.

This module owns building the report of an evaluation (docs/CONTRACTS.md's fields) and
writing it into the output folder, for ``hairgraph run`` and the editor's Write Outputs
alike: every node of the graph in dataflow order (one the run did not visit is listed
as not needed), the sections outputs add (``report_entries``: match.find's matches),
pulled from the caches for nodes the run did not visit, and the errors.
"""

from __future__ import annotations

import json
from pathlib import Path

from .cache import atomic_write_bytes
from .frame_set import format_frames

REPORT_FILE = "report.json"


def run_report(ev, graph, result, *, graph_file, seconds: float) -> dict:
    """The report of ``result``, an evaluation of ``graph`` by the Evaluator ``ev``
    (asked again, from its caches, for the report rows of nodes the run did not visit).
    graph_file: the graph's file as given; seconds: the run's wall-clock time."""
    report = {
        "graph": str(graph_file),
        "seconds": round(float(seconds), 6),
        "frames": format_frames(result.frames),
        "nodes": _report_nodes(graph, result),
        **_collect_report_sections({**_report_values(ev, graph, result), **result.outputs}),
    }
    if result.errors:
        report["errors"] = [{"id": k, "reason": v} for k, v in sorted(result.errors.items())]
    return report


def write_report(out_dir, report: dict) -> Path:
    """Write ``report`` to ``out_dir/report.json`` atomically; returns its path."""
    path = Path(out_dir) / REPORT_FILE
    atomic_write_bytes(path, (json.dumps(report, indent=2, allow_nan=False) + "\n").encode())
    return path


def _collect_report_sections(outputs: dict) -> dict:
    """Nodes whose outputs have ``report_entries()`` (match results...) add to report.json."""
    sections: dict[str, list] = {"matches": []}
    for nid in sorted(outputs):
        for value in outputs[nid].values():
            fn = getattr(value, "report_entries", None)
            if callable(fn):
                for k, rows in fn().items():
                    sections.setdefault(k, []).extend(rows)
    return sections


def _report_nodes(g, res) -> list[dict]:
    """Every node of the graph, in dataflow order: its stats when the run visited it, and
    ``cached`` with no time when it was not needed (everything downstream of it came from
    the cache), so a re-run's report lists the same nodes as the cold run's."""
    rows = []
    for nid in g.topological_order():
        if nid in res.stats:
            rows.append(res.stats[nid].as_report())
        else:
            row = {
                "id": nid,
                "type": g.nodes[nid].type_id,
                "status": "not needed",
                "seconds": 0.0,
                "cached": True,
                "cache": "not needed",
            }
            if res.kept_warnings.get(nid):  # its result is in what the run reused, warnings and all
                row["warnings"] = list(res.kept_warnings[nid])
            rows.append(row)
    return rows


def _report_values(ev, g, res) -> dict:
    """The outputs that add rows to report.json (a type with ``report_entries``, such as
    match.find's matches) of nodes the run did not visit, pulled now: from the caches, so
    nearly free, and the report of an unchanged re-run lists its matches too."""
    wanted = [
        f"{nid}.{port}"
        for nid in g.topological_order()
        if nid not in res.stats and nid not in res.errors
        for port, out in g.nodes[nid].type.outputs.items()
        if callable(getattr(out.type, "report_entries", None))
    ]
    if not wanted:
        return {}
    with ev.unheard():  # not part of the run: its listeners heard these nodes' warnings already
        extra = ev.evaluate(wanted, frames=res.frames)
    return {nid: vals for nid, vals in extra.outputs.items() if nid not in res.outputs}
