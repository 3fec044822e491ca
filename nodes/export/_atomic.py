"""Atomic file writes for the exporters: write beside the target, then rename over it.

A writer gets a temporary path in the target's own folder (same file system, so
``os.replace`` is atomic) that keeps the target's suffix (writers that pick a format
by extension, like imageio, ffmpeg and USD, still see ``.png``, ``.mp4``, ``.usd``);
on any failure the temporary file is removed, so no half-written file is left.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_counter = itertools.count()


@contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success rename it onto ``target``."""
    target = Path(target)
    tmp = target.with_name(f".{target.stem}.tmp{os.getpid()}-{next(_counter)}{target.suffix}")
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise


def holds(target: Path, data: bytes) -> bool:
    """Whether the file ``target`` exists and holds exactly ``data``."""
    try:
        if os.stat(target).st_size != len(data):
            return False
        with open(target, "rb") as f:
            return f.read(len(data) + 1) == data
    except OSError:  # missing, a folder, unreadable: it is written (and fails there if it must)
        return False


def write_bytes(target: Path, data: bytes) -> bool:
    """Write ``data`` to ``target`` atomically, unless ``target`` already holds exactly
    ``data``: then it is left as it is, its modification time too, so a re-run after an
    edit touches only the frames that changed (and a sync or a compositor watching the
    folder sees only those). Returns whether the file was written."""
    if holds(target, data):
        return False
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return True


def numbered(pattern: str, number: int, param: str = "pattern") -> str:
    """``pattern % number`` (e.g. ``frames/frame_%04d.png``), refusing a pattern that
    does not hold exactly one integer field."""
    from hairgraph import NodeInputError

    try:
        name = pattern % number
    except (TypeError, ValueError) as e:
        raise NodeInputError(f"{param} {pattern!r}: expected one integer field like %04d ({e})") from None
    if name == pattern % (number + 1):
        raise NodeInputError(f"{param} {pattern!r}: the frame number does not appear in the file name")
    return name
