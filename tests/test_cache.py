"""The disk cache: reused across processes, verified on read, never returns a corrupt entry."""

from __future__ import annotations

import hashlib
import io
import json
import os
import subprocess
import sys
import textwrap
import time
import zipfile

import numpy as np
import pytest

from hairgraph.cache import DiskCache, parse_size
from hairgraph.errors import InputError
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


# --- the bound: a size limit with least-recently-used eviction ---------------------------


def _key(i: int) -> str:
    return hashlib.sha256(str(i).encode()).hexdigest()


def _value(i: int, n: int = 1000):
    return {"v": np.full(n, float(i))}  # ~8 kB encoded


def _total(root) -> int:
    return sum(f.stat().st_size for f in root.rglob("*.hgc"))


def test_parse_size_and_the_limit_from_the_environment(monkeypatch):
    assert parse_size("500MB") == 500 * 10**6 and parse_size("2GB") == 2 * 10**9
    assert parse_size("4GiB") == 4 << 30 and parse_size("1.5kib") == 1536 and parse_size("123") == 123
    for bad in ("", "lots", "-1GB", "0", "2 parsecs", "1e9"):
        with pytest.raises(ValueError):
            parse_size(bad)
    monkeypatch.delenv("HAIRGRAPH_CACHE_SIZE", raising=False)
    assert DiskCache("x").limit == 4 << 30
    monkeypatch.setenv("HAIRGRAPH_CACHE_SIZE", "10MB")
    assert DiskCache("x").limit == 10**7 and DiskCache("x", limit_bytes=5).limit == 5
    monkeypatch.setenv("HAIRGRAPH_CACHE_SIZE", "big")
    with pytest.raises(InputError, match="HAIRGRAPH_CACHE_SIZE"):
        DiskCache("x")


def test_the_cache_never_exceeds_its_limit_after_writes(tmp_path):
    limit = 50_000
    disk = DiskCache(tmp_path / "c", limit_bytes=limit)
    for i in range(40):
        assert disk.put(_key(i), _value(i))
        assert _total(tmp_path / "c") <= limit
        assert disk.get(_key(i)) is not None  # never the entry just written
    assert disk.evicted > 0 and disk.info()["entries"] == len(_entries(tmp_path / "c"))
    # an entry bigger than the whole cache is kept out rather than flushing everything
    assert not disk.put(_key(99), _value(99, n=10_000)) and _key(99) not in disk


def test_eviction_takes_the_least_recently_used_first_and_a_read_keeps_an_entry(tmp_path):
    root = tmp_path / "c"
    disk = DiskCache(root, limit_bytes=10**9)
    for i in range(6):
        disk.put(_key(i), _value(i))
    size = max(f.stat().st_size for f in _entries(root))
    t = time.time() - 1000
    for i in range(6):  # written long ago, 0 the oldest
        p = root / _key(i)[:2] / f"{_key(i)}.hgc"
        os.utime(p, (t + i, t + i))
    assert disk.get(_key(0)) is not None  # read now: the most recently used of the six
    disk2 = DiskCache(root, limit_bytes=6 * size + size // 2)  # room for six
    disk2.put(_key(10), _value(10))
    disk2.put(_key(11), _value(11))
    by_use = [1, 2, 3, 4, 5, 0, 10, 11]  # least recently used first: 0 was read
    left = [i for i in by_use if _key(i) in disk2]
    assert left == by_use[-len(left) :] and 0 in left and 10 in left and 11 in left
    assert 1 not in left and 2 not in left


def test_prune_and_clear(tmp_path):
    root = tmp_path / "c"
    disk = DiskCache(root, limit_bytes=10**9)
    for i in range(10):
        disk.put(_key(i), _value(i))
    total = _total(root)
    removed, freed = disk.prune(total // 2)
    assert removed >= 5 and _total(root) <= total // 2 and freed == total - _total(root)
    assert disk.clear()[0] == 10 - removed and disk.info()["entries"] == 0 and _total(root) == 0
    assert DiskCache(tmp_path / "none").info() == {
        "folder": str(tmp_path / "none"),
        "entries": 0,
        "bytes": 0,
        "limit": DiskCache(tmp_path / "none").limit,
    }


WRITER = textwrap.dedent(
    """
    import hashlib, sys
    import numpy as np
    from hairgraph.cache import DiskCache
    disk = DiskCache(sys.argv[1], limit_bytes=int(sys.argv[2]))
    for i in range(int(sys.argv[3])):
        key = hashlib.sha256(f"{sys.argv[4]}-{i}".encode()).hexdigest()
        assert disk.put(key, {"v": np.full(1000, float(i))})
        other = hashlib.sha256(f"{sys.argv[5]}-{i // 2}".encode()).hexdigest()
        got = disk.get(other)  # the other run's entries: present whole, or absent
        assert got is None or np.array_equal(got["v"], np.full(1000, float(i // 2)))
    disk.prune()
    print(disk.evicted)
    """
)


def test_two_concurrent_processes_share_one_small_cache(tmp_path):
    root, limit = tmp_path / "c", 200_000  # ~24 entries of ~8 kB
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", WRITER, str(root), str(limit), "300", me, other],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=cli_env(),
            cwd=ROOT,
        )
        for me, other in (("a", "b"), ("b", "a"))
    ]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        assert int(out) > 0  # each evicted
    assert 0 < _total(root) <= limit
    check = DiskCache(root, limit_bytes=limit)
    files = _entries(root)
    for f in files:
        assert check.get(f.stem) is not None  # every remaining entry reads back verified
    assert check.dropped == [] and not list(root.glob("??/.*.tmp"))


