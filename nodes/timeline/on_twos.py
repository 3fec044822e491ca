"""The ``timeline.on_twos`` node: limited animation, each drawing held for 2 (or 3) frames.

Frame t shows the drawing of frame (t // hold) * hold: ``Animation.drawing`` says which,
and the points, boundaries and head pose are repeated to match, so a consumer that
ignores ``drawing`` still sees the held poses. The camera is held too by default (a
renderer may then draw each distinct drawing once); ``hold_camera`` false keeps the
camera moving on ones, as cel animation often does with pans.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, Out, Param, node
from hairgraph.types import Animation, CameraTrack


@node("timeline.on_twos", version=1, category="Timeline")
class OnTwos:
    """Hold each drawing for ``hold`` frames (2: on twos, 3: on threes).

    Output arrays keep the input's shapes: points (T, K, L+1, 3) float32, boundary
    (T, K, L+1, 2, 3) float32, head_pose (T, 4, 4) float32, drawing (T,) int32.
    """

    animation = In(Animation, doc="the animation on ones")
    hold = Param(2, choices=(2, 3), doc="frames each drawing is held")
    hold_camera = Param(True, doc="hold the camera with the drawings (false: camera on ones)")
    held = Out(Animation, doc="the animation with each drawing held")

    def compute(self, animation, *, hold, hold_camera):
        T = animation.n_frames
        src = np.asarray(animation.drawing, np.int64)
        pick = (np.arange(T) // hold) * hold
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
