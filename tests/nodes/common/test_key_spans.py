"""common.key_spans: which key frames each shot frame is made from."""

import numpy as np

from hairgraph_nodes.common.key_spans import keys_shown, surrounding_keys
from hairgraph_nodes.timeline._blend import transition_s
from hairgraph_nodes.timeline.transition import shot_weights

KEYS = np.array([10, 32, 68, 104])


def test_a_frame_on_a_key_shows_that_key_and_one_between_keys_shows_both():
    def shown(*frames):
        return np.flatnonzero(keys_shown(KEYS, list(frames))).tolist()

    assert shown(0) == [0]  # before the first key: it holds
    assert shown(10) == [0] and shown(32) == [1]  # on a key: S(0) = 0, the next is not blended in
    assert shown(11) == [0, 1] and shown(31) == [0, 1] and shown(33) == [1, 2]
    assert shown(104) == [3] and shown(500) == [3]  # the last plays out and settles
    assert shown(0, 40, 110) == [0, 1, 2, 3] and shown() == []


def test_the_keys_shown_are_those_the_transition_gives_weight():
    """The transition's own weights: every key with a nonzero share in a frame is shown."""
    rng = np.random.default_rng(5)
    for c in (0.01, 1.0, 100.0):
        a, b, w = shot_weights(KEYS, 130, [c] * (len(KEYS) - 1))
        for _ in range(20):
            frames = np.sort(rng.choice(130, size=rng.integers(1, 6), replace=False))
            used = set(a[frames].tolist()) | set(b[frames][w[frames] > 0].tolist())
            assert set(np.flatnonzero(keys_shown(KEYS, frames)).tolist()) >= used
            assert set(np.flatnonzero(keys_shown(KEYS, frames)).tolist()) <= set(a[frames]) | set(b[frames])
    assert transition_s(0.0, 1.0) == 0.0  # why a frame on a key needs no other


def test_surrounding_keys_of_a_single_key():
    a, b, inside = surrounding_keys(np.array([5]), np.arange(8))
    assert a.tolist() == b.tolist() == [0] * 8 and not inside.any()
