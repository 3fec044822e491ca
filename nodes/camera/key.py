"""The ``camera.key`` node: one key camera at a key frame, chained onto earlier key cameras.

A key camera is a pinhole camera (position, target, up, vertical field of view, image
width and height in pixels; pixel origin at the top left, v down, as the sketch format
says) at a shot frame. Nodes chain: the optional ``previous`` input takes the key cameras
of earlier ``camera.key`` nodes and ``keys`` comes out with this one added, sorted by
frame, so a shot's cameras are a short chain of nodes that ``camera.track`` (and
``sketch.load``, for sketches without a camera of their own) reads.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Camera
from hairgraph.types.sketch import KeyCameras

from ..common.cameras import CameraError, make_camera


@node("camera.key", version=1, category="Camera")
class CameraKey:
    """A key camera at a key frame (pinhole; pixels from the top left, v down)."""

    previous = In(KeyCameras, optional=True, doc="earlier key cameras to add this one to")
    frame = Param(0, min=0, max=1_000_000, doc="the shot frame this camera is keyed at")
    position = Param([0.0, 0.05, 0.9], unit="m", doc="camera centre, world space")
    target = Param([0.0, 0.0, 0.0], unit="m", doc="the point the camera looks at")
    up = Param([0.0, 1.0, 0.0], doc="roughly up; made orthogonal to the view direction")
    fov_deg = Param(35.0, min=0.1, max=179.0, unit="deg", doc="vertical field of view")
    width = Param(1280, min=1, max=16384, unit="px", doc="image width")
    height = Param(720, min=1, max=16384, unit="px", doc="image height")
    camera = Out(Camera, doc="this key camera")
    keys = Out(KeyCameras, doc="the key cameras so far, this one included, sorted by frame")

    def compute(self, previous, *, frame, position, target, up, fov_deg, width, height):
        try:
            cam = make_camera(position, target, up, fov_deg, width, height, where="camera")
        except CameraError as e:
            raise NodeInputError(str(e)) from None
        return {"camera": cam, "keys": add_key(previous, frame, cam)}


def add_key(keys: KeyCameras | None, frame: int, cam: Camera) -> KeyCameras:
    """``keys`` plus ``cam`` at ``frame``, sorted; a frame keyed twice is refused."""
    frames = [] if keys is None else [int(f) for f in keys.frames]
    cams = [] if keys is None else list(keys.cameras)
    if frame in frames:
        raise NodeInputError(f"frame: frame {frame} already has a key camera upstream")
    if keys is not None and cams and (cams[0].width, cams[0].height) != (cam.width, cam.height):
        raise NodeInputError(
            f"width/height: {cam.width}x{cam.height} differs from the upstream key cameras' "
            f"{cams[0].width}x{cams[0].height}; a shot has one image size"
        )
    frames.append(int(frame))
    cams.append(cam)
    order = np.argsort(frames, kind="stable")
    return KeyCameras(np.asarray(frames, np.int64)[order], tuple(cams[i] for i in order))
