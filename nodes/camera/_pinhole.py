"""The pinhole camera model shared by sketch loading, projection, deformation and the
timeline: the camera basis from position/target/up, world -> pixel projection (origin at
the top left, u right, v down, pixel centres at half-integers), and the checks that
refuse a camera looking nowhere. Pure numpy, vectorised over any leading axes.
"""

from __future__ import annotations

import math

import numpy as np

from hairgraph.types import Camera


class CameraError(ValueError):
    """A camera that cannot project (no view direction, up along the view, bad fov/size)."""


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
    """(3, 3) float64 rows: right (u), down (v), forward (view direction), world space."""
    fwd = np.asarray(cam.target, np.float64) - np.asarray(cam.position, np.float64)
    n = float(np.linalg.norm(fwd))
    if not math.isfinite(n) or n < 1e-9:
        raise CameraError(f"{where}: looks nowhere: position and target coincide ({np.asarray(cam.position).tolist()})")
    fwd /= n
    up = np.asarray(cam.up, np.float64)
    nu = float(np.linalg.norm(up))
    if nu < 1e-12:
        raise CameraError(f"{where}: up is the zero vector")
    right = np.cross(fwd, up / nu)
    nr = float(np.linalg.norm(right))
    if nr < 1e-6:
        raise CameraError(f"{where}: up {np.asarray(cam.up).tolist()} is parallel to the view direction")
    right /= nr
    down = np.cross(fwd, right)
    return np.stack([right, down, fwd])


def focal_pixels(cam: Camera) -> float:
    """Focal length in pixels from the vertical field of view."""
    return 0.5 * cam.height / math.tan(math.radians(cam.fov_deg) / 2.0)


def project(points: np.ndarray, cam: Camera, *, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """World points -> pixels.

    points: (..., 3) float, world space
    returns: uv (..., 2) ``dtype`` pixels and depth (..., ) ``dtype`` along the view
        direction (<= 0: behind the camera; those uv are meaningless)
    """
    b = basis(cam).astype(dtype)
    rel = np.asarray(points, dtype=dtype) - np.asarray(cam.position, dtype=dtype)
    c = rel @ b.T  # (..., 3): right, down, forward
    z = c[..., 2]
    f = focal_pixels(cam)
    safe = np.where(np.abs(z) < 1e-12, 1e-12, z)
    uv = np.empty(c.shape[:-1] + (2,), dtype=dtype)
    uv[..., 0] = 0.5 * cam.width + f * c[..., 0] / safe
    uv[..., 1] = 0.5 * cam.height + f * c[..., 1] / safe
    return uv, z


def view_rays(points: np.ndarray, cam: Camera) -> np.ndarray:
    """(..., 3) float64 unit directions from the camera centre through ``points``."""
    r = np.asarray(points, np.float64) - np.asarray(cam.position, np.float64)
    return r / np.maximum(np.linalg.norm(r, axis=-1, keepdims=True), 1e-300)
