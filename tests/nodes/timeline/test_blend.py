"""timeline._blend: paper Eq. 4 by hand, angle-space blending that keeps lengths and ends."""

import numpy as np

from hairgraph_nodes.timeline._blend import blend_poses, transition_s


def test_eq4_hand_computed():
    for c in (0.01, 1.0, 100.0):
        assert np.isclose(transition_s(0.0, c), 0.0)
        assert np.isclose(transition_s(1.0, c), 1.0)
        assert np.isclose(transition_s(0.5, c), 0.5)
    # c = 1, t = 3/4: (1 + 2 * 0.5 / 1.5) / 2 = 5/6
    assert np.isclose(transition_s(0.75, 1.0), 5.0 / 6.0)
    t = np.linspace(0, 1, 101)
    assert np.abs(transition_s(t, 1e4) - t).max() < 1e-3  # large c: linear
    step = transition_s(t, 1e-4)
    assert np.abs(step[t < 0.45]).max() < 1e-2 and np.abs(step[t > 0.55] - 1).max() < 1e-2  # small c: a step
    assert np.all(np.diff(transition_s(t, 0.3)) >= 0)


def test_blend_keeps_lengths_and_ends():
    rng = np.random.default_rng(1)
    lengths = rng.uniform(0.005, 0.02, 6)

    def pose(seed):
        d = np.random.default_rng(seed).normal(size=(6, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.concatenate([[[0, 0, 0]], np.cumsum(d * lengths[:, None], 0)])

    a, b = pose(2), pose(3)
    ba = np.stack([a - 0.001, a + 0.001], 1)
    bb = np.stack([b - 0.001, b + 0.001], 1)
    for w in (0.0, 0.3, 0.5, 1.0):
        p, bnd = blend_poses(a, b, ba, bb, np.array(w))
        assert np.allclose(np.linalg.norm(np.diff(p, axis=0), axis=1), lengths, rtol=1e-12)
        assert bnd.shape == (7, 2, 3)
    assert np.allclose(blend_poses(a, b, ba, bb, np.array(0.0))[0], a)
    assert np.allclose(blend_poses(a, b, ba, bb, np.array(1.0))[0], b)
