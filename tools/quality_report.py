"""Quality report of the shipped graphs' finished animations.

This tool owns running the measures of ``tests/support/quality.py`` over whole graphs:
for each graph it evaluates, through the scripting API, the transition node's
animation (on ones), the on_twos node's (as shown), the head and the key sketches, and
renders the key frames with the graph's own thickness and toon nodes, then prints per
graph: hair inside the head (fraction of centerline points more than 1 mm inside, of
frames with any, the deepest in mm), how far each key frame lands from its sketch
(mean px over sketched locks and keys, raw and with the root offset removed, and the
paper's Eq. 1 error; on ones and as shown on twos), how much of each drawn stroke the
rendered key frame covers with hair (worst stroke and mean), whether every odd key
frame is shown after on_twos, and how hard the hair changes speed at the key frames
(the largest jolt at a key, and the shot's median, mm per frame^2).

Only the key frames (and frame 0, which the toon node reads the scalp from) are
rendered, by calling the graph's render.thickness and render.toon node types on those
frames with the graph's parameters: a drawing depends only on its own frame, so the
pixels are those a full render would give. ``--full-render`` renders the whole shot
through the graph instead.

    .venv/bin/python tools/quality_report.py [--graphs G ...] [--json] [--cache DIR] [--full-render]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # tests.support.quality, run from anywhere
    sys.path.insert(0, str(ROOT))

from tests.support import quality as q  # noqa: E402

DEFAULT_GRAPHS = ["graphs/wind_demo.hgraph", "graphs/head_turn.hgraph", "graphs/second_character.hgraph"]


def _node_of_type(g, type_id: str) -> str:
    ids = [nid for nid, n in g.nodes.items() if n.type_id == type_id]
    if not ids:
        raise SystemExit(f"{g.path}: no {type_id} node")
    return ids[0]


def _source(g, node_id: str, port: str) -> str:
    """'node.port' feeding the input ``port`` of ``node_id``."""
    e = g.input_edge(node_id, port)
    if e is None:
        raise SystemExit(f"{g.path}: {node_id}.{port} is not wired")
    return f"{e.src}.{e.src_port}"


def slice_animation(anim, frames):
    """The Animation at ``frames`` only ((N,) ints), each frame its own drawing."""
    from hairgraph.types import Animation, CameraTrack

    idx = np.asarray(frames, dtype=np.int64)
    c = anim.camera
    return Animation(
        points=anim.points[idx],
        boundary=anim.boundary[idx],
        head_pose=anim.head_pose[idx],
        camera=CameraTrack(c.positions[idx], c.targets[idx], c.ups[idx], c.fov_deg[idx], c.width, c.height, c.fps),
        lock_ids=anim.lock_ids,
        groups=anim.groups,
        thickness=anim.thickness,
        fps=anim.fps,
        drawing=np.arange(len(idx), dtype=np.int32),
    )


def render_key_frames(g, shown, head, key_frames, full: bool) -> dict:
    """{key frame: (H, W, 3) uint8}, the key frames as the toon node draws them."""
    toon = _node_of_type(g, "render.toon")
    if full:
        frames = g.evaluate(f"{toon}.frames")
        return {int(k): frames.frame(int(k)) for k in key_frames}
    thick = _source(g, toon, "meshes").split(".")[0]
    pick = sorted({0, *[int(k) for k in key_frames]})
    part = slice_animation(shown, pick)
    tn, tt = g.nodes[thick], g.nodes[toon]
    meshes = tn.type.cls().compute(part, **tn.params)["meshes"]
    images = tt.type.cls().compute(meshes, part, head if g.input_edge(toon, "head") else None, **tt.params)
    fr = images["frames"]
    return {int(k): fr.frame(pick.index(int(k))) for k in key_frames}


def measure_graph(path: str, *, cache: str | None, full_render: bool) -> dict:
    import hairgraph

    t0 = time.perf_counter()
    g = hairgraph.load(path)
    kwargs = {}
    if cache:
        from hairgraph.cache import DiskCache

        kwargs["disk"] = DiskCache(cache)
    trans = _node_of_type(g, "timeline.transition")
    twos = _node_of_type(g, "timeline.on_twos")
    toon = _node_of_type(g, "render.toon")
    sk_node = _node_of_type(g, "sketch.load")
    head_ref = _source(g, toon, "head") if g.input_edge(toon, "head") else f"{_node_of_type(g, 'mesh.load_head')}.head"
    ones, shown, head, sketches = g.evaluate(
        f"{trans}.animation", f"{twos}.held", head_ref, f"{sk_node}.sketches", **kwargs
    )
    t_eval = time.perf_counter() - t0
    keys = sketches.frames.tolist()
    inside = q.inside_stats(ones, head)
    inside_shown = q.inside_stats(shown, head)
    fit = q.sketch_fit(ones, sketches)
    fit_shown = q.sketch_fit(shown, sketches)
    # hair-or-not is told by colour: measured over a plain head, so a painted face's dark
    # eyes and brows are not taken for outline (the hair is drawn the same either way)
    import dataclasses

    plain = dataclasses.replace(head, uv=None, texture=None, vertex_colors=None)
    images = render_key_frames(g, shown, plain, keys, full_render and head.texture is None)
    hair, other = q.toon_palette(g.nodes[toon].params)
    cov = [q.stroke_coverage(images[int(s.frame)], s, hair, other) for s in sketches.sketches]
    per_stroke = [f for c in cov for f in c["per_stroke"]]
    shown_keys = q.key_frames_shown(shown, keys)
    jolts = {k: v for k, v in q.motion_jolts(ones, keys).items() if k != "per_frame"}
    return {
        "graph": path,
        "frames": ones.n_frames,
        "key_frames": keys,
        "inside": inside,
        "inside_shown": inside_shown,
        "fit": fit,
        "fit_shown": fit_shown,
        "coverage": {
            "min": float(min(per_stroke)) if per_stroke else math.nan,
            "mean": float(np.mean(per_stroke)) if per_stroke else math.nan,
            "per_key": [{"key_frame": int(s.frame), **c} for s, c in zip(sketches.sketches, cov)],
        },
        "keys_shown": shown_keys,
        "jolts": jolts,
        "seconds": {"evaluate": round(t_eval, 1), "total": round(time.perf_counter() - t0, 1)},
    }


def table(results: list[dict]) -> str:
    head = (
        f"{'graph':<18} {'inside':>7} {'frames':>7} {'depth mm':>8} | {'fit px':>7} {'root px':>7} "
        f"{'Eq.1 rad':>8} | {'shown px':>8} {'shown rt':>8} {'shown Eq1':>9} | {'cov min':>7} {'cov mean':>8} | "
        f"{'odd keys shown':<16} | {'key jolt':>8} {'median':>6}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        i, f, s, c, k, j = r["inside"], r["fit"], r["fit_shown"], r["coverage"], r["keys_shown"], r["jolts"]
        odd = ("yes" if k["odd_shown"] else "NO") + (f" {k['odd_keys']}" if k["odd_keys"] else " (none)")
        lines.append(
            f"{Path(r['graph']).stem:<18} {i['inside_fraction']:>7.2%} {i['frames_fraction']:>7.1%} "
            f"{i['max_depth_mm']:>8.2f} | {f['mean_px']:>7.1f} {f['mean_px_root']:>7.1f} {f['mean_eq1']:>8.3f} | "
            f"{s['mean_px']:>8.1f} {s['mean_px_root']:>8.1f} {s['mean_eq1']:>9.3f} | "
            f"{c['min']:>7.1%} {c['mean']:>8.1%} | {odd:<16} | {j['keys_max_mm']:>8.1f} {j['median_mm']:>6.2f}"
        )
    lines.append("")
    lines.append(
        "inside: centerline points (past the first two) > 1 mm inside the head, on ones; frames: frames with any;"
    )
    lines.append(
        "fit: mean px to the sketch at key frames (root: stroke moved onto the projected root), on ones; "
        "shown: the on_twos animation;"
    )
    lines.append("cov: fraction of each stroke (past its first fifth) over hair or outline in the rendered key frame;")
    lines.append(
        "key jolt: the largest change of velocity at a key frame, mm/frame^2 (any centerline point, head space, on ones);"
        " median: over all frames."
    )
    for r in results:
        per_key = ", ".join(
            f"{c['key_frame']}: " + "/".join(f"{x:.0%}" for x in c["per_stroke"]) for c in r["coverage"]["per_key"]
        )
        lines.append(f"{Path(r['graph']).stem}: keys {r['key_frames']}; coverage per stroke {per_key}")
        worst = sorted(r["fit"]["rows"], key=lambda x: -x["px"])[:3]
        lines.append(
            "  worst fits: "
            + ", ".join(f"key {w['key_frame']} {w['lock']} {w['px']:.1f} px (Eq.1 {w['eq1']:.3f})" for w in worst)
            + f"; {r['seconds']['total']} s"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--graphs", nargs="+", default=DEFAULT_GRAPHS, help="graph files (default: the shipped three)")
    ap.add_argument("--json", action="store_true", help="print the measures as JSON")
    ap.add_argument("--cache", metavar="DIR", help="disk cache folder for node outputs (default: none)")
    ap.add_argument("--full-render", action="store_true", help="render the whole shot through the graph")
    args = ap.parse_args(argv)
    results = []
    for path in args.graphs:
        print(f"measuring {path} ...", file=sys.stderr, flush=True)
        results.append(measure_graph(path, cache=args.cache, full_render=args.full_render))
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
