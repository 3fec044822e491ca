"""Wire types of the toon render stage: the locks' thickness meshes and rendered frames.

``ThicknessMeshes`` is what ``render.thickness`` builds from an ``Animation``: one
closed triangle mesh per lock per frame, all sharing one topology, so a whole shot is
a few dense arrays rather than thousands of trimesh objects. ``Frames`` is what
``render.toon`` draws: each distinct drawing once, plus the mapping from shot frame to
drawing, so a shot "on twos" holds half the images and the exporters still write
every frame. Both may hold part of a shot, when an evaluation asked for some frames
only: the meshes of the frames drawn, the drawings those frames show.
"""

from __future__ import annotations

import numpy as np

from ..data import wire


@wire
class ThicknessMeshes:
    """T frames of K closed lock meshes with one shared topology, world space.

    vertices: (T, K, V, 3) float32, metres, world space; per lock V = R * M + 2:
        R rings of M vertices (ring r, vertex m at index r * M + m), then the root
        cap's centre (index R * M) and the tip apex (index R * M + 1)
    normals: (T, K, V, 3) float32, unit outward smooth vertex normals
    faces: (F, 3) int32, F = 2 * M * R, the same for every lock and frame,
        counter-clockwise seen from outside (a closed, consistently wound mesh)
    lock_ids: K lock ids; groups: K group names (the Animation's)
    frame_numbers: None when row t is shot frame t (the whole shot); else (T,) int32,
        the shot frame each row is, ascending (a frame request: the frames drawn)
    """

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    lock_ids: tuple
    groups: tuple
    frame_numbers: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        """The rows held (the shot's frames, or the frames asked for)."""
        return int(self.vertices.shape[0])

    def rows(self, frames) -> np.ndarray:
        """(N,) int64 rows of the shot frames ``frames`` ((N,) int); ValueError naming
        the first frame these meshes do not hold."""
        f = np.asarray(frames, dtype=np.int64)
        if self.frame_numbers is None:
            bad = f[(f < 0) | (f >= self.n_frames)]
            rows = f
        else:
            fn = np.asarray(self.frame_numbers, dtype=np.int64)
            rows = np.clip(np.searchsorted(fn, f), 0, max(len(fn) - 1, 0))
            bad = f[(fn[rows] != f)] if len(fn) else f
        if bad.size:
            raise ValueError(f"meshes: frame {int(bad[0])} was not built (this evaluation asked for other frames)")
        return rows

    @property
    def n_locks(self) -> int:
        return int(self.vertices.shape[1])

    def to_trimesh(self, frame: int, lock: int):
        """One lock's mesh at one frame as a ``trimesh.Trimesh`` (not processed)."""
        import trimesh

        return trimesh.Trimesh(self.vertices[frame, lock], self.faces, process=False)


@wire
class Frames:
    """A rendered shot: each distinct drawing once, and which drawing each frame shows.

    images: (D, H, W, 3) uint8, sRGB, row 0 at the top, the distinct drawings in order
    frame_image: (T,) int32, index into ``images`` of the image frame t shows; -1 for a
        frame not rendered (an evaluation that asked for other frames)
    fps: frames per second of the shot
    image_keys: (D,) str or None, a content key of each drawing (the digest of everything
        it is made of, from the renderer's cache), so that work made from a drawing (an
        encoded PNG) can be kept and found again without hashing its pixels; None where
        the renderer gave none
    """

    images: np.ndarray
    frame_image: np.ndarray
    fps: float = 24.0
    image_keys: tuple | None = None

    @property
    def n_frames(self) -> int:
        return int(self.frame_image.shape[0])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.images.shape[2]), int(self.images.shape[1])

    def rendered(self) -> np.ndarray:
        """(N,) int64, the shot frames that have an image, ascending."""
        return np.flatnonzero(np.asarray(self.frame_image) >= 0)

    def not_rendered(self, frames) -> list[int]:
        """The shot frames of ``frames`` ((N,) int) that have no image here, in order."""
        fi = np.asarray(self.frame_image)
        return [int(t) for t in np.asarray(frames, dtype=np.int64) if fi[t] < 0]

    def frame(self, t: int) -> np.ndarray:
        """(H, W, 3) uint8, the image frame ``t`` shows; ValueError for a frame not rendered."""
        i = int(self.frame_image[t])
        if i < 0:
            raise ValueError(f"frame {int(t)} was not rendered (this evaluation asked for other frames)")
        return self.images[i]
