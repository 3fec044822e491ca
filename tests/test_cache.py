"""The disk cache: reused across processes, verified on read, never returns a corrupt entry."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np

from hairgraph.cache import DiskCache
from hairgraph.evaluate import Evaluator
from hairgraph.graph import Graph
from tests.conftest import ROOT, cli_env


def _graph(registry, counter):
    g = Graph(registry)
    g.add("test.source", "s", value=3.0, counter=counter.path, tag="s")
    g.add("test.array", "arr", n=1000, counter=counter.path, tag="arr")
    g.connect("s.out", "arr.x")
    return g


SCRIPT = textwrap.dedent(
    """
    import sys
    from hairgraph.cache import DiskCache
    from hairgraph.evaluate import Evaluator
    from hairgraph.graph import Graph
    from hairgraph.registry import Registry
    from tests.support import counting_pack
    r = Registry()
    for c in counting_pack.node_classes():
        r.register(c)
    g = Graph(r)
    g.add("test.source", "s", value=float(sys.argv[3]), counter=sys.argv[2], tag="s")
    g.add("test.array", "arr", n=1000, counter=sys.argv[2], tag="arr")
    g.connect("s.out", "arr.x")
    print(Evaluator(g, disk=DiskCache(sys.argv[1])).pull("arr.out").sum())
    """
)


def test_disk_cache_is_reused_across_processes(tmp_path, counter):
    def run(value):
        out = subprocess.run(
            [sys.executable, "-c", SCRIPT, str(tmp_path / "cache"), counter.path, str(value)],
            capture_output=True,
            text=True,
            env=cli_env(),
            cwd=ROOT,
            check=True,
        )
        return float(out.stdout)

    assert run(3.0) == 3000.0
    assert counter() == {"s": 1, "arr": 1}
    assert run(3.0) == 3000.0  # a new process: everything from disk
    assert counter() == {"s": 1, "arr": 1}
    assert run(4.0) == 4000.0  # a changed parameter recomputes its downstream only
    assert counter() == {"s": 2, "arr": 2}


def _entries(root):
    return sorted(root.rglob("*.hgc"))


def test_corrupt_and_truncated_entries_are_dropped_and_recomputed(tmp_path, registry, counter):
    root = tmp_path / "cache"
    g = _graph(registry, counter)
    Evaluator(g, disk=DiskCache(root)).pull("arr.out")
    files = _entries(root)
    assert len(files) == 2
    for i, f in enumerate(files):
        blob = bytearray(f.read_bytes())
        if i == 0:
            blob[len(blob) // 2] ^= 0xFF  # a flipped bit
            f.write_bytes(bytes(blob))
        else:
            f.write_bytes(bytes(blob[: len(blob) // 3]))  # a truncated write
    disk = DiskCache(root)
    arr = Evaluator(_graph(registry, counter), disk=disk).pull("arr.out")
    assert np.array_equal(arr, np.full(1000, 3.0))
    assert len(disk.dropped) >= 1
    assert counter() == {"s": 2, "arr": 2}
    # the recomputed entries were written back whole and verify again
    disk2 = DiskCache(root)
    Evaluator(_graph(registry, counter), disk=disk2).pull("arr.out")
    assert disk2.dropped == [] and counter() == {"s": 2, "arr": 2}


def test_garbage_in_the_cache_folder_is_never_returned(tmp_path):
    disk = DiskCache(tmp_path)
    key = "ab" * 32
    (tmp_path / "ab").mkdir()
    (tmp_path / "ab" / f"{key}.hgc").write_bytes(b"HGC1" + b"\0" * 40 + b"not an npz")
    assert disk.get(key) is None
    assert not (tmp_path / "ab" / f"{key}.hgc").exists()


def test_codec_round_trips_wire_types_without_pickle():
    from hairgraph import data
    from hairgraph.types import HeadMesh

    v = {"mesh": HeadMesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), "t"), "n": (1, 2.5, None, "x")}
    back = data.decode(data.encode(v))
    assert isinstance(back["mesh"], HeadMesh) and back["n"] == (1, 2.5, None, "x")
    assert np.array_equal(back["mesh"].faces, [[0, 1, 2]])


def test_half_written_entries_left_by_a_killed_run_are_swept(tmp_path):
    import os
    import time

    disk = DiskCache(tmp_path)
    disk.put("cd" * 32, {"v": np.zeros(3)})
    old = tmp_path / "cd" / ".abc.hgc.x1.tmp"
    young = tmp_path / "cd" / ".abc.hgc.x2.tmp"
    old.write_bytes(b"half")
    young.write_bytes(b"in progress")
    past = time.time() - 7200
    os.utime(old, (past, past))
    assert disk.sweep_temporaries() == 1
    assert not old.exists() and young.exists()  # a young one may be another run's write
    assert disk.get("cd" * 32) is not None
