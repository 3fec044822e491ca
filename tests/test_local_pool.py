"""EvalContext.map on a pool of this process's threads (render.toon's GL threads): the
chunks run at the same time, their results and on_result come back in chunk order on
the evaluating thread, and a failure or a cancel returns only when no chunk is running."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from hairgraph import EvalContext
from hairgraph.errors import Cancelled


@pytest.fixture
def pool():
    with ThreadPoolExecutor(max_workers=2) as p:
        yield p


def test_chunks_run_at_once_and_come_back_in_order(pool):
    both = threading.Barrier(2, timeout=10)  # the first two chunks wait for each other
    caller = threading.get_ident()
    seen = []

    def chunk(i):
        if i < 2:
            both.wait()
        time.sleep(0.01 * (5 - i))  # later chunks finish sooner
        return i * i, threading.get_ident()

    ctx = EvalContext("node")
    out = ctx.map(chunk, range(5), on_result=lambda i, v: seen.append((i, threading.get_ident())), local_pool=pool)
    assert [v for v, _ in out] == [0, 1, 4, 9, 16]
    assert len({t for _, t in out[:2]}) == 2 and caller not in {t for _, t in out}
    assert seen == [(i, caller) for i in range(5)]


def test_without_a_pool_chunks_run_on_the_calling_thread():
    caller = threading.get_ident()
    out = EvalContext("node").map(lambda i: threading.get_ident(), range(3))
    assert out == [caller] * 3


def test_a_failing_chunk_fails_the_map_once_nothing_runs(pool):
    running, started = [0], []
    lock = threading.Lock()

    def chunk(i):
        with lock:
            running[0] += 1
            started.append(i)
        try:
            time.sleep(0.05)
            if i == 1:
                raise ValueError("chunk 1 is bad")
            return i
        finally:
            with lock:
                running[0] -= 1

    with pytest.raises(ValueError, match="chunk 1 is bad"):
        EvalContext("node").map(chunk, range(20), local_pool=pool)
    assert running[0] == 0  # no chunk still writing when the error arrives
    assert len(started) < 20  # the chunks not started were dropped


def test_a_cancel_stops_the_chunks_and_waits_for_those_running(pool):
    cancel = threading.Event()
    running, finished = [0], []
    lock = threading.Lock()

    def chunk(i):
        with lock:
            running[0] += 1
        time.sleep(0.05)
        if i == 2:
            cancel.set()
        with lock:
            running[0] -= 1
            finished.append(i)
        return i

    with pytest.raises(Cancelled):
        EvalContext("node", cancel_event=cancel).map(chunk, range(40), local_pool=pool)
    assert running[0] == 0
    assert len(finished) < 40
