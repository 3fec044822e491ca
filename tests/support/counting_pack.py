"""Small test nodes: counting, failing, slow, file-reading and file-writing nodes.

Like Gaffer's ``numComputeCalls`` nodes: each compute appends a line to the file its
``counter`` parameter names, so tests (and other processes) can count computes.
"""

from __future__ import annotations

import os
import time

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node


def _count(counter: str, what: str) -> None:
    if counter:
        with open(counter, "a") as f:
            f.write(what + "\n")


def counts(counter) -> dict:
    try:
        lines = open(counter).read().split()
    except FileNotFoundError:
        return {}
    out = {}
    for line in lines:
        out[line] = out.get(line, 0) + 1
    return out


@node("test.source", category="Test")
class Source:
    """A number."""

    value = Param(1.0, min=-1e9, max=1e9, doc="the number")
    counter = Param("", doc="file to count computes in")
    tag = Param("src", doc="name written to the counter")
    out = Out(float)

    def compute(self, *, value, counter, tag):
        _count(counter, tag)
        return {"out": value}


@node("test.add", category="Test")
class Add:
    """a + b + k."""

    a = In(float)
    b = In(float, optional=True)
    k = Param(0.0, doc="added")
    counter = Param("")
    tag = Param("add")
    out = Out(float)

    def compute(self, a, b, *, k, counter, tag):
        _count(counter, tag)
        return {"out": a + (b or 0.0) + k}


@node("test.warn", category="Test")
class Warn:
    """a, passed through, with a warning (a node whose result comes with a caveat)."""

    a = In(float)
    message = Param("the stroke is 30 px longer than the lock", doc="the warning")
    counter = Param("")
    tag = Param("warn")
    out = Out(float)

    def compute(self, a, *, message, counter, tag, ctx):
        _count(counter, tag)
        ctx.warn(message)
        return {"out": a}


@node("test.array", category="Test")
class MakeArray:
    """An array of n values."""

    x = In(float, optional=True)
    n = Param(4, min=0, max=10_000_000)
    counter = Param("")
    tag = Param("array")
    out = Out(np.ndarray)

    def compute(self, x, *, n, counter, tag):
        _count(counter, tag)
        return {"out": np.full(n, x or 0.0)}


@node("test.sum", category="Test")
class Sum:
    """The sum of an array."""

    arr = In(np.ndarray)
    out = Out(float)

    def compute(self, arr):
        return {"out": float(arr.sum())}


@node("test.fail", category="Test")
class Fail:
    """Always fails."""

    a = In(float, optional=True)
    reason = Param("bad data")
    crash = Param(False, doc="fail as a bug would (RuntimeError), not as bad input")
    out = Out(float)

    def compute(self, a, *, reason, crash):
        if crash:
            raise RuntimeError(reason)
        raise NodeInputError(reason)


@node("test.slow", category="Test")
class Slow:
    """Reports progress for ``seconds``; a cancellation point at every step."""

    a = In(float, optional=True)
    seconds = Param(1.0, min=0.0, max=60.0)
    out = Out(float)

    def compute(self, a, *, seconds, ctx):
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            ctx.progress((time.perf_counter() - t0) / max(seconds, 1e-9), "working")
            time.sleep(0.005)
        return {"out": (a or 0.0) + 1.0}


@node("test.read", category="Test")
class ReadFile:
    """The length of a file's content, with the file's size and mtime as fingerprint."""

    path = Param("data.txt", kind="path")
    counter = Param("")
    out = Out(float)

    def fingerprint(self, params, ctx):
        p = ctx.resolve_input(params["path"])
        try:
            st = os.stat(p)
        except FileNotFoundError:
            return None
        return [st.st_size, st.st_mtime_ns]

    def compute(self, *, path, counter, ctx):
        _count(counter, "read")
        p = ctx.resolve_input(path)
        if not p.exists():
            raise NodeInputError(f"{p}: no such file")
        return {"out": float(len(p.read_bytes()))}


@node("test.write", category="Test", side_effect=True)
class WriteFile:
    """Writes its input as text under the output folder."""

    a = In(float)
    file = Param("result.txt", kind="outpath")
    out = Out(str)

    def compute(self, a, *, file, ctx):
        p = ctx.output_path(file)
        p.write_text(repr(a))
        return {"out": str(p)}


def node_classes():
    return [Source, Add, Warn, MakeArray, Sum, Fail, Slow, ReadFile, WriteFile]
