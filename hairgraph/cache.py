"""The two caches of node outputs, both addressed by the engine's cache keys.

``MemoryCache`` is an LRU under a byte budget. ``DiskCache`` is content-addressed
(``DIR/ab/abcdef....hgc``), shared by processes and runs: each entry is written to a
temporary file in the same folder, flushed and renamed into place, so a reader sees
either the whole entry or none; each entry carries a SHA-256 of its payload and its
length, verified on every read, so a corrupt or truncated entry is dropped and its node
recomputed, never returned. Payloads use ``hairgraph.data``'s pickle-free codec.

The disk cache is bounded (default 4 GiB; ``HAIRGRAPH_CACHE_SIZE`` or a ``limit_bytes``
argument, parsed by ``parse_size``) with least-recently-used eviction that concurrent
processes share through the folder itself: an entry file's mtime is its last use (a
verified read touches it), and after a write that takes the folder's total over the limit
the writer deletes the oldest entries, never the one it just wrote, until it is under.
Eviction frees down to 90% of the limit, so a full cache needs no scan on every write.
A process keeps a running total per folder and rescans the folder (``scan``: one
``scandir`` per shard) when that total passes the limit or a second has gone by (at most
5% of the time scanning), so other processes' writes are counted; a file that vanishes
meanwhile (another process evicted it) is skipped. Between two scans concurrent writers
can overshoot the limit by what the others wrote meanwhile; ``prune`` (which ``hairgraph
run`` calls once at its end) scans and brings the folder under it. Eviction only unlinks
whole entries, so nothing half-written is ever read.
"""

from __future__ import annotations

import hashlib
import os
import re
import struct
import tempfile
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

from . import data
from .errors import InputError

MAGIC = b"HGC1"
_HEADER = struct.Struct("<4s32sQ")  # magic, sha256(payload), len(payload)


class MemoryCache:
    """LRU of ``key -> outputs`` bounded by an approximate byte budget."""

    def __init__(self, budget_bytes: int = 1 << 30):
        self.budget = int(budget_bytes)
        self._items: OrderedDict[str, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: str):
        with self._lock:
            item = self._items.get(key)
            if item is None:
                return None
            self._items.move_to_end(key)
            return item[0]

    def put(self, key: str, value: Any, size: int | None = None) -> None:
        size = data.nbytes(value) if size is None else size
        with self._lock:
            if key in self._items:
                self._bytes -= self._items.pop(key)[1]
            if size > self.budget:
                return  # bigger than the whole budget: keep it out rather than flush everything
            self._items[key] = (value, size)
            self._bytes += size
            while self._bytes > self.budget and self._items:
                _, (_, s) = self._items.popitem(last=False)
                self._bytes -= s

    def __contains__(self, key: str) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    @property
    def bytes(self) -> int:
        return self._bytes

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self._bytes = 0


def default_cache_dir() -> Path:
    env = os.environ.get("HAIRGRAPH_CACHE_DIR")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("hairgraph")) / "v1"


DEFAULT_LIMIT = 4 << 30  # 4 GiB

_UNITS = {
    "": 1,
    "b": 1,
    "k": 10**3,
    "kb": 10**3,
    "m": 10**6,
    "mb": 10**6,
    "g": 10**9,
    "gb": 10**9,
    "t": 10**12,
    "tb": 10**12,
    "kib": 1 << 10,
    "mib": 1 << 20,
    "gib": 1 << 30,
    "tib": 1 << 40,
}
_SIZE = re.compile(r"\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*([a-zA-Z]*)\s*")


def parse_size(text: str) -> int:
    """Bytes from ``"500MB"``, ``"2GB"``, ``"1.5GiB"`` or ``"123456"`` (KB, MB, GB, TB
    are powers of 1000; KiB, MiB, GiB, TiB of 1024). ValueError for anything else."""
    m = _SIZE.fullmatch(str(text))
    unit = m and _UNITS.get(m.group(2).lower())
    if not m or unit is None:
        raise ValueError(f"{text!r} is not a size (e.g. 500MB, 2GB, 4GiB or a number of bytes)")
    n = int(float(m.group(1)) * unit)
    if n <= 0:
        raise ValueError(f"{text!r}: the cache size must be more than 0 bytes")
    return n


def default_cache_limit() -> int:
    """``HAIRGRAPH_CACHE_SIZE`` if set (InputError if it is not a size), else 4 GiB."""
    env = os.environ.get("HAIRGRAPH_CACHE_SIZE")
    if not env:
        return DEFAULT_LIMIT
    try:
        return parse_size(env)
    except ValueError as e:
        raise InputError(f"HAIRGRAPH_CACHE_SIZE: {e}") from None


