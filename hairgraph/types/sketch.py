"""Wire types of the sketch-to-animation stage (paper sections 5-6): key cameras, the
animator's key sketches, the database projected into each key camera, the match
choices (with their ``report.json`` rows) and the deformed units the timeline blends.

Index names used below: M key frames (sketches), S database units, F frames per unit,
K locks, L links per lock (L+1 points), N = S*F candidate (unit, frame) pairs, ordered
unit-major (n = s*F + f). Angles are image-space segment angles ``atan2(dv, du)`` in
(-pi, pi], pixel coordinates (u right, v down, origin top left) as in ``animation``.
"""

from __future__ import annotations

import math

import numpy as np

from ..data import wire
from .animation import Camera

ANGLE_QUANTA = 65536  # uint16 angle codes: code = round(theta * 65536 / (2 pi)) mod 65536


@wire
class KeyCameras:
    """Key cameras at their key frames, sorted by frame.

    frames: (M,) int64, strictly increasing shot frame numbers
    cameras: M Camera, one per frame
    """

    frames: np.ndarray
    cameras: tuple

    @property
    def n_keys(self) -> int:
        return int(self.frames.shape[0])


@wire
class Sketch:
    """One key-frame sketch, resampled to the hair model's segments.

    frame: the key frame (shot frame number)
    camera: the key camera the sketch was drawn through
    lock_ids: the J sketched lock ids (a subset of the hair model's)
    lock_index: (J,) int64, their indices in the hair model
    points: (J, L+1, 2) float64, pixels (u right, v down), root first, resampled to
        equal arc length
    raw: J arrays (P_j, 2) float64, the polylines as drawn (pixels)
    source: the file it came from (for messages)
    image: the reference image path named by the file ("" if none)
    """

    frame: int
    camera: Camera
    lock_ids: tuple
    lock_index: np.ndarray
    points: np.ndarray
    raw: tuple
    source: str = ""
    image: str = ""

    def angles(self) -> np.ndarray:
        """(J, L) float64 segment angles in (-pi, pi]."""
        return segment_angles(self.points)


@wire
class Sketches:
    """The key sketches of a shot, sorted by key frame (one per frame).

    sketches: M Sketch
    lock_ids: the hair model's K lock ids
    n_links: L, the segments every sketch was resampled to
    """

    sketches: tuple
    lock_ids: tuple
    n_links: int

    @property
    def frames(self) -> np.ndarray:
        return np.array([s.frame for s in self.sketches], dtype=np.int64)

    @property
    def n_keys(self) -> int:
        return len(self.sketches)


@wire
class Projection:
    """The database's centerlines projected into each key camera.

    key_frames: (M,) int64, the sketches' key frames
    cameras: M Camera
    uv: (M, S, F, K, L+1, 2) float32, pixels
    codes: (M, K, L, N) uint16, quantised segment angles (see ANGLE_QUANTA), laid out
        segment-major so that the matcher's sums over segments run over contiguous rows
    behind: (M,) int64, projected points that lie behind the camera (their angles are
        meaningless; 0 normally)
    roots: (K, 3) float64, world-space root of each lock (first unit, first frame), to
        find each lock's nearest sketched lock
    lock_ids: K lock ids
    hair_speed: (S, F) float32 or None, how fast the hair moves in each database frame
        (the mean speed of every lock's points in the world, m/s), by which the matcher
        breaks near-ties in favour of the stillest frame; None: not known
    """

    key_frames: np.ndarray
    cameras: tuple
    uv: np.ndarray
    codes: np.ndarray
    behind: np.ndarray
    roots: np.ndarray
    lock_ids: tuple
    hair_speed: np.ndarray | None = None

    @property
    def n_units(self) -> int:
        return int(self.uv.shape[1])

    @property
    def frames_per_unit(self) -> int:
        return int(self.uv.shape[2])


