"""The ``render.thickness`` node: closed triangle meshes of the locks from their boundary lines."""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Animation
from hairgraph.types.render import ThicknessMeshes

from ._thickness import lock_meshes


@node("render.thickness", version=1, category="Render", frame_aware=True)
class Thickness:
    """Give every lock its thickness (paper section 6) as a closed mesh per frame.

    At each point: the centre of the two boundary points, the vector from it to the
    right boundary, the root-to-tip direction averaged from both boundaries, and their
    cross product scaled by the lock's thickness (times ``scale``, tapering to
    ``tip_ratio`` at the tip) span an elliptical cross-section; the sections are swept
    root to tip, a fan closes the root and a cone the tip. The meshes are closed and
    wound counter-clockwise seen from outside, with outward smooth normals. For an
    evaluation of some frames only, just the drawings those frames show are built.
    """

    animation = In(Animation, doc="the shot: boundary lines per frame and lock")
    scale = Param(1.0, min=0.0, max=20.0, doc="multiplies each lock's thickness (its half depth)")
    tip_ratio = Param(0.3, min=0.0, max=1.0, doc="half depth at the tip / at the root")
    sides = Param(8, min=3, max=32, doc="vertices around each cross-section")
    meshes = Out(ThicknessMeshes, doc="T frames x K closed lock meshes, one shared topology")

    def compute(self, animation: Animation, *, scale: float, tip_ratio: float, sides: int, ctx=None) -> dict:
        b = np.asarray(animation.boundary)
        p = np.asarray(animation.points)
        frame_numbers = None
        if ctx is not None and ctx.frames is not None:
            drawing = np.asarray(animation.drawing, dtype=np.int64)
            if drawing.shape != (b.shape[0],):
                raise NodeInputError(f"animation: drawing has shape {drawing.shape}, expected ({b.shape[0]},)")
            frame_numbers = np.unique(drawing[ctx.shot_frames(b.shape[0])]).astype(np.int32)
            b, p = b[frame_numbers], p[frame_numbers]
        if b.ndim != 5 or b.shape[3:] != (2, 3) or b.shape[:3] != p.shape[:3]:
            raise NodeInputError(f"animation: boundary {b.shape} must be (T, K, L+1, 2, 3) matching points {p.shape}")
        if b.shape[2] < 2:
            raise NodeInputError(f"animation: locks need at least 2 points, got {b.shape[2]}")
        if not (np.isfinite(b).all() and np.isfinite(p).all()):
            raise NodeInputError("animation: non-finite boundary or centerline points")
        th = np.asarray(animation.thickness, dtype=np.float64)
        if th.shape != (b.shape[1],):
            raise NodeInputError(f"animation: thickness has shape {th.shape}, expected ({b.shape[1]},)")
        v, n, f = lock_meshes(b, p, th, scale=scale, tip_ratio=tip_ratio, sides=int(sides))
        return {
            "meshes": ThicknessMeshes(
                vertices=v,
                normals=n,
                faces=f,
                lock_ids=tuple(animation.lock_ids),
                groups=tuple(animation.groups),
                frame_numbers=frame_numbers,
            )
        }
