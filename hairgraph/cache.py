"""The two caches of node outputs, both addressed by the engine's cache keys.

``MemoryCache`` is an LRU under a byte budget. ``DiskCache`` is content-addressed
(``DIR/ab/abcdef....hgc``), shared by processes and runs: each entry is written to a
temporary file in the same folder, flushed and renamed into place, so a reader sees
either the whole entry or none; each entry carries a SHA-256 of its payload and its
length, verified on every read, so a corrupt or truncated entry is dropped and its node
recomputed, never returned. Payloads use ``hairgraph.data``'s pickle-free codec.
"""

from __future__ import annotations

import hashlib
import os
import struct
import tempfile
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

from . import data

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


class DiskCache:
    """Content-addressed, crash-safe, verified on read."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root is not None else default_cache_dir()
        self.dropped: list[str] = []  # keys of corrupt entries found and removed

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
        """Store ``value``; False (and nothing written) if it cannot be encoded."""
        try:
            payload = data.encode(value)
        except data.CodecError:
            return False
        p = self._path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        header = _HEADER.pack(MAGIC, hashlib.sha256(payload).digest(), len(payload))
        atomic_write_bytes(p, header + payload)
        return True

    def __contains__(self, key: str) -> bool:
        return self._path(key).exists()

    def sweep_temporaries(self, older_than_s: float = 3600.0) -> int:
        """Remove half-written entries a killed process left behind (``.*.tmp`` files
        older than ``older_than_s``: a younger one may be another run's write in
        progress). Returns how many were removed."""
        import time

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
