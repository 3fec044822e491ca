"""``hairgraph bench pipeline``: the sketch-to-animation stage against its figures.

Measures (medians over repeats) matching one key frame by paper Eq. 1 against a
synthetic database of 10,000 units x 5 frames x 32 locks x 16 segments, every lock
sketched and matched on its own, against the straightforward peer (a Python loop over
units, numpy inside each unit) with the same answers checked; projecting that database
into the key camera; and the ``graphs/wind_demo.hgraph`` graph (120 frames): its cold
run, its unchanged re-run (served from the in-memory cache) and its re-run after
changing ``timeline.transition``'s c, which must recompute only the transition and what
follows it (the nodes recomputed are reported); the same cold run and re-run as a user
at a shell makes them (``hairgraph run`` in a fresh process, with a disk cache); and
storing a drawing in the disk cache against numpy's ``savez_compressed``. The paper's
figure to beat: a 120-frame animation in 5 minutes.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from .common import entry, timed_cli

PAPER_SECONDS_120_FRAMES = 300.0
S, F, K, L = 10_000, 5, 32, 16
NOISE_PX = 0.5  # sketch noise of the match benchmark, pixels


def _median(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _peer_per_lock(uv, locks, sketch_angles, th):
    """Per-unit Python loop: Eq. 1 for every lock of one unit at a time."""
    from hairgraph.types.sketch import segment_angles
    from hairgraph_nodes.common.arc_length import resample_equal_arc
    from hairgraph_nodes.match._eq1 import eq1

    J = len(locks)
    best_e = np.full(J, np.inf)
    best_n = np.zeros(J, np.int64)
    best_ok = np.zeros(J, bool)
    for s in range(uv.shape[0]):
        ang = segment_angles(resample_equal_arc(uv[s][:, locks].astype(np.float64)))  # (F, J, L)
        err, ok = eq1(sketch_angles[None], ang, th)  # (F, J)
        for f in range(uv.shape[1]):
            better = (ok[f] & ~best_ok) | ((ok[f] == best_ok) & (err[f] < best_e))
            best_e = np.where(better, err[f], best_e)
            best_ok = np.where(better, ok[f], best_ok)
            best_n = np.where(better, s * uv.shape[1] + f, best_n)
    return best_n, best_e, best_ok


def bench_match(repeats: int) -> tuple[dict, dict, dict]:
    from hairgraph.types.sketch import segment_angles
    from hairgraph_nodes.common.cameras import make_camera
    from hairgraph_nodes.match._eq1 import exact_angles_from_uv, search
    from hairgraph_nodes.match._project import hair_speeds, project_database
    from hairgraph_nodes.match._synthetic import synthetic_points
    from hairgraph_nodes.match.find import MatchFind

    pts = synthetic_points(S, F, K, L, seed=7)
    cam = make_camera([0.0, 0.02, 0.8], [0.0, -0.01, 0.0], [0.0, 1.0, 0.0], 30.0, 1280, 720)
    t_proj, (uv, codes, _) = _median(lambda: project_database(pts, cam), max(1, repeats))
    # the sketch: a known unit's frame, seen through the camera, with 2 px of noise
    rng = np.random.default_rng(1)
    truth = 4321
    s_uv, _ = cam.project(pts[truth // F, truth % F].astype(np.float64))
    s_uv[:, 1:] += rng.normal(0.0, NOISE_PX, s_uv[:, 1:].shape)
    ang = segment_angles(s_uv)  # (K, L)
    locks = np.arange(K)
    th = 0.6
    exact = exact_angles_from_uv(uv)

    def fast():
        return [search(codes, exact, locks[j : j + 1], ang[j : j + 1], th) for j in range(K)]

    t_fast, res = _median(fast, max(3, repeats))
    # the same with match.find's default tie-break: the stillest frame within its
    # tolerance of each lock's best error (the candidates near the best scored exactly)
    speed = hair_speeds(pts, 24.0).reshape(-1)
    tie = float(MatchFind.tie_tolerance.default)

    def fast_still():
        return [
            search(codes, exact, locks[j : j + 1], ang[j : j + 1], th, hair_speed=speed, tie_tolerance=tie)
            for j in range(K)
        ]

    t_still, _ = _median(fast_still, max(3, repeats))
    t_peer, peer = _median(lambda: _peer_per_lock(uv, locks, ang, th), 1)
    agree = all(int(res[j][0]) == int(peer[0][j]) and abs(res[j][1] - peer[1][j]) < 1e-9 for j in range(K))
    results = {
        "match_key_frame": entry(t_fast, S * F * K, "lock-candidates/s", max(3, repeats)),
        "match_key_frame_loop_peer": entry(t_peer, S * F * K, "lock-candidates/s", 1),
        "match_key_frame_stillest_tie_break": entry(t_still, S * F * K, "lock-candidates/s", max(3, repeats)),
        "project_key_frame": entry(t_proj, S * F * K * (L + 1), "points/s", max(1, repeats)),
    }
    ratios = {
        "match_key_frame_loop_peer/match_key_frame": t_peer / t_fast,
        "match_target_50ms/match_key_frame": 0.050 / t_fast,
        "match_key_frame_stillest_tie_break/match_key_frame": t_still / t_fast,
        "match_key_frame_loop_peer/match_key_frame_stillest_tie_break": t_peer / t_still,
    }
    info = {
        "database": f"{S} units x {F} frames x {K} locks x {L} segments (synthetic)",
        "agreement_with_peer": bool(agree),
        "sketch_noise_px": NOISE_PX,
        "noise_free_sketch_retrieves_source_frame_locks": int(
            sum(
                search(
                    codes,
                    exact,
                    locks[j : j + 1],
                    segment_angles(cam.project(pts[truth // F, truth % F])[0])[j : j + 1],
                    th,
                )[0]
                == truth
                for j in range(K)
            )
        ),
    }
    return results, ratios, info


FRAME_RANGE = "10-19"


RENDER_FAMILIES = ("timeline.", "render.", "export.")


def _render_seconds(graph, res) -> float:
    """Seconds of the per-frame nodes (poses, meshes, drawings, exported frames) in a run:
    the frame-aware ones of the timeline, render and export families (deform.rbf is
    frame-aware too, fitting the key frames a request shows, but it is not rendering).
    A sum of the nodes' own times: where two of them computed at once (the PNGs beside
    the MP4), it counts the work, not the wall-clock time."""
    return sum(
        st.seconds
        for nid, st in res.stats.items()
        if graph.nodes[nid].type.frame_aware and graph.nodes[nid].type.type_id.startswith(RENDER_FAMILIES)
    )


def bench_graph(repeats: int) -> tuple[dict, dict, dict]:
    """wind_demo (graphs/, beside the package in a checkout): cold (memory cache only),
    unchanged, after changing c (and after changing it again computing one node at a
    time, ``node_threads=1``), the cold run and the change of c without the exports (the
    drawings alone, as the editor evaluates the shot), a cold run of ``--frames 10-19`` (its render against the
    whole shot's), and the bytes a cold run writes to an empty disk cache."""
    import hairgraph
    from hairgraph.cache import DiskCache
    from hairgraph.evaluate import Evaluator

    path = Path(__file__).resolve().parents[2] / "graphs" / "wind_demo.hgraph"
    if not path.exists():
        raise RuntimeError(f"{path} is not here: the pipeline benchmark runs in a checkout of hairgraph")
    colds, recache, rechange, part_runs, renders, part_renders = [], [], [], [], [], []
    drawn_colds, drawn_changes = [], []
    cold_cpu, change_cpu, change_nodes, rechange_one = [], [], {}, []
    recomputed = []
    frames = None
    out = tempfile.TemporaryDirectory(prefix="hairgraph-bench-")
    for _ in range(repeats):
        g = hairgraph.load(path)
        ev = Evaluator(g, out_dir=out.name)  # memory cache only: a cold start, with rendering and video
        t0, c0 = time.perf_counter(), time.process_time()
        r = ev.evaluate()
        colds.append(time.perf_counter() - t0)
        cold_cpu.append(time.process_time() - c0)
        if r.errors:
            raise RuntimeError(f"wind_demo failed: {r.errors}")
        renders.append(_render_seconds(g, r))
        frames = r.outputs["transition"]["animation"].n_frames
        drawings = r.outputs["toon"]["frames"].images
        t0 = time.perf_counter()
        ev.evaluate()
        recache.append(time.perf_counter() - t0)
        g.set("transition.c", float(g.get("transition.c")) * 0.5)
        t0, c0 = time.perf_counter(), time.process_time()
        r = ev.evaluate()
        rechange.append(time.perf_counter() - t0)
        change_cpu.append(time.process_time() - c0)
        recomputed = sorted(nid for nid, st in r.stats.items() if st.cached is None)
        for nid in recomputed:
            change_nodes.setdefault(nid, []).append(r.stats[nid].seconds)
        # the same change again, computing one node at a time: what running independent
        # nodes at once (the exports beside the drawings) saves on these cores
        threads, ev.node_threads = ev.node_threads, 1
        g.set("transition.c", float(g.get("transition.c")) * 0.5)
        t0 = time.perf_counter()
        ev.evaluate()
        rechange_one.append(time.perf_counter() - t0)
        ev.node_threads = threads

        # The same cold run and change of c without the exports (the nodes that write
        # files), as the editor evaluates the shot: how much of the ratio is the drawings'
        # and how much the files'.
        g = hairgraph.load(path)
        drawn = sorted(nid for nid, n in g.nodes.items() if not n.type.side_effect)
        ev = Evaluator(g, out_dir=out.name)
        t0 = time.perf_counter()
        ev.evaluate(targets=drawn)
        drawn_colds.append(time.perf_counter() - t0)
        g.set("transition.c", float(g.get("transition.c")) * 0.5)
        t0 = time.perf_counter()
        ev.evaluate(targets=drawn)
        drawn_changes.append(time.perf_counter() - t0)

        g = hairgraph.load(path)
        ev = Evaluator(g, out_dir=out.name)  # cold again: nothing of the whole run to reuse
        t0 = time.perf_counter()
        r = ev.evaluate(frames=FRAME_RANGE)
        part_runs.append(time.perf_counter() - t0)
        if r.errors:
            raise RuntimeError(f"wind_demo --frames {FRAME_RANGE} failed: {r.errors}")
        part_renders.append(_render_seconds(g, r))
    with tempfile.TemporaryDirectory(prefix="hairgraph-bench-cache-") as cache_dir:
        disk = DiskCache(cache_dir)
        r = Evaluator(hairgraph.load(path), out_dir=out.name, disk=disk).evaluate()
        cache_bytes = disk.written_bytes
    out.cleanup()
    codec_results, codec_ratios, codec_info = bench_cache_codec(drawings, repeats)
    med = statistics.median
    cold, cache, change, part = (med(x) for x in (colds, recache, rechange, part_runs))
    render, part_render = med(renders), med(part_renders)
    drawn_cold, drawn_change = med(drawn_colds), med(drawn_changes)
    n_part = len(range(10, 20))
    results = {
        "wind_demo_cold": entry(cold, frames, "frames/s", repeats),
        "wind_demo_rerun_cached": entry(cache, frames, "frames/s", repeats),
        "wind_demo_rerun_changed_c": entry(change, frames, "frames/s", repeats),
        "wind_demo_rerun_changed_c_one_node_thread": entry(med(rechange_one), frames, "frames/s", repeats),
        "wind_demo_without_exports_cold": entry(drawn_cold, frames, "frames/s", repeats),
        "wind_demo_without_exports_rerun_changed_c": entry(drawn_change, frames, "frames/s", repeats),
        "wind_demo_frames_10_19_cold": entry(part, n_part, "frames/s", repeats),
        "wind_demo_render_all_frames": entry(render, frames, "frames/s", repeats),
        "wind_demo_render_frames_10_19": entry(part_render, n_part, "frames/s", repeats),
    }
    ratios = {
        "paper_120_frames_5_min/wind_demo_cold": PAPER_SECONDS_120_FRAMES * (frames / 120.0) / cold,
        "wind_demo_cold/wind_demo_rerun_changed_c": cold / change,
        "wind_demo_rerun_changed_c/wind_demo_cold": change / cold,  # the bound: <= 0.30
        "wind_demo_rerun_changed_c/wind_demo_rerun_changed_c_one_node_thread": change / med(rechange_one),
        # the drawings alone, no file written: what the ratio would be if the exports cost nothing
        "wind_demo_without_exports_rerun_changed_c/wind_demo_without_exports_cold": drawn_change / drawn_cold,
        "wind_demo_cold/wind_demo_rerun_cached": cold / max(cache, 1e-9),
        "render_frames_10_19/render_all_frames": part_render / render,  # the bound: <= 0.25
    }
    cores = os.cpu_count() or 1
    info = {
        "recomputed_after_changing_c": recomputed,
        # where a re-run after changing c goes: the per-frame work is CPU-bound (the GL
        # rasteriser here is Mesa's llvmpipe), so on these cores the wall-clock ratio
        # cannot fall below the ratio of CPU seconds
        "changed_c_node_seconds": {
            nid: round(med(v), 4) for nid, v in sorted(change_nodes.items(), key=lambda kv: -med(kv[1]))
        },
        "cpu_seconds": {
            "cold": round(med(cold_cpu), 3),
            "changed_c": round(med(change_cpu), 3),
            "changed_c/cold": round(med(change_cpu) / med(cold_cpu), 4),
            "changed_c_floor_on_these_cores": round(med(change_cpu) / cores, 3),
            "cores": cores,
        },
        "frames": frames,
        "cold_run_cache_bytes_written": cache_bytes,  # the bound: <= 100 MB
        "render_nodes": "the per-frame nodes: timeline.transition, render.thickness, render.toon and the exports",
        **codec_info,
    }
    return {**results, **codec_results}, {**ratios, **codec_ratios}, info


def bench_cache_codec(drawings: np.ndarray, repeats: int, n: int = 12) -> tuple[dict, dict, dict]:
    """Storing a drawing in the disk cache (``hairgraph.data.encode``, Zstandard) against
    numpy's ``savez_compressed`` (deflate), the obvious peer, on ``n`` of wind_demo's
    drawings ((D, H, W, 3) uint8), seconds per drawing, with the bytes each makes and
    the time to read one back (``decode``). A CLI run stores every drawing it makes."""
    import io

    from hairgraph import data

    picks = drawings[np.unique(np.linspace(0, len(drawings) - 1, min(n, len(drawings))).round().astype(int))]

    def peer(image):
        buf = io.BytesIO()
        np.savez_compressed(buf, image=image)
        return buf.getvalue()

    ours, theirs, reads, sizes = [], [], [], {}
    for _ in range(repeats):  # interleaved, so a busy machine slows both alike
        t0 = time.perf_counter()
        blobs = [data.encode(im) for im in picks]
        t1 = time.perf_counter()
        peer_blobs = [peer(im) for im in picks]
        t2 = time.perf_counter()
        for b in blobs:
            data.decode(b)
        t3 = time.perf_counter()
        ours.append((t1 - t0) / len(picks))
        theirs.append((t2 - t1) / len(picks))
        reads.append((t3 - t2) / len(picks))
        sizes = {"ours": np.mean([len(b) for b in blobs]), "peer": np.mean([len(b) for b in peer_blobs])}
    med = statistics.median
    results = {
        "cache_store_drawing": entry(med(ours), 1, "drawings/s", repeats),
        "cache_store_drawing_savez_compressed": entry(med(theirs), 1, "drawings/s", repeats),
        "cache_read_drawing": entry(med(reads), 1, "drawings/s", repeats),
    }
    ratios = {
        "cache_store_drawing_savez_compressed/cache_store_drawing": med(theirs) / med(ours),
        "cache_drawing_bytes/savez_compressed_bytes": sizes["ours"] / sizes["peer"],
    }
    info = {
        "cache_drawing_bytes": int(sizes["ours"]),
        "cache_drawing_bytes_savez_compressed": int(sizes["peer"]),
        "cache_drawing_raw_bytes": int(picks[0].nbytes),
    }
    return results, ratios, info


def bench_cli(repeats: int) -> tuple[dict, dict, dict]:
    """wind_demo as a user at a shell runs it: ``hairgraph run`` in a fresh process each
    time, with an empty disk cache (cold), then the same cache after ``--set
    transition.c=...`` (the re-run after changing c), interleaved. Includes starting
    Python, the imports, the OpenGL contexts and reading and writing the disk cache, which
    the in-process figures leave out."""
    path = Path(__file__).resolve().parents[2] / "graphs" / "wind_demo.hgraph"

    def run(out: str, cache: str, *extra: str) -> float:
        return timed_cli("run", path, "--out", out, "--cache", cache, "--quiet", *extra)

    colds, changes = [], []
    for k in range(repeats):
        with tempfile.TemporaryDirectory(prefix="hairgraph-bench-cli-") as tmp:
            out, cache = os.path.join(tmp, "out"), os.path.join(tmp, "cache")
            colds.append(run(out, cache))
            changes.append(run(out, cache, "--set", f"transition.c={0.5 + 0.1 * k}"))
    med = statistics.median
    cold, change = med(colds), med(changes)
    results = {
        "wind_demo_cli_cold": entry(cold, 1, "runs/s", repeats),
        "wind_demo_cli_rerun_changed_c": entry(change, 1, "runs/s", repeats),
    }
    ratios = {"wind_demo_cli_rerun_changed_c/wind_demo_cli_cold": change / cold}
    return (
        results,
        ratios,
        {"cli_runs": "hairgraph run graphs/wind_demo.hgraph --cache (empty) --quiet, each in a fresh process"},
    )


def bench_render(repeats: int) -> tuple[dict, dict, dict]:
    """render.toon's seconds per drawing at 1280x720 on a demo-like shot, a plain pyrender
    FLAT render of the same meshes measured in the same run, and their ratio (the
    issue's bound: 2.5); see hairgraph.bench.render."""
    from .render import render_bench

    return render_bench(repeats=repeats)


def run_pipeline_bench(repeats: int = 3) -> dict:
    """docs/CONTRACTS.md's benchmark object for ``hairgraph bench pipeline``."""
    from .common import machine_info

    results, ratios, info = {}, {}, {}
    for part in (bench_match, bench_render, bench_graph, bench_cli):
        r, q, i = part(repeats)
        results.update(r)
        ratios.update(q)
        info.update(i)
    return {
        "bench": "pipeline",
        "machine": machine_info(),
        "results": results,
        "ratios": ratios,
        "info": info,
    }
