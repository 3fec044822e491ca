"""Cameras and the finished animation as wire types (paper sections 5-6).

This module owns the one pinhole camera model of the project: ``Camera``'s methods
are the camera basis, the world -> pixel projection, the pixel -> world ray and the
OpenGL pose that sketch loading, matching, deformation, the timeline, rendering,
export and the editor all go through (``hairgraph_nodes.common.cameras.make_camera``
builds a checked one from user-typed fields). Pure numpy, vectorised over any leading axes.

Camera conventions: a pinhole camera at ``position`` looking at ``target`` with ``up``
roughly up (made orthogonal to the view direction); vertical field of view
``fov_deg``; image ``width`` x ``height`` pixels; pixel coordinates (u, v) with the
origin at the top left, u to the right and v down, pixel centres at half-integers, as
the sketch format says. The principal point is the image centre (width / 2, height / 2)
and pixels are square: the focal length in pixels is (height / 2) / tan(fov / 2).
"""

from __future__ import annotations

import math

import numpy as np

from ..data import wire


class CameraError(ValueError):
    """A camera that cannot project (no view direction, up along the view, bad fov/size)."""


# Camera.basis of the cameras seen last, by (position, target, up) bytes: a bounded
# table of pure results (a miss recomputes), shared by threads (a dict's get and set are atomic).
_BASES: dict[bytes, np.ndarray] = {}
_BASES_KEPT = 4096


