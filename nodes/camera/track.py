"""The ``camera.track`` node: the camera over the whole shot from its key cameras.

Between consecutive key cameras, position, target and vertical field of view move
linearly (the paper interpolates camera positions linearly between key cameras); the up
vector turns along the short great circle between the keys' ups, re-orthogonalised to
each frame's view direction, so the camera never flips. Before the first key and after
the last the nearest key camera holds. One key camera gives a fixed camera.
"""

from __future__ import annotations

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import CameraTrack
from hairgraph.types.animation import CameraError
from hairgraph.types.sketch import KeyCameras

from ._interp import interpolate_track


@node("camera.track", version=1, category="Camera")
class CameraTrackNode:
    """The camera per frame of the shot, interpolating the key cameras at their key frames.

    Output arrays (T = frames): positions, targets, ups (T, 3) float64 world space,
    fov_deg (T,) float64.
    """

    keys = In(KeyCameras, doc="key cameras at their key frames (camera.key or sketch.load)")
    frames = Param(120, min=1, max=100_000, doc="length of the shot, frames")
    fps = Param(24.0, min=1.0, max=240.0, unit="1/s", doc="frames per second")
    track = Out(CameraTrack, doc="one camera per frame")

    def compute(self, keys, *, frames, fps):
        if keys.n_keys == 0:
            raise NodeInputError("keys: no key cameras")
        for f, cam in zip(keys.frames.tolist(), keys.cameras):
            if not 0 <= f < frames:
                raise NodeInputError(f"keys: key camera at frame {f} lies outside the shot's frames 0..{frames - 1}")
            try:
                cam.basis(where=f"key camera at frame {f}")
            except CameraError as e:
                raise NodeInputError(str(e)) from None
        sizes = {(c.width, c.height) for c in keys.cameras}
        if len(sizes) > 1:
            raise NodeInputError(f"keys: key cameras disagree on the image size {sorted(sizes)}")
        return {"track": interpolate_track(keys, frames, fps)}
