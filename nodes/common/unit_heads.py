"""Which head each lock of a key frame's unit rides on: the one rule deform.rbf and
timeline.transition share.

A key frame's locks may match different frames of their units (per-lock matching), but
the shot shows one head. Its motion over the key's unit is the lead sketched lock's
unit's head, on the clock of lock 0 (the transition's: at lock 0's unit frame j the shot
shows the lead's unit frame j - offset_0 + offset_lead). Lock k's unit frame f plays at
the shot time of lock 0's frame f - offset_k + offset_0, so it rides on the head of that
frame (clipped to the unit's frames, as the transition clips its samples). With every
lock at one offset (joint matching) each frame f rides on the head of frame f.

The transition eases each lock's clock into and out of its unit's ends (its
``ease_frames``; ``timeline._clock``), at each lock's own ends: where the offsets differ,
a lock near its end then shows its frames a little apart in time from lock 0's clock,
which the head follows. The transition samples each lock relative to the head its
frames ride on here, so its root stays on the scalp all the same.
"""

from __future__ import annotations

import numpy as np


def shot_head_track(lead_head: np.ndarray, offsets: np.ndarray, lead: int) -> np.ndarray:
    """The shot's head over a key's unit, on lock 0's clock.

    lead_head: (F, 4, 4) float, the lead lock's unit's head per unit frame; offsets: (K,)
    int, each lock's matched frame; lead: the lead lock's index.
    returns: (F, 4, 4) float64
    """
    F = len(lead_head)
    j = np.clip(np.arange(F) - int(offsets[0]) + int(offsets[lead]), 0, F - 1)
    return np.asarray(lead_head, np.float64)[j]


def attached_heads(track: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The head each lock's unit frame rides on.

    track: (F, 4, 4) float, ``shot_head_track``; offsets: (K,) int, each lock's matched
    frame.
    returns: (K, F, 4, 4) float64, lock k's frame f on track[f - offsets[k] + offsets[0]]
    """
    F = len(track)
    offsets = np.asarray(offsets, np.int64)
    j = np.clip(np.arange(F)[None, :] - offsets[:, None] + offsets[0], 0, F - 1)
    return np.asarray(track, np.float64)[j]