def test_cache_commands_and_a_bad_size(run_cli, tmp_path):
    root = tmp_path / "c"
    disk = DiskCache(root, limit_bytes=10**9)
    for i in range(10):
        disk.put(_key(i), _value(i))
    total = _total(root)
    res = run_cli("cache", "info", "--cache", root, "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {"folder": str(root), "entries": 10, "bytes": total, "limit": 4 << 30}
    res = run_cli("cache", "info", "--cache", root, HAIRGRAPH_CACHE_SIZE="1MB")
    assert res.returncode == 0 and "10 entries" in res.stdout and "1.0 MB limit" in res.stdout
    res = run_cli("cache", "prune", "--cache", root, "--cache-size", str(total // 2))
    assert res.returncode == 0, res.stderr
    assert "removed" in res.stdout and _total(root) <= total // 2
    res = run_cli("cache", "clear", "--cache", root)
    assert res.returncode == 0 and not _entries(root)
    for args, env in (
        (("cache", "prune", "--cache", root, "--cache-size", "lots"), {}),
        (("cache", "info", "--cache", root), {"HAIRGRAPH_CACHE_SIZE": "-3GB"}),
        (("run", tmp_path / "g.hgraph", "--cache-size", "12 parsecs"), {}),
        (("cache", "shrink"), {}),
    ):
        res = run_cli(*args, **env)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, (args, res.stderr)
        assert "Traceback" not in res.stderr


def test_run_keeps_the_cache_under_cache_size(run_cli, registry, tmp_path):
    from hairgraph.fileformat import save

    g = Graph(registry)
    g.add("test.source", "s", value=3.0, tag="s")
    g.add("test.array", "arr", n=5000, tag="arr")
    g.add("test.array", "arr2", n=4000, tag="arr2")
    g.connect("s.out", "arr.x")
    g.connect("s.out", "arr2.x")
    save(g, tmp_path / "g.hgraph")
    root = tmp_path / "c"
    res = run_cli("run", tmp_path / "g.hgraph", "--out", tmp_path / "o", "--cache", root, "--cache-size", "45kB")
    assert res.returncode == 0, res.stderr
    assert 0 < _total(root) <= 45_000


def _cel_images():
    images = np.zeros((8, 180, 320, 3), np.uint8)  # flat cel colours, as render.toon draws
    images[:, 40:120, 60:260] = (200, 120, 80)
    images[:, 90:100] = (20, 20, 20)
    return images


def test_rendered_images_are_stored_compressed_and_come_back_exact():
    from hairgraph.data import decode, encode
    from hairgraph.types import Frames

    images = _cel_images()
    frames = Frames(images, np.arange(16, dtype=np.int32) // 2, 24.0)
    floats = np.random.default_rng(0).normal(size=(200, 1000))
    blob = encode({"frames": frames, "floats": floats, "drawing": images[3]})
    # the images compressed; the floats and the small drawing stored as they are
    assert len(blob) < floats.nbytes + images[3].nbytes + images.nbytes // 20
    back = decode(blob)
    assert np.array_equal(back["frames"].images, images) and np.array_equal(back["floats"], floats)
    assert back["frames"].images.flags.writeable and back["frames"].images.dtype == np.uint8
    assert np.array_equal(back["drawing"], images[3])  # one drawing under the threshold: stored as is


def test_entries_written_with_deflated_images_still_read():
    """Caches written before the images were Zstandard-compressed: the zip's own deflate."""
    from hairgraph.data import decode

    images = _cel_images()
    header = json.dumps({"$d": {"img": {"$a": "a0"}}}).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, arr, kind in (
            ("__header__", np.frombuffer(header, np.uint8), zipfile.ZIP_STORED),
            ("a0", images, zipfile.ZIP_DEFLATED),
        ):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = kind
            with zf.open(info, "w") as f:
                np.lib.format.write_array(f, arr, allow_pickle=False)
    assert np.array_equal(decode(buf.getvalue())["img"], images)


def test_a_compressed_image_that_does_not_fit_its_shape_is_not_read():
    import imagecodecs

    from hairgraph.data import CodecError, decode

    images = _cel_images()

    def blob(frame: bytes, shape) -> bytes:
        header = json.dumps({"$z": "a0", "s": shape}).encode()
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for name, arr in (("__header__", np.frombuffer(header, np.uint8)), ("a0", np.frombuffer(frame, np.uint8))):
                with zf.open(f"{name}.npy", "w") as f:
                    np.lib.format.write_array(f, arr, allow_pickle=False)
        return buf.getvalue()

    frame = imagecodecs.zstd_encode(images.tobytes())
    assert np.array_equal(decode(blob(frame, list(images.shape))), images)
    for bad_frame, shape in (
        (frame, [8, 180, 320, 2]),  # more bytes than the shape holds
        (frame, [8, 180, 320, 4]),  # fewer
        (frame[:-7], list(images.shape)),  # cut short
        (frame, [-1, 3]),
    ):
        with pytest.raises(CodecError):
            decode(blob(bad_frame, shape))


def test_writes_behind_are_on_disk_after_flush_and_a_failing_one_is_counted(tmp_path):
    disk = DiskCache(tmp_path / "c")
    values = {f"{k:064x}": np.full(1000, k, dtype=np.float64) for k in range(20)}
    for key, value in values.items():
        disk.put_later(key, value)
    disk.flush()
    other = DiskCache(tmp_path / "c")  # another process's view: the files themselves
    for key, value in values.items():
        assert np.array_equal(other.get(key), value)
    assert disk.written == 20 and disk.write_errors == 0

    (tmp_path / "a_file").write_text("x")
    broken = DiskCache(tmp_path / "a_file" / "c")  # its folder cannot be made
    broken.put_later("ab" * 32, np.zeros(3))
    broken.flush()  # does not raise: the cache only saves work
    assert broken.write_errors == 1 and broken.written == 0
    assert broken.put("cd" * 32, np.zeros(3)) is False  # nor does a write made at once
    assert broken.write_errors == 2


def test_a_cache_that_cannot_be_written_does_not_fail_an_evaluation(tmp_path, registry):
    g = Graph(registry)
    g.add("test.source", "s", value=3.0)
    (tmp_path / "a_file").write_text("x")
    disk = DiskCache(tmp_path / "a_file" / "c")
    res = Evaluator(g, disk=disk).evaluate()
    assert res.ok and res.values[("s", "out")] == 3.0 and disk.write_errors == 1


def test_a_run_writing_behind_stores_what_it_computed(tmp_path, registry):
    g = Graph(registry)
    g.add("test.source", "s", value=3.0)
    g.add("test.add", "a", k=1.0)
    g.connect("s.out", "a.a")
    disk = DiskCache(tmp_path / "c")
    ev = Evaluator(g, disk=disk, write_behind=True)
    assert ev.evaluate().ok
    disk.flush()
    again = Evaluator(g, disk=DiskCache(tmp_path / "c")).evaluate()
    assert again.ok and all(st.cached == "disk" for st in again.stats.values())
