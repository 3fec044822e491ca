"""The ``timeline.on_twos`` node: limited animation, each drawing held for 2 (or 3) frames.

It owns which drawing each frame of a shot shows. Without key frames, frame t shows the
drawing of frame (t // hold) * hold, the grid counted from frame 0. Given the shot's key
frames (the ``units`` input, the deformed units the transition blended, and/or the
``keys`` parameter) every key frame is a drawing that is shown: the grid restarts at
each key, so key k shows itself, then drawings k + hold, k + 2 hold, ... follow until
the next key (the drawing just before a key may be held for fewer frames). Frames
before the first key keep the grid from frame 0. ``Animation.drawing`` says which
drawing each frame shows, and the points, boundaries and head pose are repeated to
match, so a consumer that ignores ``drawing`` still sees the held poses. The camera is
held too by default (a renderer may then draw each distinct drawing once);
``hold_camera`` false keeps the camera moving on ones, as cel animation often does
with pans.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Animation, CameraTrack
from hairgraph.types.sketch import DeformedUnits


def held_frames(n_frames: int, hold: int, keys=()) -> np.ndarray:
    """(T,) int64: the frame whose drawing each frame shows.

    keys: key frames (any int sequence, in 0..T-1) where the hold grid restarts, so that
    each is shown; empty: the plain grid (t // hold) * hold.
    """
    t = np.arange(n_frames, dtype=np.int64)
    starts = np.unique(np.concatenate([[0], np.asarray(list(keys), dtype=np.int64)]))
    start = starts[np.searchsorted(starts, t, side="right") - 1]  # the segment each frame is in
    return start + ((t - start) // hold) * hold


@node("timeline.on_twos", version=2, category="Timeline", migrations={1: lambda p: {**p, "keys": []}})
class OnTwos:
    """Hold each drawing for ``hold`` frames (2: on twos, 3: on threes), key frames shown.

    Output arrays keep the input's shapes: points (T, K, L+1, 3) float32, boundary
    (T, K, L+1, 2, 3) float32, head_pose (T, 4, 4) float32, drawing (T,) int32.
    """

    animation = In(Animation, doc="the animation on ones")
    units = In(DeformedUnits, optional=True, doc="the deformed units (deform.rbf): their key frames are always shown")
    hold = Param(2, choices=(2, 3), doc="frames each drawing is held")
    hold_camera = Param(True, doc="hold the camera with the drawings (false: camera on ones)")
    keys = Param([], kind="list", doc="more key frames to show (the hold restarts at each)")
    held = Out(Animation, doc="the animation with each drawing held")

    def input_frames(self, params: dict, frames: tuple) -> list[int]:
        """Frame t shows the drawing of a frame at most hold - 1 before it (where its
        hold began), whatever the key frames: those are the input's frames it needs."""
        return [t - back for t in frames for back in range(int(params["hold"]))]

    def compute(self, animation, units=None, *, hold, hold_camera, keys=(), ctx=None):
        T = animation.n_frames
        if not all(
            isinstance(k, (int, float, np.integer)) and not isinstance(k, bool) and float(k).is_integer() for k in keys
        ):
            raise NodeInputError("keys: expected whole frame numbers")
        all_keys = [int(k) for k in keys]
        if units is not None:
            all_keys += [int(k) for k in np.asarray(units.key_frames).tolist()]
        bad = [k for k in all_keys if not 0 <= k < T]
        if bad:
            raise NodeInputError(f"keys: key frame {bad[0]} is outside the shot's {T} frames (0..{T - 1})")
        src = np.asarray(animation.drawing, np.int64)
        pick = held_frames(T, int(hold), all_keys)
        drawing = src[pick].astype(np.int32)
        cam = animation.camera
        if hold_camera:
            cam = CameraTrack(
                cam.positions[pick], cam.targets[pick], cam.ups[pick], cam.fov_deg[pick], cam.width, cam.height, cam.fps
            )
        return {
            "held": Animation(
                points=animation.points[pick],
                boundary=animation.boundary[pick],
                head_pose=animation.head_pose[pick],
                camera=cam,
                lock_ids=animation.lock_ids,
                groups=animation.groups,
                thickness=animation.thickness,
                fps=animation.fps,
                drawing=drawing,
            )
        }
