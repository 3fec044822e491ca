"""Evaluate > Write Outputs: the editor writes the graph's files and report.json into an
output folder, as ``hairgraph run --out`` does; an edit made meanwhile waits for the
write instead of cancelling it; a folder that cannot be written and a failing export
are said in the status line, and the live evaluation never writes files."""

from __future__ import annotations

import json
import os

import imageio.v3 as iio
import numpy as np

from tests.conftest import ROOT
from tests.support.small_graphs import shrink

WIND = ROOT / "graphs" / "wind_demo.hgraph"


def _small_wind_demo(w):
    assert w.open_file(WIND, confirm=False, offer_recovery=False)
    shrink(w.graph, WIND)


def _files_under(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def test_write_outputs_writes_the_files_and_the_report(make_window, qtbot, tmp_path):
    w = make_window(auto_eval=False)
    _small_wind_demo(w)
    out = tmp_path / "shot"
    ended = []
    w.live.written.connect(lambda status, folder: ended.append((status, folder)))
    with qtbot.waitSignal(w.live.written, timeout=600_000):
        assert w.write_outputs(out) == str(out)
    assert ended == [("ok", str(out))]
    report = json.loads((out / "report.json").read_text())
    assert [n["id"] for n in report["nodes"]] == w.graph.topological_order()
    assert report["matches"] and "errors" not in report
    written = _files_under(out)
    exports = [nid for nid, n in w.graph.nodes.items() if n.type.side_effect]
    listed = sorted(f for nid in exports for f in w.outputs[nid]["files"])
    assert listed and sorted(set(written) - {"report.json"}) == listed
    n_frames = w.outputs["toon"]["frames"].n_frames
    assert sum(f.endswith(".png") for f in written) == n_frames
    assert w.status_label.text() == f"wrote {len(listed)} files and report.json to {out}"
    assert w.output_folder() == str(out)  # the next Write Outputs goes there without asking

    # the live evaluation after an edit shows the change and writes nothing
    stamps = {f: os.stat(out / f).st_mtime_ns for f in written}
    w.graph.set("transition.c", 0.41)
    w.evaluate_now()
    assert w.wait_for_evaluation(600) == "ok"
    assert {f: os.stat(out / f).st_mtime_ns for f in written} == stamps

    # Write Outputs again: to the same folder without asking, rewriting what the edit changed
    with qtbot.waitSignal(w.live.written, timeout=600_000):
        assert w.write_outputs() == str(out)
    assert ended[-1] == ("ok", str(out))
    after = {f: os.stat(out / f).st_mtime_ns for f in written}
    kept = [f for f in written if f.endswith(".png") and after[f] == stamps[f]]
    changed = [f for f in written if f.endswith(".png") and after[f] != stamps[f]]
    assert kept and changed  # the key frames' files untouched, the in-betweens' rewritten


def test_an_edit_during_a_write_waits_for_it(make_window, qtbot, tmp_path):
    w = make_window(auto_eval=False)
    _small_wind_demo(w)
    out = tmp_path / "shot"
    c_written = float(w.graph.get("transition.c"))
    ended = []
    w.live.written.connect(lambda status, folder: ended.append(status))
    w.write_outputs(out)
    w.graph.set("transition.c", c_written * 0.5)  # at once, while the write runs or waits
    w.evaluate_now()
    messages = []
    w.live.status.connect(messages.append)
    qtbot.waitUntil(lambda: bool(ended), timeout=600_000)
    assert ended == ["ok"]
    assert any(m.startswith("writing outputs: ") for m in messages)  # its progress, behind the edit
    assert w.wait_for_evaluation(600) == "ok"
    report = json.loads((out / "report.json").read_text())
    assert {n["id"] for n in report["nodes"]} == set(w.graph.nodes)
    assert any(f.endswith(".mp4") for f in _files_under(out))
    # the edit was evaluated after the write, for the viewers, and the files are the graph
    # as it was when the write was asked for: the in-betweens differ
    shot = w.outputs["toon"]["frames"]
    assert shot.rendered().size == shot.n_frames
    pngs = sorted((out).rglob("*.png"))
    differ = [t for t in range(shot.n_frames) if not np.array_equal(iio.imread(pngs[t]), shot.frame(t))]
    assert differ and len(differ) < shot.n_frames  # the key frames are the same drawings


def test_a_folder_that_cannot_be_written_and_a_failing_export_are_said(make_window, qtbot, tmp_path):
    w = make_window(auto_eval=False)
    _small_wind_demo(w)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    ended = []
    w.live.written.connect(lambda status, folder: ended.append(status))
    assert w.write_outputs(blocker) is None
    assert ended and ended[-1].startswith("cannot write outputs to") and "not a folder" in ended[-1]
    assert "not a folder" in w.status_label.text() and blocker.read_text() == "not a folder"
    assert w.output_folder() is None  # not remembered: the next Write Outputs asks again

    frames_node = next(nid for nid, n in w.graph.nodes.items() if n.type_id == "export.frames")
    w.graph.set(f"{frames_node}.pattern", "frames/no_number.png")  # refused when the node runs
    out = tmp_path / "shot"
    with qtbot.waitSignal(w.live.written, timeout=600_000):
        w.write_outputs(out)
    assert ended[-1] == "failed"
    assert f"node {frames_node!r} failed" in w.status_label.text()
    report = json.loads((out / "report.json").read_text())
    assert [e["id"] for e in report["errors"]] == [frames_node]
    assert "integer field" in report["errors"][0]["reason"] or "frame number" in report["errors"][0]["reason"]
    assert not (out / "frames").exists()


def test_closing_during_a_write_asks_first(make_window, qtbot, tmp_path):
    from PySide6.QtWidgets import QMessageBox

    w = make_window(auto_eval=False)
    _small_wind_demo(w)
    asked = []
    w.ask = lambda title, *rest: asked.append(title) or QMessageBox.Cancel
    ended = []
    w.live.written.connect(lambda status, folder: ended.append(status))
    w.write_outputs(tmp_path / "shot")
    assert not w.close()  # kept open: the user chose to let the write finish
    assert asked == ["Writing outputs"] and w.isVisible()
    qtbot.waitUntil(lambda: bool(ended), timeout=600_000)
    assert ended == ["ok"] and (tmp_path / "shot" / "report.json").exists()
    w.ask = lambda *a: QMessageBox.Discard
