"""Which key frames each shot frame is made from: the spans between consecutive keys.

This module owns the rule timeline.transition blends by (a shot frame shows the key at
or before it, blended, strictly between two keys, into the next one; before the first
key the first, after the last the last) in one place, so that a node upstream of the
transition (deform.rbf) can make, for a request of some shot frames, only the key frames
those frames show, and the two never disagree.
"""

from __future__ import annotations

import numpy as np


def surrounding_keys(key_frames: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each shot frame, the key it plays from and the key it is blended into.

    key_frames: (M,) int, ascending, M >= 1; t: (N,) int shot frames
    returns: a (N,) int64 key index at or before t (the first before the first key),
        b (N,) int64 the key after a where t lies inside [key_frames[0], key_frames[-1])
        (else a), inside (N,) bool (where b is the next key)
    """
    kf = np.asarray(key_frames, np.int64)
    t = np.asarray(t, np.int64)
    M = len(kf)
    a = np.clip(np.searchsorted(kf, t, side="right") - 1, 0, M - 1)
    b = np.minimum(a + 1, M - 1)
    inside = (t >= kf[0]) & (t < kf[-1]) & (b > a)
    return a, np.where(inside, b, a), inside


def keys_shown(key_frames: np.ndarray, frames) -> np.ndarray:
    """(M,) bool: the keys that shot frames ``frames`` ((N,) int) are made from.

    A frame on a key shows that key alone (its blend weight, S(0), is 0); one between
    two keys shows both; the settling after the last key starts from the last.
    """
    kf = np.asarray(key_frames, np.int64)
    t = np.asarray(frames, np.int64).reshape(-1)
    shown = np.zeros(len(kf), bool)
    if not len(kf) or not len(t):
        return shown
    a, b, inside = surrounding_keys(kf, t)
    shown[a] = True
    shown[b[inside & (t > kf[a])]] = True
    return shown
