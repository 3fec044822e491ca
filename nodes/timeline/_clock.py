"""Which frame of its unit each lock shows at each shot frame: the unit's clock.

A unit has a few simulated frames (five in the shipped databases); the shot plays lock
k's unit from its matched frame o_k at the key frame, ``rate`` unit frames per shot
frame, and holds the unit's first frame before and its last frame after. Held hard (a
clamp), the hair stops dead at a hold or starts at full speed out of one: the shipped
key frames are mostly matched at a unit's first or last frame, so the jolt lands on the
key frame itself (head_turn's key 80: a tip at 20 mm a frame one frame, 2 mm the next).

Here the clamp is eased: over ``ease`` unit frames the clock slows into a hold and
speeds up out of one (a quadratic, so its rate is continuous), as an animator's slow in
and slow out. The matched frame still falls exactly on its key frame, and ``ease`` 0 is
the clamp, bit for bit. The clock is psi(v0 + rate (t - key)), psi the clamp to
[0, F-1] with both corners rounded by parabolas of width w:

    psi(v) = 0                          v <= 0
             v^2 / (2 w)                0 < v < w
             v - w / 2                  w <= v <= D - w
             F-1 - (D - v)^2 / (2 w)    D - w < v < D
             F-1                        v >= D,     D = F - 1 + w

and v0 = psi^-1(o) (0 for o = 0, D for o = F - 1: a key on a unit's first frame eases
out of the hold right after it, one on its last frame eases into the hold right at it).
Pure numpy.
"""

from __future__ import annotations

import numpy as np


def ease_width(ease: float, n_unit_frames: int) -> float:
    """The corners' width in unit frames: ``ease`` capped so the two corners do not
    overlap (at most F - 1)."""
    return float(min(max(float(ease), 0.0), max(n_unit_frames - 1, 0)))


def eased_clamp(v: np.ndarray, n_unit_frames: int, w: float) -> np.ndarray:
    """psi(v): (...) float64 unit time -> (...) float64 unit frame in [0, F-1]."""
    top = float(n_unit_frames - 1)
    v = np.asarray(v, np.float64)
    if w <= 0.0:
        return np.clip(v, 0.0, top)
    d = top + w
    return np.where(
        v <= 0.0,
        0.0,
        np.where(
            v < w,
            v * v / (2.0 * w),
            np.where(v <= d - w, v - 0.5 * w, np.where(v < d, top - (d - v) ** 2 / (2.0 * w), top)),
        ),
    )


def eased_clamp_inverse(frame: np.ndarray, n_unit_frames: int, w: float) -> np.ndarray:
    """psi^-1 on [0, F-1]: (...) float unit frame -> (...) float64 unit time (0 at the
    first frame, D at the last: the ends of the flat parts that face the unit)."""
    top = float(n_unit_frames - 1)
    o = np.clip(np.asarray(frame, np.float64), 0.0, top)
    if w <= 0.0:
        return o
    d = top + w
    return np.where(
        o < 0.5 * w,
        np.sqrt(2.0 * w * o),
        np.where(o <= top - 0.5 * w, o + 0.5 * w, d - np.sqrt(2.0 * w * np.maximum(top - o, 0.0))),
    )


def unit_frames(offset: np.ndarray, elapsed: np.ndarray, rate: float, n_unit_frames: int, w: float) -> np.ndarray:
    """The unit frame each lock shows.

    offset: (..., K) int, each lock's matched frame; elapsed: (...) float shot frames
    since the key frame (negative before it); rate: unit frames per shot frame; w: the
    corners' width (``ease_width``).
    returns: (..., K) float64 in [0, F-1], exactly ``offset`` where ``elapsed`` is 0
    """
    offset = np.asarray(offset)
    elapsed = np.asarray(elapsed, np.float64)[..., None]
    v0 = eased_clamp_inverse(offset, n_unit_frames, w)  # w 0: the offset, and psi the clamp
    x = eased_clamp(v0 + rate * elapsed, n_unit_frames, w)
    return np.where(elapsed == 0.0, offset.astype(np.float64), x)  # the key frame: the matched frame, exactly


def played_out(offset: np.ndarray, rate: float, n_unit_frames: int, w: float) -> np.ndarray:
    """Shot frames from the key frame until each lock's clock reaches the unit's last
    frame: (..., K) float64 (0 for a lock matched on its last frame)."""
    return (n_unit_frames - 1 + w - eased_clamp_inverse(offset, n_unit_frames, w)) / rate