@wire
class Camera:
    """One key camera.

    position: (3,) float64, metres, world space
    target: (3,) float64, metres, the point the camera looks at
    up: (3,) float64, roughly up (made orthogonal to the view direction)
    fov_deg: vertical field of view, degrees, in (0, 180)
    width, height: image size, pixels
    """

    position: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov_deg: float
    width: int
    height: int

    def basis(self, *, where: str = "camera") -> np.ndarray:
        """(3, 3) float64 rows: right (+u), down (+v), forward (the view direction), unit
        vectors in world space. Raises CameraError (naming ``where``) when the camera
        looks nowhere (position = target) or ``up`` is zero or along the view."""
        # Kept by the position, target and up it was made from (by value: a frozen
        # dataclass's arrays can still be written in place): the fits project through
        # one camera thousands of times, and the basis cost more than the points.
        made_from = b"".join(np.asarray(v, np.float64).tobytes() for v in (self.position, self.target, self.up))
        kept = _BASES.get(made_from)
        if kept is not None:
            return kept.copy()
        fwd = np.asarray(self.target, np.float64) - np.asarray(self.position, np.float64)
        n = float(np.linalg.norm(fwd))
        if not math.isfinite(n) or n < 1e-9:
            raise CameraError(
                f"{where}: looks nowhere: position and target coincide ({np.asarray(self.position).tolist()})"
            )
        fwd /= n
        up = np.asarray(self.up, np.float64)
        nu = float(np.linalg.norm(up))
        if nu < 1e-12:
            raise CameraError(f"{where}: up is the zero vector")
        right = np.cross(fwd, up / nu)
        nr = float(np.linalg.norm(right))
        if nr < 1e-6:
            raise CameraError(f"{where}: up {np.asarray(self.up).tolist()} is parallel to the view direction")
        right /= nr
        down = np.cross(fwd, right)
        basis = np.stack([right, down, fwd])
        if len(_BASES) >= _BASES_KEPT:
            _BASES.clear()
        _BASES[made_from] = basis
        return basis.copy()

    def focal_pixels(self) -> float:
        """The focal length in pixels, (height / 2) / tan(fov_deg / 2)."""
        return 0.5 * self.height / math.tan(math.radians(self.fov_deg) / 2.0)

    def project(self, points, dtype=np.float64, *, min_depth: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World points -> pixels.

        points: (..., 3) float, world space
        dtype: the float type of the arithmetic and of the results
        min_depth: None: points behind the camera divide by their (negative) depth, so
            their uv are meaningless; a number: depths below it are raised to it before
            the division, so points behind the camera land far off the image on the side
            they lie (for drawing), never mirrored through the centre
        returns: uv (..., 2) ``dtype`` pixels and depth (...,) ``dtype`` along the view
            direction (<= 0: behind the camera), the depth never clamped
        """
        b = self.basis().astype(dtype)
        rel = np.asarray(points, dtype=dtype) - np.asarray(self.position, dtype=dtype)
        c = rel @ b.T  # (..., 3): right, down, forward
        z = c[..., 2]
        if min_depth is None:
            safe = np.where(np.abs(z) < 1e-12, 1e-12, z)
        else:
            safe = np.maximum(z, min_depth)
        f = self.focal_pixels()
        uv = np.empty(c.shape[:-1] + (2,), dtype=dtype)
        uv[..., 0] = 0.5 * self.width + f * c[..., 0] / safe
        uv[..., 1] = 0.5 * self.height + f * c[..., 1] / safe
        return uv, z

    def view_rays(self, points) -> np.ndarray:
        """(..., 3) float64 unit directions from the camera centre through ``points``
        ((..., 3) float, world space)."""
        r = np.asarray(points, np.float64) - np.asarray(self.position, np.float64)
        return r / np.maximum(np.linalg.norm(r, axis=-1, keepdims=True), 1e-300)

    def ray(self, uv) -> tuple[np.ndarray, np.ndarray]:
        """The world ray through pixel ``uv``: (..., 2) float pixels -> origin (3,) float64
        (the camera centre) and unit direction (..., 3) float64; ``project`` of any point
        ``origin + t * direction``, t > 0, gives back ``uv``."""
        b = self.basis()
        q = np.asarray(uv, np.float64)
        f = self.focal_pixels()
        x = (q[..., 0] - 0.5 * self.width) / f
        y = (q[..., 1] - 0.5 * self.height) / f
        d = b[2] + x[..., None] * b[0] + y[..., None] * b[1]
        return np.asarray(self.position, np.float64).copy(), d / np.linalg.norm(d, axis=-1, keepdims=True)

    def gl_pose(self) -> np.ndarray:
        """(4, 4) float64 camera-to-world transform in the OpenGL convention (what
        pyrender's cameras take): the camera looks along its -z with +y up and +x right,
        at ``position``; columns x = right, y = -down, z = -forward of ``basis``."""
        b = self.basis()
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = b[0], -b[1], -b[2]
        pose[:3, 3] = np.asarray(self.position, np.float64)
        return pose


@wire
class CameraTrack:
    """The camera over the whole shot, one per frame.

    positions: (T, 3) float64, targets: (T, 3) float64, ups: (T, 3) float64, world space
    fov_deg: (T,) float64, vertical field of view per frame
    width, height: image size, pixels (fixed over the shot)
    fps: frames per second
    """

    positions: np.ndarray
    targets: np.ndarray
    ups: np.ndarray
    fov_deg: np.ndarray
    width: int
    height: int
    fps: float = 24.0

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    def camera(self, frame: int, width: int | None = None, height: int | None = None) -> Camera:
        """The Camera of ``frame``; over a ``width`` x ``height`` image when given (the
        vertical fov kept, as the renderer and the exporters frame their own sizes)."""
        return Camera(
            np.asarray(self.positions[frame], dtype=np.float64),
            np.asarray(self.targets[frame], dtype=np.float64),
            np.asarray(self.ups[frame], dtype=np.float64),
            float(self.fov_deg[frame]),
            int(self.width if width is None else width),
            int(self.height if height is None else height),
        )


@wire
class Animation:
    """T frames of K locks: what the renderer draws and the exporters write.

    points: (T, K, L+1, 3) float32, centerline points, world space, root first
    boundary: (T, K, L+1, 2, 3) float32, left [..., 0, :] and right [..., 1, :] boundary
        points, world space
    head_pose: (T, 4, 4) float32, the head's rigid transform per frame
    camera: CameraTrack with T frames
    lock_ids: K lock ids (the HairModel's order)
    groups: K group names ("bangs", "side", "back", ...) for colours
    thickness: (K,) float32, metres, each lock's half width (from the HairModel)
    fps: frames per second (24)
    drawing: (T,) int32, the frame whose drawing frame t shows: arange(T) normally,
        each even frame repeated "on twos" ([0, 0, 2, 2, ...]); renderers draw each
        distinct drawing once and reuse it
    """

    points: np.ndarray
    boundary: np.ndarray
    head_pose: np.ndarray
    camera: CameraTrack
    lock_ids: tuple
    groups: tuple
    thickness: np.ndarray
    fps: float
    drawing: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])
