"""timeline._clock: the unit's clock, its holds eased by parabolas."""

import numpy as np
import pytest

from hairgraph_nodes.timeline._clock import (
    ease_width,
    eased_clamp,
    eased_clamp_inverse,
    played_out,
    unit_frames,
)

F = 5


@pytest.mark.parametrize("w", [0.5, 1.2, 4.0])
def test_the_eased_clamp_is_smooth_monotone_and_clamps(w):
    v = np.linspace(-3.0, F + w + 3.0, 20001)
    x = eased_clamp(v, F, w)
    assert x.min() == 0.0 and x.max() == F - 1
    assert np.all(np.diff(x) >= 0.0)
    slope = np.diff(x) / np.diff(v)
    assert slope.max() <= 1.0 + 1e-9
    # continuous slope: no step between neighbouring samples, whatever the corner
    assert np.abs(np.diff(slope)).max() < 2.0 * (v[1] - v[0]) / w
    assert np.all(x[v <= 0.0] == 0.0) and np.all(x[v >= F - 1 + w] == F - 1)


@pytest.mark.parametrize("w", [0.5, 1.2, 4.0])
def test_the_inverse_finds_each_unit_frame_and_faces_the_unit_at_the_ends(w):
    frames = np.array([0.0, 0.2, 1.0, 2.0, 2.5, 3.0, 3.9, 4.0])
    assert np.allclose(eased_clamp(eased_clamp_inverse(frames, F, w), F, w), frames, atol=1e-12)
    assert eased_clamp_inverse(0.0, F, w) == 0.0 and eased_clamp_inverse(F - 1.0, F, w) == F - 1 + w


def test_no_ease_is_the_clamp_bit_for_bit():
    offset = np.array([[0, 2, 4]])
    elapsed = np.arange(-7, 8)
    want = np.clip(offset + 0.3 * elapsed[:, None], 0, F - 1)
    assert np.array_equal(unit_frames(offset, elapsed, 0.3, F, 0.0), want)
    assert np.array_equal(played_out(offset, 0.3, F, 0.0), (F - 1 - offset) / 0.3)
    assert ease_width(4.0 * 0.3, F) == pytest.approx(1.2) and ease_width(10.0, F) == F - 1 and ease_width(-1, F) == 0


@pytest.mark.parametrize("rate, ease", [(1.0, 2.0), (0.3, 4.0), (0.5, 8.0)])
def test_the_clock_keeps_the_key_reaches_the_end_and_changes_speed_gently(rate, ease):
    w = ease_width(ease * rate, F)
    offset = np.array([0, 1, 2, 3, 4])
    elapsed = np.arange(-60, 61)
    x = unit_frames(offset, elapsed, rate, F, w)  # (T, K)
    assert np.array_equal(x[elapsed == 0][0], offset)  # the key frame shows the matched frame exactly
    assert np.all(np.diff(x, axis=0) >= 0.0) and np.diff(x, axis=0).max() <= rate + 1e-12
    # the speed grows or falls by at most rate^2 / w = rate / ease unit frames a frame, a frame
    assert np.abs(np.diff(x, 2, axis=0)).max() <= rate * rate / w + 1e-9
    done = played_out(offset, rate, F, w)
    for k in range(len(offset)):
        assert np.all(x[elapsed >= np.ceil(done[k]), k] == F - 1)
        assert np.all(x[elapsed < done[k] - 1e-9, k] < F - 1)
