"""The ``export.frames`` node: the shot as a numbered PNG sequence under the output folder."""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types.render import Frames

from ._atomic import numbered, write_bytes


def png_bytes(image: np.ndarray) -> bytes:
    """(H, W, 3) uint8 -> PNG file bytes (libpng through imagecodecs).

    Every row unfiltered and deflate level 2: a cel-shaded frame is long runs of a few
    colours, which deflate finds as well without PNG's row filters. Measured on the
    wind_demo frames: 3.6 times as fast as Pillow's adaptive filtering at level 3, and
    3 % smaller (``tests/nodes/export/test_frames.py`` checks the size and the pixels).
    """
    import imagecodecs

    return bytes(imagecodecs.png_encode(np.ascontiguousarray(image), level=2, filter=imagecodecs.PNG.FILTER.NONE))


# The encoder's settings, part of every kept encoding's key: a change of them encodes again.
PNG_SETTINGS = "png|imagecodecs|level=2|filter=none|"


@node("export.frames", version=1, category="Export", side_effect=True, frame_aware=True)
class ExportFrames:
    """Write every frame of the shot as a PNG file (held drawings are encoded once).

    File names come from ``pattern`` with the frame number, counting from
    ``first_number``; each file is written to a temporary name and renamed into place.
    A file that already holds the frame's bytes is left as it is, so a re-run after an
    edit rewrites only the frames that changed. An evaluation of some frames only
    (``run --frames``) writes just those files.
    """

    frames = In(Frames, doc="the rendered shot")
    pattern = Param("frames/frame_%04d.png", kind="outpath", doc="file name per frame, relative to --out")
    first_number = Param(1, min=0, max=10_000_000, doc="the number in the first file's name")
    files = Out(list, doc="the files written, relative to --out")

    def compute(self, frames: Frames, *, pattern: str, first_number: int, ctx) -> dict:
        wanted = ctx.shot_frames(frames.n_frames).tolist()
        shown = [int(frames.frame_image[t]) for t in wanted]
        missing = frames.not_rendered(wanted)
        if missing:
            raise NodeInputError(f"frames: frame {missing[0]} was not rendered")
        names = [numbered(pattern, first_number + t) for t in wanted]
        targets = [ctx.output_path(name) for name in names]  # a bad pattern fails before any file
        # A drawing's PNG is kept in the cache under the drawing's key (the renderer's
        # digest of what it is made of), so a drawing an edit left as it was is found,
        # not encoded again (after a change of c: the key frames' drawings).
        drawings = list(dict.fromkeys(shown))
        keys = {i: _png_key(frames, i) for i in drawings}
        kept = {i: ctx.lookup_piece(keys[i]) for i in drawings if keys[i] is not None}
        # zlib lets go of the GIL: the drawings are encoded on every core, each once (its
        # held frames reuse the bytes), and each file is written and synced on the pool
        # as soon as its drawing is encoded (a sync waits on the disk, not the CPU). The
        # encodes are queued first, so a write never waits on an encode queued behind it.
        pool = ThreadPoolExecutor(max_workers=max(2, min(4, os.cpu_count() or 1)))
        try:
            encoded = {
                i: _done(kept[i].tobytes()) if kept.get(i) is not None else pool.submit(png_bytes, frames.images[i])
                for i in drawings
            }
            writes = [
                pool.submit(lambda p, i: write_bytes(p, encoded[i].result()), p, i) for p, i in zip(targets, shown)
            ]
            for j, w in enumerate(writes):
                w.result()
                ctx.progress((j + 1) / len(writes), names[j])
            for i in drawings:
                if keys[i] is not None and kept.get(i) is None:
                    ctx.store_piece(keys[i], np.frombuffer(encoded[i].result(), np.uint8))
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        ctx.progress(1.0)
        return {"files": names}


def _png_key(frames: Frames, i: int) -> str | None:
    """The cache key of drawing ``i``'s PNG, from its content key; None without one."""
    keys = frames.image_keys
    if keys is None or i >= len(keys) or not keys[i]:
        return None
    return PNG_SETTINGS + str(keys[i])


def _done(value) -> Future:
    """A future that already holds ``value``."""
    f: Future = Future()
    f.set_result(value)
    return f