class _Usage:
    """A process's running estimate of one folder's total bytes (shared by its DiskCaches)."""

    RESCAN_S = 1.0  # at least this often while writing, and at most 5% of the time scanning

    def __init__(self):
        self.lock = threading.Lock()
        self.total: int | None = None  # None: not scanned yet
        self.scanned_at = 0.0
        self.scan_s = 0.0  # how long the last scan took

    def stale(self, now: float) -> bool:
        return self.total is None or now - self.scanned_at >= max(self.RESCAN_S, 20 * self.scan_s)


_usage: dict[str, _Usage] = {}
_usage_lock = threading.Lock()


def _usage_of(root: Path) -> _Usage:
    key = os.path.abspath(root)
    with _usage_lock:
        return _usage.setdefault(key, _Usage())


class DiskCache:
    """Content-addressed, crash-safe, verified on read, bounded with shared LRU eviction."""

    def __init__(self, root: str | Path | None = None, limit_bytes: int | None = None):
        self.root = Path(root) if root is not None else default_cache_dir()
        self.limit = int(limit_bytes) if limit_bytes is not None else default_cache_limit()
        self.dropped: list[str] = []  # keys of corrupt entries found and removed
        self.evicted = 0  # entries this instance deleted to stay under the limit
        self.written = 0  # entries this instance wrote
        self.written_bytes = 0  # and their bytes on disk
        self.write_errors = 0  # writes that failed (a full disk, no permission...)
        self._tally = threading.Lock()  # nodes computing at once write from their threads
        self._writer = None  # put_later's thread, made on first use
        self._pending: list = []  # its writes not yet waited for by flush
        self._pending_lock = threading.Lock()

    def _path(self, key: str) -> Path:
        if not key.isalnum():
            raise ValueError("cache keys are hex digests")
        return self.root / key[:2] / f"{key}.hgc"

    def get(self, key: str):
        """The stored value, or None if absent, unreadable or corrupt (then removed)."""
        p = self._path(key)
        try:
            blob = p.read_bytes()
        except FileNotFoundError:
            return None
        except OSError:
            return None
        value = self._verify(blob)
        if value is None:
            self.dropped.append(key)
            try:
                p.unlink()
            except OSError:
                pass
        else:
            try:
                os.utime(p)  # used now: the last to be evicted
            except OSError:
                pass  # evicted meanwhile by another process, or a read-only cache
        return value

    @staticmethod
    def _verify(blob: bytes):
        if len(blob) < _HEADER.size:
            return None
        magic, digest, length = _HEADER.unpack_from(blob)
        payload = blob[_HEADER.size :]
        if magic != MAGIC or length != len(payload) or hashlib.sha256(payload).digest() != digest:
            return None
        try:
            return data.decode(payload)
        except data.CodecError:
            return None

    def put(self, key: str, value: Any) -> bool:
        """Store ``value``; False (and nothing written) if it cannot be encoded, or
        cannot be written (a full disk, no permission: counted in ``write_errors``, not
        raised, as the cache only saves work)."""
        try:
            payload = data.encode(value)
        except data.CodecError:
            return False
        size = _HEADER.size + len(payload)
        if size > self.limit:
            return False  # bigger than the whole cache: keep it out rather than flush everything
        p = self._path(key)
        header = _HEADER.pack(MAGIC, hashlib.sha256(payload).digest(), len(payload))
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(p, header + payload)
        except OSError:
            with self._tally:
                self.write_errors += 1
            return False
        with self._tally:
            self.written += 1
            self.written_bytes += size
        self._after_write(p, size)
        return True

    MAX_PENDING = 64  # writes put_later queues before its caller waits for the oldest

    def put_later(self, key: str, value: Any) -> None:
        """``put`` on this cache's writer thread, so that the caller goes on at once (an
        editor's frame in view does not wait for the projection it made to be stored);
        ``flush`` waits for every write queued. A write that fails is counted in
        ``write_errors``, never raised: the cache only saves work. The thread is not a
        daemon: what is queued is written before the process exits, whole or not at all."""
        from concurrent.futures import ThreadPoolExecutor

        with self._pending_lock:
            if self._writer is None:
                self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hairgraph-cache-writer")
            self._pending = [f for f in self._pending if not f.done()]
            self._pending.append(self._writer.submit(self._put_quietly, key, value))
            oldest = self._pending[0] if len(self._pending) > self.MAX_PENDING else None
        if oldest is not None:  # a slow disk: the caller waits rather than memory filling up
            oldest.result()

    def _put_quietly(self, key: str, value: Any) -> None:
        try:
            self.put(key, value)
        except Exception:  # noqa: BLE001 - an unwritable cache is no reason to fail a run
            with self._tally:
                self.write_errors += 1

    def flush(self) -> None:
        """Wait until every write ``put_later`` queued is on disk (or has failed)."""
        with self._pending_lock:
            pending, self._pending = self._pending, []
        for f in pending:
            f.result()

    LOW_WATER = 0.9  # eviction after a write frees down to this share of the limit

    def _after_write(self, just_written: Path, size: int) -> None:
        u = _usage_of(self.root)
        with u.lock:
            now = time.monotonic()
            if not u.stale(now):
                u.total += size  # (or less, if it replaced an entry: rescanned soon)
                if u.total <= self.limit:
                    return
            entries = self.scan()
            done = time.monotonic()
            u.total, u.scanned_at, u.scan_s = sum(e[1] for e in entries), done, done - now
            if u.total > self.limit:
                # down to the low-water mark, so that the next writes need no scan
                u.total = self._evict(entries, u.total, int(self.limit * self.LOW_WATER), keep=just_written)

    def scan(self) -> list[tuple[int, int, str]]:
        """Every entry as ``(mtime_ns, size, path)``; files vanishing meanwhile are skipped."""
        out: list[tuple[int, int, str]] = []
        try:
            shards = [d.path for d in os.scandir(self.root) if len(d.name) == 2 and d.is_dir()]
        except OSError:
            return out
        for shard in shards:
            try:
                it = os.scandir(shard)
            except OSError:
                continue
            with it:
                for f in it:
                    if f.name.endswith(".hgc") and not f.name.startswith("."):
                        try:
                            st = f.stat()
                        except OSError:
                            continue
                        out.append((st.st_mtime_ns, st.st_size, f.path))
        return out

    def _evict(self, entries, total: int, limit: int, keep: Path | None = None) -> int:
        keep_s = str(keep) if keep is not None else None
        for _, size, path in sorted(entries):
            if total <= limit:
                break
            if path == keep_s:
                continue
            try:
                os.unlink(path)
                self.evicted += 1
            except FileNotFoundError:
                pass  # another process evicted it first: gone either way
            except OSError:
                continue
            total -= size
        return total

    def info(self) -> dict:
        """``{"folder", "entries", "bytes", "limit"}`` as the folder stands now."""
        entries = self.scan()
        return {
            "folder": str(self.root),
            "entries": len(entries),
            "bytes": sum(e[1] for e in entries),
            "limit": self.limit,
        }

    def prune(self, limit_bytes: int | None = None) -> tuple[int, int]:
        """Evict least recently used entries until the folder is under ``limit_bytes``
        (default: this cache's limit). Returns (entries removed, bytes removed)."""
        limit = self.limit if limit_bytes is None else int(limit_bytes)
        entries = self.scan()
        total = sum(e[1] for e in entries)
        before = self.evicted
        left = self._evict(entries, total, limit) if total > limit else total
        u = _usage_of(self.root)
        with u.lock:
            u.total, u.scanned_at = left, time.monotonic()
        return self.evicted - before, total - left

    def clear(self) -> tuple[int, int]:
        """Remove every entry (and old temporaries). Returns (entries removed, bytes removed)."""
        self.sweep_temporaries()
        return self.prune(0)

    def __contains__(self, key: str) -> bool:
        return self._path(key).exists()

    def sweep_temporaries(self, older_than_s: float = 3600.0) -> int:
        """Remove half-written entries a killed process left behind (``.*.tmp`` files
        older than ``older_than_s``: a younger one may be another run's write in
        progress). Returns how many were removed."""
        if not self.root.is_dir():
            return 0
        cutoff = time.time() - older_than_s
        removed = 0
        for tmp in self.root.glob("??/.*.tmp"):
            try:
                if tmp.stat().st_mtime < cutoff:
                    tmp.unlink()
                    removed += 1
            except OSError:
                pass
        return removed


def atomic_write_bytes(path: Path, blob: bytes) -> None:
    """Write ``blob`` to ``path`` so that readers (and a crash) see the old file or the
    whole new one, never a part: temporary file beside it, fsync, rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes 0600 files; keep an existing file's mode, else the usual 0644
        try:
            mode = path.stat().st_mode & 0o777
        except FileNotFoundError:
            mode = 0o644
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
