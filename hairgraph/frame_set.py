"""Frame requests: which shot frames an evaluation asks for, as ``run --frames`` spells them.

This module owns the one spelling of a frame request ("10-19", "0,12,24", "0-119:2",
parts joined by commas; shot frames counted from 0, as key frames are) and its
canonical form, a sorted tuple of distinct frame numbers, which is what
``Evaluator.evaluate(frames=...)`` takes, what frame-aware nodes read from
``EvalContext.frames`` and what goes into their cache keys. ``None`` means the whole
shot. Checking a request against a shot's length is the node's, through
``frames_in_shot``: only a node knows how long its shot is.
"""

from __future__ import annotations

import re

import numpy as np

from .errors import InputError, NodeInputError

MAX_FRAMES = 10_000_000
_PART = re.compile(r"^(\d+)(?:-(\d+)(?::(\d+))?)?$")


def parse_frames(spec: str) -> tuple[int, ...]:
    """ "10-19,25,30-40:2" -> (10, ..., 19, 25, 30, 32, ..., 40); ranges include both
    ends, ":N" takes every Nth. Raises InputError naming the bad part."""
    frames: set[int] = set()
    text = str(spec).strip()
    if not text:
        raise InputError("--frames: empty (expected e.g. 10-19 or 0,12,24)")
    for part in text.split(","):
        part = part.strip()
        m = _PART.match(part)
        if not m:
            raise InputError(f"--frames: {part!r} is not a frame, a range A-B or A-B:STEP (frames count from 0)")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        step = int(m.group(3)) if m.group(3) is not None else 1
        if b < a:
            raise InputError(f"--frames: the range {part!r} runs backwards")
        if step < 1:
            raise InputError(f"--frames: the step in {part!r} must be at least 1")
        if b >= MAX_FRAMES:
            raise InputError(f"--frames: {part!r} is beyond {MAX_FRAMES - 1}")
        frames.update(range(a, b + 1, step))
    return tuple(sorted(frames))


def normalize_frames(frames) -> tuple[int, ...] | None:
    """None (the whole shot) or any iterable of whole frame numbers >= 0 -> a sorted
    tuple of distinct ints; a string is parsed as ``parse_frames`` does."""
    if frames is None:
        return None
    if isinstance(frames, str):
        return parse_frames(frames)
    out = set()
    for f in frames:
        if isinstance(f, bool) or not float(f).is_integer() or int(f) < 0:
            raise InputError(f"frames: {f!r} is not a frame number (whole, from 0)")
        out.add(int(f))
    if not out:
        raise InputError("frames: the request names no frame")
    return tuple(sorted(out))


def format_frames(frames: tuple[int, ...] | None) -> str:
    """The shortest spelling: (10, 11, 12, 20) -> "10-12,20"; None -> "all"."""
    if frames is None:
        return "all"
    parts, start, prev = [], None, None
    for f in frames:
        if start is None:
            start = prev = f
        elif f == prev + 1:
            prev = f
        else:
            parts.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = f
    if start is not None:
        parts.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ",".join(parts)


def frames_in_shot(
    frames: tuple[int, ...] | None, n_frames: int, requested: tuple[int, ...] | None = None
) -> np.ndarray:
    """(N,) int64, the requested frames of a shot of ``n_frames`` (all of them for None).
    A request reaching past the shot is refused with one line (NodeInputError) naming the
    frames past its end: those of ``requested`` (the evaluation's own request, of which
    ``frames`` may be a widening: a hold's earlier frames) where it has any."""
    if frames is None:
        return np.arange(n_frames, dtype=np.int64)
    if frames and frames[-1] >= n_frames:
        outside = [f for f in requested or () if f >= n_frames] or [f for f in frames if f >= n_frames]
        raise NodeInputError(
            f"frames {format_frames(tuple(outside))}: the shot has {n_frames} frames (0-{n_frames - 1})"
        )
    return np.asarray(frames, dtype=np.int64)
