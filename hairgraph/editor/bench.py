"""``hairgraph bench editor``: the animator's loop, from an edit of c to the frame on screen.

This module owns the one figure the editor's frame-first evaluation is for: with
wind_demo open in the editor (offscreen) and frame 30 in the frame viewer, the time
from changing ``timeline.transition``'s c to that frame being redrawn in the viewer
(``frames_shown``, after the viewers refreshed and the events were processed), against
its peer measured in the same run: the time until the whole shot is rendered, which is
when the viewer showed a frame before frames were evaluated first. Medians over
repeats, each with another c, so every repeat recomputes the transition and what
follows it.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

VIEWED_FRAME = 30


def run_editor_bench(repeats: int = 3) -> dict:
    """docs/CONTRACTS.md's benchmark object for ``hairgraph bench editor``."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("HAIRGRAPH_EDITOR_QUIET", "1")
    from PySide6.QtCore import QEventLoop, QSettings, QTimer
    from PySide6.QtWidgets import QApplication

    import hairgraph.bench

    from .app import MainWindow

    path = Path(__file__).resolve().parents[2] / "graphs" / "wind_demo.hgraph"
    if not path.exists():
        from ..errors import InputError

        raise InputError(f"{path} is not here: the editor benchmark runs in a checkout of hairgraph")
    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory(prefix="hairgraph-bench-editor-") as tmp:
        settings = QSettings(str(Path(tmp) / "settings.ini"), QSettings.IniFormat)
        w = MainWindow(settings=settings, recovery_dir=Path(tmp) / "recovery", auto_eval=False)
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
            firsts, wholes = [], []
            marks: dict[str, float] = {}
            w.frames_shown.connect(lambda _f: marks.setdefault("shown", time.perf_counter()))
            c0 = float(w.graph.get("transition.c"))
            for i in range(max(1, int(repeats))):
                marks.clear()
                t0 = time.perf_counter()
                w.graph.set("transition.c", c0 * (0.5 + 0.1 * i))
                w.evaluate_now()
                loop = QEventLoop()
                w.frames_shown.connect(loop.quit)
                QTimer.singleShot(600_000, loop.quit)
                loop.exec()
                w.frames_shown.disconnect(loop.quit)
                app.processEvents()  # the repaint of the viewer
                firsts.append(marks.get("shown", time.perf_counter()) - t0)
                status = w.wait_for_evaluation(1800)
                if status != "ok":
                    raise RuntimeError(f"wind_demo did not re-evaluate in the editor: {status}")
                wholes.append(time.perf_counter() - t0)
        finally:
            w.worker.stop()
            w.close()
    first, whole = statistics.median(firsts), statistics.median(wholes)
    n = len(firsts)
    return {
        "bench": "editor",
        "machine": hairgraph.bench.machine_info(),
        "results": {
            "change_c_to_viewed_frame": {"seconds": first, "rate": 1.0 / first, "unit": "edits/s", "repeats": n},
            "change_c_to_whole_shot": {"seconds": whole, "rate": 1.0 / whole, "unit": "edits/s", "repeats": n},
        },
        "ratios": {"change_c_to_whole_shot/change_c_to_viewed_frame": whole / first},
        "info": {"graph": "graphs/wind_demo.hgraph", "viewed_frame": VIEWED_FRAME},
    }