@wire
class MatchResult:
    """Paper Eq. 1's choices: for every key frame and every lock, a unit and a frame.

    key_frames: (M,) int64
    sequence: (M, K) int64, the chosen database unit per key frame and lock
    frame: (M, K) int64, the chosen frame within that unit
    error: (M, K) float64, Eq. 1's mean absolute angle difference (rad) of the choice;
        for an unsketched lock, the error of the lock it follows
    under_threshold: (M, K) bool, every segment's difference was below th
    sketched: (M, K) bool, the lock was drawn in that key's sketch
    follows: (M, K) int64, the sketched lock whose choice this lock took (itself if drawn)
    lock_ids: K lock ids
    th: the threshold (rad)
    mode: "per_lock" or "joint"
    unit_errors: (M, S, K) float32, every database unit's best Eq. 1 error (over its
        frames) for each sketched lock on its own; NaN for unsketched locks
    """

    key_frames: np.ndarray
    sequence: np.ndarray
    frame: np.ndarray
    error: np.ndarray
    under_threshold: np.ndarray
    sketched: np.ndarray
    follows: np.ndarray
    lock_ids: tuple
    th: float
    mode: str
    unit_errors: np.ndarray | None = None

    def report_entries(self) -> dict:
        """``report.json`` rows: one per key frame and sketched lock."""
        rows = []
        for m, kf in enumerate(self.key_frames.tolist()):
            for k in np.flatnonzero(self.sketched[m]).tolist():
                err = float(self.error[m, k])
                rows.append(
                    {
                        "key_frame": int(kf),
                        "lock": self.lock_ids[k],
                        "sequence": int(self.sequence[m, k]),
                        "frame": int(self.frame[m, k]),
                        "error": round(err, 6) if math.isfinite(err) else None,
                        "under_threshold": bool(self.under_threshold[m, k]),
                    }
                )
        return {"matches": rows}


@wire
class DeformedUnits:
    """One deformed database unit per key frame (per lock, the unit match.find chose).

    key_frames: (M,) int64, sorted
    points: (M, F, K, L+1, 3) float64, world space, root first; segment lengths equal
        the database unit's
    boundary: (M, F, K, L+1, 2, 3) float64, left/right boundary points, world space
    head_pose: (M, F, 4, 4) float64, the shot's head over each key's unit, on lock 0's
        frames (the first sketched lock's unit's head; see ``common.unit_heads``)
    key_offset: (M, K) int64, the unit frame shown at the key frame (match.find's frame)
    sequence: (M, K) int64, the database unit each lock's frames come from
    angle_offsets: (M, K, L) float64, the RBF correction (rad) applied at the key frame
    lock_ids: K lock ids

    Units of an evaluation of some shot frames only hold the key frames those frames
    show; another key's points, boundary and angle offsets are NaN (``fitted``).
    """

    key_frames: np.ndarray
    points: np.ndarray
    boundary: np.ndarray
    head_pose: np.ndarray
    key_offset: np.ndarray
    sequence: np.ndarray
    angle_offsets: np.ndarray
    lock_ids: tuple

    @property
    def n_keys(self) -> int:
        return int(self.points.shape[0])

    def fitted(self, m: int) -> bool:
        """Whether key ``m`` was made (not left out by a request for some frames)."""
        return bool(np.isfinite(self.points[m]).all())


def wrap_angle(a):
    """Angles wrapped to (-pi, pi] (arrays or scalars, float64)."""
    a = np.asarray(a, dtype=np.float64)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi  # [-pi, pi)
    return np.where(w <= -np.pi, w + 2.0 * np.pi, w)


def segment_angles(points: np.ndarray) -> np.ndarray:
    """(..., P, 2) pixel polylines -> (..., P-1) float64 segment angles in (-pi, pi]."""
    d = np.diff(np.asarray(points, dtype=np.float64), axis=-2)
    a = np.arctan2(d[..., 1], d[..., 0])
    return np.where(a <= -np.pi, np.pi, a)


def angle_codes(angles: np.ndarray) -> np.ndarray:
    """Angles (rad) -> uint16 codes, 2 pi / 65536 rad per step, wrapping."""
    q = np.rint(np.asarray(angles, dtype=np.float64) * (ANGLE_QUANTA / (2.0 * np.pi))).astype(np.int64)
    return (q % ANGLE_QUANTA).astype(np.uint16)
