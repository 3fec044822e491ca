"""Live evaluation: the editor's graph evaluated in the background as it is edited.

``LiveEvaluation`` owns the ``EvalThread`` and everything between an edit and what the
viewers show: every change that dirties nodes schedules a job (debounced, and
cancelling a running one, so a slider drag never queues work); each job gets a new
generation, and the worker's events and results of an older one are dropped; the
frame in the frame viewer is evaluated first (``frames_shown``), and scrubbing to a
frame the background pass has not drawn yet puts that frame first. It keeps what the
jobs made by node id (``outputs``, ``states``, timings), re-filing it when a node is
renamed (ids are not part of cache keys: a rename evaluates nothing), and reports
through signals: a node's state for its badge and the panel (``node_state_changed``),
the status-bar line (``status``), a job running (``running``), new outputs for the
viewers (``outputs_changed``) and the end of a job (``evaluated``). It knows no widget
but the frame viewer, whose current frame goes first.

``write_outputs`` is the editor's ``hairgraph run``: the whole graph, exports included,
into an output folder with its report.json, as the graph stood when asked. Edits made
meanwhile wait for it (their live job runs next) and do not cancel it; Cancel does.
Its end is the ``written`` signal and a status line that says what was written where.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QEventLoop, QObject, QTimer, Signal

from hairgraph.evaluate import NodeStatus

from .canvas import _short_seconds
from .worker import EvalThread

DEBOUNCE_MS = 40  # an edit waits this long for the next one before a job starts
REFOCUS_MS = 150  # scrubbing settles this long before the viewed frame is put first


class LiveEvaluation(QObject):
    evaluated = Signal(str)  # "ok" | "cancelled" | error: a job of the current generation ended
    frames_shown = Signal(object)  # the frames (tuple) evaluated first and shown, before the rest
    node_state_changed = Signal(str, str, str, str, object)  # node id, state, badge text, reason, progress
    outputs_changed = Signal()  # ``outputs`` has something new for the viewers
    status = Signal(str)  # the status-bar line
    running = Signal(bool)  # a job was submitted (True), or the current one ended (False)
    written = Signal(str, str)  # a write job ended: "ok" | "failed" | "cancelled" | error, the folder

    def __init__(self, doc, frame_viewer, auto_eval: bool = True, parent=None, disk=None):
        super().__init__(parent)
        self.doc = doc
        self.frame_viewer = frame_viewer
        # () -> shot frames other viewers show, evaluated first with the frame viewer's
        self.also_shown = None
        self.auto_eval = auto_eval
        self.outputs: dict[str, dict] = {}
        self.states: dict[str, tuple] = {}  # node id -> (state, text, reason)
        self.last_seconds: dict[str, float] = {}
        self.last_computed: list[str] = []
        self.last_cached: list[str] = []
        self.gen = 0
        self._job_ids: dict[str, str] = {}  # renames since the current job was submitted: job id -> id now
        # The current generation's job was submitted and has not reported its end. Not
        # the worker's busy(): a job served from memory ends before its end is delivered.
        self._job_pending = False
        self._writes: dict[int, str] = {}  # generation of a write job -> its folder

        self.worker = EvalThread(self, disk=disk)  # disk: a DiskCache shared with runs, or None
        self.worker.node_event.connect(self._on_node_event)
        self.worker.job_done.connect(self._on_job_done)
        self.worker.job_partial.connect(self._on_job_partial)
        self.worker.start()
        self._eval_timer = QTimer(self, singleShot=True, interval=DEBOUNCE_MS)
        self._eval_timer.timeout.connect(self.evaluate_now)
        self._refocus_timer = QTimer(self, singleShot=True, interval=REFOCUS_MS)
        self._refocus_timer.timeout.connect(self._refocus_on_viewed_frame)
        frame_viewer.frame_changed.connect(self._on_viewed_frame)
        doc.changed.connect(self._on_graph_change)
        doc.reset.connect(self._on_reset)

    @property
    def graph(self):
        return self.doc.graph

    def stop(self) -> None:
        """End the worker thread (the window is closing)."""
        self.worker.stop()

    # the document's events ------------------------------------------------------------
    def _on_reset(self):
        self.outputs.clear()
        self.states.clear()
        for nid in self.graph.nodes:
            self._set_state(nid, "dirty")
        self.outputs_changed.emit()
        self.schedule_eval()

    def _on_graph_change(self, event: str, info: dict):
        if event == "node_renamed":
            self._on_rename(info["old"], info["node"])
        if event == "node_removed":
            self.outputs.pop(info["node"], None)
            self.states.pop(info["node"], None)
        dirty = [n for n in info.get("dirty", ()) if n in self.graph.nodes]
        for nid in dirty:
            self._set_state(nid, "dirty")
        if dirty or event == "node_removed":
            self.schedule_eval()

    def _on_rename(self, old: str, new: str):
        """Everything kept by node id follows; nothing is dirtied or evaluated."""
        for d in (self.outputs, self.states, self.last_seconds):
            if old in d:
                d[new] = d.pop(old)
        self.last_computed = [new if n == old else n for n in self.last_computed]
        self.last_cached = [new if n == old else n for n in self.last_cached]
        # Events and results of a job already submitted still carry the old id.
        for k, v in self._job_ids.items():
            if v == old:
                self._job_ids[k] = new
        if old not in self._job_ids and old not in self._job_ids.values():
            self._job_ids[old] = new
        # The worker keeps nothing by node id (its memory cache is keyed by content).
        self.outputs_changed.emit()

    def _job_id(self, nid: str) -> str:
        """A node id in the current job's events, as it is called now."""
        return self._job_ids.get(nid, nid)

    # scheduling -----------------------------------------------------------------------
    def set_auto_eval(self, on: bool):
        self.auto_eval = on
        if on:
            self.schedule_eval()

    def schedule_eval(self):
        if self.auto_eval:
            self._eval_timer.start()

    def is_scheduled(self) -> bool:
        """An edit is waiting out the debounce: a job is about to start."""
        return self._eval_timer.isActive()

    def targets(self) -> list[str]:
        """What the viewers can show: every node that is not an export (exports write
        files: they run from the command line). Every one of them, not only the last: a
        pull stops at the first cached node, and an upstream node the viewers show (after
        an undo back to a cached state, say) must not keep a stale value. A node already
        in the memory cache costs a dictionary lookup."""
        return sorted(nid for nid, n in self.graph.nodes.items() if not n.type.side_effect)

    def evaluate_now(self):
        self._eval_timer.stop()
        if self.worker.busy() and not self.worker.writing():
            self.worker.cancel()  # superseded: the worker runs only the newest job next (after a write)
        self.gen += 1
        self._job_ids = {}
        self.last_computed, self.last_cached = [], []
        targets = self.targets()
        self._job_pending = bool(targets)
        if not targets:
            return
        self.worker.submit(self.graph.copy(), targets, self.gen, first_frames=self.viewed_frames())
        self.running.emit(True)
        self.status.emit("evaluating…")

    def write_outputs(self, out_dir) -> bool:
        """Evaluate the whole graph, exports included, writing its files and report.json
        into the folder ``out_dir`` (made if missing), as ``hairgraph run --out`` does,
        with the editor's caches: what the viewers already show is not made again, and
        an export rewrites only the frames that changed since it last wrote there.
        Returns False (said in the status line) for a folder that cannot be made."""
        out = Path(out_dir)
        try:  # refused before anything else is touched: the live job in flight goes on
            if out.exists() and not out.is_dir():
                raise OSError(f"{out} is a file, not a folder")
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            why = e.strerror or str(e)
            self.status.emit(f"cannot write outputs to {out}: {why}")
            self.written.emit(f"cannot write outputs to {out}: {why}", str(out))
            return False
        self._eval_timer.stop()
        if self.worker.busy() and not self.worker.writing():
            self.worker.cancel()  # the live job's work is the write's too: it starts over, cached
        self.gen += 1
        self._job_ids = {}
        self.last_computed, self.last_cached = [], []
        self._writes[self.gen] = str(out)
        self._job_pending = True
        report_as = self.graph.path or "untitled.hgraph"
        self.worker.submit(self.graph.copy(), None, self.gen, out_dir=out, report_as=str(report_as))
        self.running.emit(True)
        self.status.emit(f"writing outputs to {out}…")
        return True

    def cancel_eval(self) -> bool:
        """Cancel the running job; False when none runs."""
        if not self.worker.busy():
            return False
        self.worker.cancel()
        return True

    def wait_for_evaluation(self, timeout_s: float = 300.0) -> str:
        """Block (running the event loop) until the current job ends; its status."""
        if not self._eval_timer.isActive() and not self._job_pending:
            return "idle"
        result = {"status": "timeout"}
        loop = QEventLoop()

        def done(status):
            result["status"] = status
            loop.quit()

        self.evaluated.connect(done)
        QTimer.singleShot(int(timeout_s * 1000), loop.quit)
        loop.exec()
        self.evaluated.disconnect(done)
        return result["status"]

    # frames first ---------------------------------------------------------------------
    def viewed_frames(self) -> tuple[int, ...] | None:
        """The frame in the frame viewer and those other viewers show (``also_shown``:
        the key-frame view's key frame, whose render lies under the sketch), to evaluate
        (and show) before the rest of the shot; None when no node works per frame (there
        is nothing to put first)."""
        if not any(n.type.frame_aware for n in self.graph.nodes.values()):
            return None
        frames = {int(self.frame_viewer.slider.value())}
        last = int(self.frame_viewer.slider.maximum())
        if self.also_shown is not None:
            frames.update(int(t) for t in self.also_shown() if 0 <= int(t) <= last)
        return tuple(sorted(frames))

    def _on_viewed_frame(self, t: int):
        if self.worker.busy() and not self.frame_viewer.has_frame(t):
            self._refocus_timer.start()

    def _refocus_on_viewed_frame(self):
        if self.worker.busy() and not self.frame_viewer.has_frame(self.frame_viewer.slider.value()):
            self.evaluate_now()  # the frames already made are reused: only the order changes

    # node states ----------------------------------------------------------------------
    def _set_state(self, nid, state, text="", reason="", progress=None):
        self.states[nid] = (state, text, reason)
        badge = text
        if state == "dirty" and nid in self.last_seconds:
            badge = f"dirty · {_short_seconds(self.last_seconds[nid])}"
        self.node_state_changed.emit(nid, state, badge, reason, progress)

    def _set_cached(self, nid, warnings=()):
        """A node served from a cache, with the warnings its compute gave (kept with it)."""
        t = self.last_seconds.get(nid)
        self._set_state(nid, "ok", f"cached{f' · {_short_seconds(t)}' if t is not None else ''}", "; ".join(warnings))

    def status_text(self, nid) -> str:
        """A node's state in words, for the parameter panel."""
        st = self.states.get(nid)
        if not st:
            return ""
        state, text, reason = st
        s = {"ok": "up to date", "dirty": "dirty (not evaluated yet)", "computing": "computing…"}.get(state, state)
        if text and state != "dirty":
            s += f" · {text}"
        if reason:
            s += f": {reason}"
        return s

    # the worker's events --------------------------------------------------------------
    def _merge_outputs(self, result) -> None:
        for nid, outs in result.outputs.items():
            nid = self._job_id(nid)
            if nid in self.graph.nodes:
                self.outputs[nid] = outs

    def _on_node_event(self, gen, event, nid, ticket):
        info = self.worker.take(ticket) or {}
        if gen != self.gen and gen in self._writes and event == "node_progress":
            # a write the edits since wait behind: its progress still reaches the status line
            self.status.emit(f"writing outputs: {nid} {info.get('fraction', 0.0) * 100:.0f}%…")
            return
        nid = self._job_id(nid) if gen == self.gen else nid
        if gen != self.gen or nid not in self.graph.nodes:
            return
        if event == "node_started":
            self._set_state(nid, "computing", "computing", progress=0.0)
        elif event == "node_progress":
            f = info.get("fraction", 0.0)
            self._set_state(nid, "computing", f"{f * 100:.0f}%", progress=f)
            self.status.emit(f"{nid}: {f * 100:.0f}% {info.get('message', '')}")
        elif event == "node_finished":
            st = info["stats"]
            self.last_seconds[nid] = st.seconds
            if nid not in self.last_computed:  # a job's frames-first pass computes some nodes twice
                self.last_computed.append(nid)
            self._set_state(nid, "ok", _short_seconds(st.seconds), reason="; ".join(st.warnings))
        elif event == "node_cached":
            self.last_cached.append(nid)
            st = info.get("stats")
            self._set_cached(nid, st.warnings if st is not None else ())
        elif event == "node_failed":
            st = info["stats"]
            reason = st.error or "failed"
            if st.status is NodeStatus.INCOMPLETE:
                self._set_state(nid, "incomplete", "needs input", reason)
            elif st.status is NodeStatus.BLOCKED:
                self._set_state(nid, "blocked", "upstream failed", reason)
            else:
                self._set_state(nid, "failed", "failed", reason)

    def _on_job_partial(self, gen, ticket):
        result = self.worker.take(ticket)
        if gen != self.gen or result is None:
            return
        self._merge_outputs(result)
        self.outputs_changed.emit()  # before frames_shown: the frame is on screen when it fires
        self.status.emit(f"frame {', '.join(map(str, result.frames or ()))} shown; rendering the rest…")
        self.frames_shown.emit(result.frames)

    def _on_job_done(self, gen, ticket, status):
        result = self.worker.take(ticket)
        folder = self._writes.pop(gen, None)
        if gen != self.gen:
            if folder is not None:  # a write the user's edits did not cancel: say how it ended
                self._say_written(result, status, folder)
            return
        self._job_pending = False
        self.running.emit(False)
        if result is not None:
            self._merge_outputs(result)
            for nid, st in result.stats.items():
                nid = self._job_id(nid)
                # Memory hits emit no event (the engine keeps that path bare): mark them here.
                if st.cached and self.states.get(nid, ("",))[0] != "ok" and nid in self.graph.nodes:
                    self._set_cached(nid, st.warnings)
            for nid, warnings in result.kept_warnings.items():
                # not needed this time (all after it came from a cache): its result, and
                # so its warnings, are in what was shown
                nid = self._job_id(nid)
                if nid in self.graph.nodes and self.states.get(nid, ("ok",))[0] == "ok":
                    self._set_cached(nid, warnings)
            n_err = sum(1 for st in result.stats.values() if st.status is NodeStatus.FAILED)
            self.status.emit(
                f"evaluated: {len(self.last_computed)} computed, "
                f"{len(set(result.stats) - set(self.last_computed))} cached" + (f", {n_err} failed" if n_err else "")
            )
            self.outputs_changed.emit()
        elif status == "cancelled":
            for nid, (state, *_r) in list(self.states.items()):
                if state == "computing":
                    self._set_state(nid, "dirty", "cancelled")
            self.status.emit("evaluation cancelled")
        else:
            self.status.emit(f"evaluation error: {status}")
        if folder is not None:
            self._say_written(result, status, folder)
        if not self._eval_timer.isActive():  # else a newer job is about to start: wait for it
            self.evaluated.emit(status)

    def _say_written(self, result, status: str, folder: str) -> None:
        """The status line and ``written`` signal at the end of a write job."""
        if status == "cancelled":
            self.status.emit(f"writing outputs cancelled: the files written so far in {folder} are whole")
        elif status != "ok":
            self.status.emit(f"writing outputs to {folder} failed: {status}")
        elif result is not None and result.errors:
            roots = result.failed_roots() or sorted(result.errors)
            self.status.emit(f"writing outputs: node {roots[0]!r} failed (see {folder}/report.json)")
            status = "failed"
        else:
            files = sum(
                len(outs.get("files", ()))
                for nid, outs in (result.outputs if result is not None else {}).items()
                if nid in self.graph.nodes and self.graph.nodes[nid].type.side_effect
            )
            self.status.emit(f"wrote {files} files and report.json to {folder}")
        self.written.emit(status, folder)
