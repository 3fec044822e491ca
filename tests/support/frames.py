"""Synthetic rendered frames for the export tests."""

from __future__ import annotations

import numpy as np

from hairgraph.types.render import Frames


def frames(n_frames=6, on_twos=False, w=64, h=48) -> Frames:
    """Flat-colour frames with a moving square, distinct per drawing."""
    idx = np.arange(n_frames) // 2 if on_twos else np.arange(n_frames)
    d = int(idx.max()) + 1
    images = np.zeros((d, h, w, 3), dtype=np.uint8)
    images[:] = (200, 220, 240)
    for i in range(d):
        images[i, 10:30, 4 + 6 * i : 24 + 6 * i] = (140, 84, 56)
    return Frames(images=images, frame_image=idx.astype(np.int32), fps=24.0)
