"""Live evaluation off the UI thread: a QThread that evaluates snapshots of the graph.

Each job is ``(graph.copy(), targets, generation)``: the worker evaluates a snapshot, so
the user keeps editing the live Graph while a job runs and no lock is needed on it; a
MemoryCache shared by every job (and touched only by this thread) keeps unchanged nodes
free, so a parameter edit recomputes only what is downstream of it. Evaluator events
come back as a Qt signal (queued to the UI thread) tagged with the job's generation, so
events of a superseded job are ignored. Cancellation sets both the Evaluator's event
and a flag checked at every node start and progress report, which closes the window
where ``Evaluator.evaluate`` clears its own event at the start of a job.

A job may name the frames to show first (the frame in the viewer): it is then
evaluated for those frames only (``job_partial``), and then for the whole shot, which
reuses the frames already made (frame-aware nodes keep their pieces in the shared
memory cache). A newer job arriving in between drops the rest of the older one.

A write job (Write Outputs: the whole graph, exports included, into an output folder,
and its ``report.json``) is the user's explicit command: it is never dropped for a
newer job nor cancelled by one (only ``cancel``, the user's Cancel, stops it); the
newest live job runs after it.
"""

from __future__ import annotations

import importlib
import itertools
import os
import queue
import threading
import time

from PySide6.QtCore import QThread, Signal

from hairgraph.cache import MemoryCache
from hairgraph.errors import Cancelled
from hairgraph.evaluate import Evaluator
from hairgraph.report import run_report, write_report

PROGRESS_INTERVAL = 0.05  # seconds between progress signals of one node (the UI needs no more)


