"""The ``export.frames`` node: the shot as a numbered PNG sequence under the output folder."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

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


@node("export.frames", version=1, category="Export", side_effect=True, frame_aware=True)
class ExportFrames:
    """Write every frame of the shot as a PNG file (held drawings are encoded once).

    File names come from ``pattern`` with the frame number, counting from
    ``first_number``; each file is written to a temporary name and renamed into place.
    An evaluation of some frames only (``run --frames``) writes just those files.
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
        # zlib lets go of the GIL: the drawings are encoded on every core, each once (its
        # held frames reuse the bytes), and each file is written and synced on the pool
        # as soon as its drawing is encoded (a sync waits on the disk, not the CPU). The
        # encodes are queued first, so a write never waits on an encode queued behind it.
        pool = ThreadPoolExecutor(max_workers=max(2, min(4, os.cpu_count() or 1)))
        try:
            encoded = {i: pool.submit(png_bytes, frames.images[i]) for i in dict.fromkeys(shown)}
            writes = [
                pool.submit(lambda p, i: write_bytes(p, encoded[i].result()), p, i) for p, i in zip(targets, shown)
            ]
            for j, w in enumerate(writes):
                w.result()
                ctx.progress((j + 1) / len(writes), names[j])
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        ctx.progress(1.0)
        return {"files": names}
