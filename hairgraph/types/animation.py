"""Cameras and the finished animation as wire types (paper sections 5-6).

Camera conventions (shared by projection, matching, rendering and export): a pinhole
camera at ``position`` looking at ``target`` with ``up`` roughly up; vertical field of
view ``fov_deg``; image ``width`` x ``height`` pixels; pixel coordinates (u, v) with the
origin at the top left, u to the right and v down, pixel centres at half-integers, as
the sketch format says.
"""

from __future__ import annotations

import numpy as np

from ..data import wire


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

    def camera(self, frame: int) -> Camera:
        return Camera(
            self.positions[frame],
            self.targets[frame],
            self.ups[frame],
            float(self.fov_deg[frame]),
            self.width,
            self.height,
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