def import_native_stacks() -> None:
    """Import, on the calling (UI) thread, the native stacks the nodes load lazily: pyrender
    with PyOpenGL (EGL, as the renderers use it), pyopencl and USD. Importing PyOpenGL
    builds thousands of ctypes function types; one crash of the editor tests (a garbage
    collection on the UI thread) caught the worker doing that. A precaution, not a proven
    cure: an import done here, before the worker starts, cannot race. A stack that is not
    installed is left to the node that needs it to report."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    # pyrender before OpenGL.GL: it installs PyOpenGL's EGL platform in the order PyOpenGL needs
    for name in ("pyrender", "OpenGL.GL", "pyopencl", "pxr.Usd"):
        try:
            importlib.import_module(name)
        except Exception:
            pass


class EvalThread(QThread):
    """The worker. Its signals carry only ints and strings across the thread boundary: a
    Python payload (an event's info, an EvalResult) waits in ``_payloads`` under a ticket
    that the receiver hands to ``take``. A precaution against PySide6's known trouble
    with Python objects in cross-thread ``Signal(object)`` (PYSIDE-3124); plain values are
    copied by Qt itself. (It did not by itself stop the editor tests' garbage-collection
    crash: tests/editor/conftest.py collects with no worker running.)"""

    node_event = Signal(int, str, str, int)  # generation, event, node id, ticket of its info
    job_done = Signal(int, int, str)  # generation, ticket of the EvalResult or None, "ok" | "cancelled" | error
    job_partial = Signal(int, int)  # generation, ticket of the EvalResult of the frames shown first

    def __init__(self, parent=None, disk=None):
        super().__init__(parent)
        self.memory = MemoryCache()
        self.disk = disk
        self._jobs: queue.Queue = queue.Queue()
        self._cancel = threading.Event()
        self._evaluator: Evaluator | None = None
        self._lock = threading.Lock()
        self._current = -1
        self._stop = False
        self._last_progress: dict[str, float] = {}
        self._payloads: dict[int, object] = {}
        self._payloads_lock = threading.Lock()
        self._tickets = itertools.count()
        self._writes = 0  # write jobs submitted and not ended (they are never dropped)

    def _park(self, payload) -> int:
        """A ticket for ``payload``, which waits here until ``take``."""
        with self._payloads_lock:
            ticket = next(self._tickets)
            self._payloads[ticket] = payload
        return ticket

    def take(self, ticket: int):
        """The payload a signal's ticket names (once; None for an unknown ticket)."""
        with self._payloads_lock:
            return self._payloads.pop(ticket, None)

    # called from the UI thread ------------------------------------------------------
    def start(self, *args) -> None:
        import_native_stacks()
        super().start(*args)

    def submit(self, graph, targets, generation: int, out_dir=None, first_frames=None, report_as=None) -> None:
        """Queue a job; ``first_frames`` (shot frames, or None) are evaluated, and
        reported with ``job_partial``, before the whole shot. ``targets`` None: every
        sink. ``report_as`` (the graph's file, or a name for an untitled one): a write
        job, which writes ``out_dir/report.json`` after the evaluation."""
        targets = None if targets is None else list(targets)
        if report_as is not None:
            with self._lock:
                self._writes += 1
        self._jobs.put((graph, targets, generation, out_dir, first_frames, report_as))

    def cancel(self) -> None:
        with self._lock:
            self._cancel.set()
            if self._evaluator is not None:
                self._evaluator.cancel()

    def busy(self) -> bool:
        return self._current >= 0

    def writing(self) -> bool:
        """A write job runs or waits: a newer live job waits for it, and cancels nothing."""
        return self._writes > 0

    def stop(self) -> None:
        self._stop = True
        self.cancel()
        self._jobs.put(None)
        # A QThread destroyed while its thread runs takes the process down: wait for the
        # running node to reach its next cancellation point, which takes seconds at most.
        self.wait(120_000)
        if self.disk is not None:
            self.disk.flush()  # what the session made, stored before the window goes

    # the worker thread ----------------------------------------------------------------
    def run(self):
        pending = []  # jobs taken from the queue and not yet run (a live job behind a write)
        while not self._stop:
            if not pending:
                pending.append(self._jobs.get())
            while not self._jobs.empty():
                pending.append(self._jobs.get())
            if None in pending or self._stop:
                break
            # The newest write first (an older one is superseded by it), then, of the live
            # jobs, only the newest: an older one was superseded by later edits.
            writes = [j for j in pending if j[5] is not None]
            lives = [j for j in pending if j[5] is None]
            for dropped in writes[:-1]:
                self._end_write(dropped[2], None, "cancelled")
            job = writes[-1] if writes else lives[-1]
            pending = lives[-1:] if writes else []
            self._run_job(job)

    def _end_write(self, gen: int, result, status: str) -> None:
        with self._lock:
            self._writes -= 1
        self.job_done.emit(gen, self._park(result), status)

    def _run_job(self, job) -> None:
        """Run one job: a live job stops after its frames-first pass when a newer one
        waits; a write job always runs whole."""
        graph, targets, gen, out_dir, first_frames, report_as = job
        with self._lock:
            self._cancel.clear()
            # write-behind: the frame in view does not wait for what it made to be stored
            ev = Evaluator(graph, memory=self.memory, disk=self.disk, out_dir=out_dir, write_behind=True)
            self._evaluator = ev
            self._current = gen
        ev.subscribe(lambda event, info, gen=gen: self._relay(gen, event, info))
        result, status = None, "cancelled"
        try:
            if first_frames is not None:
                self.job_partial.emit(gen, self._park(ev.evaluate(targets, frames=first_frames)))
            if report_as is not None or self._jobs.empty():  # else superseded: the newer job runs next
                t0 = time.perf_counter()
                result = ev.evaluate(targets)
                status = "ok"
                if report_as is not None:
                    seconds = time.perf_counter() - t0
                    write_report(out_dir, run_report(ev, graph, result, graph_file=report_as, seconds=seconds))
        except Cancelled:
            result, status = None, "cancelled"
        except Exception as e:  # a bad target list, an unwritable folder, an engine bug: report, keep running
            status = f"{type(e).__name__}: {e}"
            if report_as is None:
                result = None
        finally:
            ev.close()
            with self._lock:
                self._evaluator = None
                self._current = -1
        if report_as is not None:
            self._end_write(gen, result, status)
        else:
            self.job_done.emit(gen, self._park(result), status)

    def _relay(self, gen: int, event: str, info: dict) -> None:
        if self._cancel.is_set() and event in ("node_started", "node_progress"):
            raise Cancelled("cancelled")
        nid = info.get("node", "")
        if event == "node_progress":
            now = time.monotonic()
            if now - self._last_progress.get(nid, 0.0) < PROGRESS_INTERVAL and info.get("fraction", 0) < 1.0:
                return
            self._last_progress[nid] = now
        self.node_event.emit(gen, event, nid, self._park(dict(info)))
