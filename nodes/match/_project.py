"""Projecting the whole motion database into key cameras, vectorised over units, frames
and locks (chunked over units to bound temporaries, two chunks at a time on two
threads), and quantising the projected segment angles into the uint16 codes the
matcher screens with. Pure numpy.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from hairgraph.types import Camera
from hairgraph.types.sketch import angle_codes

from ..common.arc_length import resample_equal_arc

CHUNK_POINTS = 1 << 21  # points projected per chunk


def project_database(points: np.ndarray, cam: Camera, progress=None) -> tuple[np.ndarray, np.ndarray, int]:
    """Project (S, F, K, L+1, 3) float world points into ``cam``.

    returns: uv (S, F, K, L+1, 2) float32 pixels, codes (K, L, S*F) uint16 angle codes of
        the segments of each projected lock resampled at equal image arc length (as the
        sketches are), and the number of points behind the camera
    """
    S, F, K, P, _ = points.shape
    L = P - 1
    b = cam.basis().astype(np.float32)
    pos = np.asarray(cam.position, np.float32)
    f = np.float32(cam.focal_pixels())
    cx, cy = np.float32(0.5 * cam.width), np.float32(0.5 * cam.height)
    uv = np.empty((S, F, K, P, 2), np.float32)
    codes = np.empty((K, L, S * F), np.uint16)
    # at least two chunks, projected on two threads (numpy lets go of the GIL in its
    # loops over these arrays); each chunk writes its own rows
    step = max(1, min(CHUNK_POINTS // max(1, F * K * P), -(-S // 2)))

    def chunk(s0: int) -> int:
        s1 = min(S, s0 + step)
        c = (points[s0:s1].astype(np.float32, copy=False) - pos) @ b.T  # (s, F, K, P, 3)
        z = c[..., 2]
        behind = int(np.count_nonzero(z <= 0))
        z = np.where(np.abs(z) < 1e-12, np.float32(1e-12), z)
        blk = uv[s0:s1]
        np.multiply(c[..., 0] / z, f, out=blk[..., 0])
        blk[..., 0] += cx
        np.multiply(c[..., 1] / z, f, out=blk[..., 1])
        blk[..., 1] += cy
        d = np.diff(resample_equal_arc(blk), axis=3)  # (s, F, K, L, 2)
        ang = np.arctan2(d[..., 1], d[..., 0])
        codes[:, :, s0 * F : s1 * F] = angle_codes(ang).reshape(-1, K, L).transpose(1, 2, 0)
        return behind

    starts = list(range(0, S, step))
    behind = 0
    with ThreadPoolExecutor(max_workers=min(2, len(starts))) as pool:
        for done, n in enumerate(pool.map(chunk, starts), 1):
            behind += n
            if progress is not None:
                progress(min(S, starts[done - 1] + step) / S)
    return uv, codes, behind


def hair_speeds(points: np.ndarray, fps: float) -> np.ndarray:
    """How fast the hair moves in each database frame.

    points: (S, F, K, L+1, 3) float world centerline points; fps: the database's frames
    per second.
    returns: (S, F) float32, the mean over every lock's points of their speed in the
        world, m/s, differentiated along each unit's frames (central differences,
        one-sided at the unit's ends). In the world, not relative to the head: a unit's
        head motion is replayed by the shot around its key frame, so a frame whose head
        swings is not a still one.
    """
    S, F, K, P, _ = points.shape
    if F < 2:
        return np.zeros((S, F), np.float32)
    out = np.empty((S, F), np.float32)
    step = max(1, CHUNK_POINTS // max(1, F * K * P))
    for s0 in range(0, S, step):
        vel = np.gradient(np.asarray(points[s0 : s0 + step], np.float32), 1.0 / float(fps), axis=1)
        out[s0 : s0 + step] = np.linalg.norm(vel, axis=-1).mean(axis=(-1, -2))
    return out
