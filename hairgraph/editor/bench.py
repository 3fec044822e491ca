"""``hairgraph bench editor``: the animator's loop, from an edit to the frame on screen.

This module owns the figures the editor's frame-first evaluation is for: with a copy
of wind_demo open in the editor (offscreen, with a disk cache of its own, as
``hairgraph editor`` has the user's) and frame 30 in the frame viewer, the time
from an edit to that frame being redrawn in the viewer (``frames_shown``, after the
viewers refreshed and the events were processed; the key-frame view's key frame, frame
0, is drawn in the same first pass, under its sketch), against its peer measured in the
same run: the time until the whole shot is rendered, which is when the viewer showed a
frame before frames were evaluated first. Three edits, the animator's three: changing
``timeline.transition``'s c; moving the tip of a stroke of the key sketch at frame 32
and saving the sketch file (as the sketch tool does); moving the key camera. Medians
over repeats, each edit to another value, so every repeat recomputes what it changes.
And opening wind_demo after a run filled the disk cache: the time to the viewed frame
and to the whole shot in a window sharing that cache, against a window keeping its
results in memory only. And Write Outputs after changing c, to every file written,
against the same change run as ``hairgraph run`` at a shell.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

VIEWED_FRAME = 30
EDITED_SKETCH = "sketches/wind_2.sketch.json"  # the key frame at 32, beside the viewed frame
EDITS = ("change_c", "edit_sketch", "move_camera")


def _edit(w, kind: str, i: int, graph_dir: Path, start: dict) -> None:
    """Make edit ``kind`` number ``i`` (each repeat another value) in the editor window ``w``."""
    if kind == "change_c":
        w.graph.set("transition.c", start["c"] * (0.5 + 0.1 * i))
    elif kind == "edit_sketch":
        doc = json.loads(json.dumps(start["sketch"]))
        lock = sorted(doc["strands"])[0]
        doc["strands"][lock][-1][0] += 4.0 * (i + 1)  # the tip, some pixels to the right
        (graph_dir / EDITED_SKETCH).write_text(json.dumps(doc, indent=1) + "\n")
    else:
        x, y, z = start["camera"]
        w.graph.set("camera.position", [x + 0.004 * (i + 1), y, z])


def _shown_after(app, w, act) -> tuple[float, float, str]:
    """(seconds to the frames evaluated first on screen in window ``w``, seconds to the
    whole shot, the evaluation's status), from calling ``act()``: an edit or an open,
    after which the evaluation starts."""
    from PySide6.QtCore import QEventLoop, QTimer

    marks: dict[str, float] = {}
    loop = QEventLoop()

    def mark(_frames) -> None:
        marks.setdefault("shown", time.perf_counter())

    w.frames_shown.connect(mark)
    w.frames_shown.connect(loop.quit)
    QTimer.singleShot(600_000, loop.quit)
    t0 = time.perf_counter()
    try:
        act()
        w.evaluate_now()
        if "shown" not in marks:
            loop.exec()
        app.processEvents()  # the repaint of the viewer
    finally:
        w.frames_shown.disconnect(mark)
        w.frames_shown.disconnect(loop.quit)
    shown = marks.get("shown", time.perf_counter()) - t0
    status = w.wait_for_evaluation(1800)
    return shown, time.perf_counter() - t0, status


def _write_after_change(w, path: Path, cache: Path, tmp: Path, start_c: float, repeats: int) -> dict:
    """From changing c to the files written: Write Outputs in the window ``w`` (its
    caches warm, as after an editing session) against the same change run as ``hairgraph
    run`` at a shell (a fresh process, with the window's disk cache), alternately, each
    to a value of c of its own so each computes what the change makes."""
    from PySide6.QtCore import QEventLoop, QTimer

    from hairgraph.bench.common import timed_cli

    def write(folder: Path) -> str:
        ended: list[str] = []
        loop = QEventLoop()

        def done(status, _folder) -> None:
            ended.append(status)
            loop.quit()

        w.live.written.connect(done)
        QTimer.singleShot(600_000, loop.quit)
        try:
            w.write_outputs(folder)
            if not ended:
                loop.exec()
        finally:
            w.live.written.disconnect(done)
        return ended[0] if ended else "timeout"

    out, cli_out = tmp / "written", tmp / "written-by-run"
    if write(out) != "ok":  # the first write: every file
        raise RuntimeError("wind_demo's outputs were not written from the editor")
    times: dict[str, list[float]] = {"write_outputs_after_change_c": [], "hairgraph_run_after_change_c": []}
    for i in range(max(1, int(repeats))):
        w.graph.set("transition.c", start_c * (0.31 + 0.04 * i))
        t0 = time.perf_counter()
        status = write(out)
        times["write_outputs_after_change_c"].append(time.perf_counter() - t0)
        if status != "ok":
            raise RuntimeError(f"Write Outputs after changing c: {status}")
        if w.live.worker.disk is not None:
            w.live.worker.disk.flush()  # what the write made, on disk for the run beside it
        value = start_c * (0.33 + 0.04 * i)
        times["hairgraph_run_after_change_c"].append(
            timed_cli("run", path, "--out", cli_out, "--cache", cache, "--set", f"transition.c={value}", "--quiet")
        )
    return times


def _open_after_run(app, path: Path, tmp: Path, repeats: int) -> dict[str, list[float]]:
    """Opening ``path`` in a new window, from the call to the viewed frame (frame 0) on
    screen and to the whole shot: after a run filled a disk cache that the window shares
    (as ``hairgraph editor`` shares ``hairgraph run``'s), against a window keeping its
    results in memory only (the editor before it shared the cache), alternately."""
    from PySide6.QtCore import QSettings

    from hairgraph.cache import DiskCache
    from hairgraph.evaluate import Evaluator
    from hairgraph.fileformat import load

    from .app import MainWindow

    cache = tmp / "disk-cache"
    if Evaluator(load(path), disk=DiskCache(cache), out_dir=tmp / "out").evaluate().errors:
        raise RuntimeError("wind_demo did not run")
    times: dict[str, list[float]] = {}
    for i in range(max(1, int(repeats))):
        for name, disk in (("open_after_run", DiskCache(cache)), ("open_memory_only", None)):
            settings = QSettings(str(tmp / f"open-{i}-{name}.ini"), QSettings.IniFormat)
            w = MainWindow(settings=settings, recovery_dir=tmp / "recovery", auto_eval=False, disk=disk)
            w.show()
            try:

                def open_it(w=w) -> None:
                    if not w.open_file(path, confirm=False, offer_recovery=False):
                        raise RuntimeError(f"cannot open {path}")

                shown, whole, status = _shown_after(app, w, open_it)
                if status != "ok":
                    raise RuntimeError(f"wind_demo did not evaluate in the editor ({name}): {status}")
                times.setdefault(f"{name}_to_viewed_frame", []).append(shown)
                times.setdefault(f"{name}_to_whole_shot", []).append(whole)
            finally:
                w.worker.stop()
                w.close()
    return times


def run_editor_bench(repeats: int = 3) -> dict:
    """docs/CONTRACTS.md's benchmark object for ``hairgraph bench editor``."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("HAIRGRAPH_EDITOR_QUIET", "1")
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    import hairgraph.bench
    from hairgraph.bench.common import entry
    from hairgraph.cache import DiskCache

    from .app import MainWindow

    shipped = Path(__file__).resolve().parents[2] / "graphs"
    if not (shipped / "wind_demo.hgraph").exists():
        from ..errors import InputError

        raise InputError(
            f"{shipped / 'wind_demo.hgraph'} is not here: the editor benchmark runs in a checkout of hairgraph"
        )
    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory(prefix="hairgraph-bench-editor-") as tmp:
        graph_dir = Path(tmp) / "graphs"  # a copy: the sketch edit writes its file
        shutil.copytree(shipped, graph_dir)
        path = graph_dir / "wind_demo.hgraph"
        settings = QSettings(str(Path(tmp) / "settings.ini"), QSettings.IniFormat)
        # with a disk cache of its own, as ``hairgraph editor`` has the user's: the edits
        # pay for storing what they make
        edits_cache = Path(tmp) / "edits"
        w = MainWindow(
            settings=settings, recovery_dir=Path(tmp) / "recovery", auto_eval=False, disk=DiskCache(edits_cache)
        )
        w.show()
        try:
            assert w.open_file(path, confirm=False, offer_recovery=False)
            w.evaluate_now()
            if w.wait_for_evaluation(1800) != "ok":
                raise RuntimeError("wind_demo did not evaluate in the editor")
            shown = set(w.live.targets())  # exports write files: the editor does not run them
            failed = sorted(nid for nid, (state, *_rest) in w.states.items() if nid in shown and state != "ok")
            if failed:
                raise RuntimeError(f"wind_demo did not evaluate in the editor: {failed} not ok")
            w.frame_viewer.slider.setValue(VIEWED_FRAME)
            firsts: dict[str, list[float]] = {k: [] for k in EDITS}
            wholes: dict[str, list[float]] = {k: [] for k in EDITS}
            start = {
                "c": float(w.graph.get("transition.c")),
                "sketch": json.loads((graph_dir / EDITED_SKETCH).read_text()),
                "camera": [float(v) for v in w.graph.get("camera.position")],
            }
            for i in range(max(1, int(repeats))):
                for kind in EDITS:
                    shown, whole, status = _shown_after(app, w, lambda k=kind, n=i: _edit(w, k, n, graph_dir, start))
                    if status != "ok":
                        raise RuntimeError(f"wind_demo did not re-evaluate in the editor after {kind}: {status}")
                    firsts[kind].append(shown)
                    wholes[kind].append(whole)
            writes = _write_after_change(w, path, edits_cache, Path(tmp), start["c"], repeats)
        finally:
            w.worker.stop()
            w.close()
        opens = _open_after_run(app, path, Path(tmp), repeats)
    results, ratios = {}, {}
    for kind in EDITS:
        first, whole = statistics.median(firsts[kind]), statistics.median(wholes[kind])
        n = len(firsts[kind])
        results[f"{kind}_to_viewed_frame"] = entry(first, 1, "edits/s", n)
        results[f"{kind}_to_whole_shot"] = entry(whole, 1, "edits/s", n)
        ratios[f"{kind}_to_whole_shot/{kind}_to_viewed_frame"] = whole / first
    for name, samples in writes.items():
        results[name] = entry(statistics.median(samples), 1, "writes/s", len(samples))
    ratios["hairgraph_run_after_change_c/write_outputs_after_change_c"] = (
        results["hairgraph_run_after_change_c"]["seconds"] / results["write_outputs_after_change_c"]["seconds"]
    )
    for name, samples in opens.items():
        results[name] = entry(statistics.median(samples), 1, "opens/s", len(samples))
    for what in ("viewed_frame", "whole_shot"):
        ratios[f"open_memory_only_to_{what}/open_after_run_to_{what}"] = (
            results[f"open_memory_only_to_{what}"]["seconds"] / results[f"open_after_run_to_{what}"]["seconds"]
        )
    return {
        "bench": "editor",
        "machine": hairgraph.bench.machine_info(),
        "results": results,
        "ratios": ratios,
        "info": {
            "graph": "graphs/wind_demo.hgraph",
            "viewed_frame": VIEWED_FRAME,
            "drawn_first": "the viewed frame and the key-frame view's key frame (frame 0)",
            "edits": {
                "change_c": "timeline.transition c times 0.5, 0.6, ... per repeat",
                "edit_sketch": f"the tip of a stroke of {EDITED_SKETCH} (key frame 32) 4 px further right per repeat",
                "move_camera": "camera.key position 4 mm further right per repeat",
            },
            "opens": "wind_demo opened in a new window after a run filled the disk cache it shares, "
            "against a window with its results in memory only, alternately",
            "writes": "from changing c to every file and report.json written: Write Outputs in the window "
            "against hairgraph run in a fresh process with the window's disk cache, alternately",
        },
    }
