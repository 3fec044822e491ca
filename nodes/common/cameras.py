"""The checked construction of the one pinhole camera model from fields a user typed.

This module owns ``make_camera``: a ``hairgraph.types.Camera`` from a position, target,
up, vertical field of view and image size as camera.key's parameters or a sketch file
give them, refusing a camera that looks nowhere or has a bad fov or size with a
``CameraError`` naming where it came from and the field. Everything a camera does once
made (its basis, focal length, world -> pixel projection, view rays, OpenGL pose) is a
method of ``Camera`` itself.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types import Camera
from hairgraph.types.animation import CameraError

__all__ = ["CameraError", "make_camera"]


def make_camera(position, target, up, fov_deg, width, height, *, where: str = "camera") -> Camera:
    """A checked ``Camera``; raises CameraError naming ``where`` and the field."""
    arrs = {}
    for name, v in (("position", position), ("target", target), ("up", up)):
        a = np.asarray(v, dtype=np.float64)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise CameraError(f"{where}: {name} must be 3 finite numbers, got {np.asarray(v).tolist()!r}")
        arrs[name] = a
    try:
        fov = float(fov_deg)
    except (TypeError, ValueError):
        raise CameraError(f"{where}: fov_deg must be a number, got {fov_deg!r}") from None
    if not (0.0 < fov < 180.0):
        raise CameraError(f"{where}: fov_deg must lie in (0, 180), got {fov!r}")
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer)) or v != int(v) or int(v) < 1:
            raise CameraError(f"{where}: {name} must be a positive whole number of pixels, got {v!r}")
    cam = Camera(arrs["position"], arrs["target"], arrs["up"], fov, int(width), int(height))
    cam.basis(where=where)  # refuses a camera looking nowhere or with up along the view
    return cam
