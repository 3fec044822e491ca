"""The checked construction of a pinhole ``Camera`` (``make_camera``, refusing a camera
looking nowhere or with a bad fov/size) and functional wrappers over the one camera
model, the methods of ``hairgraph.types.Camera``: basis, focal length, world -> pixel
projection (origin at the top left, u right, v down, pixel centres at half-integers)
and view rays, kept for sketch loading, matching, deformation and the timeline. Pure
numpy, vectorised over any leading axes.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types import Camera
from hairgraph.types.animation import CameraError

__all__ = ["CameraError", "basis", "focal_pixels", "make_camera", "project", "view_rays"]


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
    basis(cam, where=where)
    return cam


def basis(cam: Camera, *, where: str = "camera") -> np.ndarray:
    """(3, 3) float64 rows: right (u), down (v), forward (view direction), world space;
    ``Camera.basis``."""
    return cam.basis(where=where)


def focal_pixels(cam: Camera) -> float:
    """Focal length in pixels from the vertical field of view; ``Camera.focal_pixels``."""
    return cam.focal_pixels()


def project(points: np.ndarray, cam: Camera, *, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """World points -> pixels; ``Camera.project``.

    points: (..., 3) float, world space
    returns: uv (..., 2) ``dtype`` pixels and depth (..., ) ``dtype`` along the view
        direction (<= 0: behind the camera; those uv are meaningless)
    """
    return cam.project(points, dtype=dtype)


def view_rays(points: np.ndarray, cam: Camera) -> np.ndarray:
    """(..., 3) float64 unit directions from the camera centre through ``points``;
    ``Camera.view_rays``."""
    return cam.view_rays(points)
