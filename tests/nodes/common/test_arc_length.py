"""common.arc_length: drawn strokes resampled at equal arc length."""

import numpy as np

from hairgraph_nodes.common.arc_length import resample_polyline


def test_resample_equal_arc_length():
    p = resample_polyline(np.array([[0, 0], [0, 0], [10, 0], [10, 30]]), 4)  # duplicate point allowed
    assert p.shape == (5, 2)
    assert np.allclose(np.linalg.norm(np.diff(p, axis=0), axis=1), 10.0)
    assert np.allclose(p[0], [0, 0]) and np.allclose(p[-1], [10, 30])


def test_resample_equal_arc_is_interpolation_at_equal_arc_length_over_any_leading_axes():
    from hairgraph_nodes.common.arc_length import resample_equal_arc

    rng = np.random.default_rng(3)
    uv = rng.normal(0.0, 40.0, (3, 4, 9, 2))
    uv[0, 1, 4] = uv[0, 1, 3]  # a zero-length segment
    uv[2, 2] = 5.0  # a polyline of one repeated point
    out = resample_equal_arc(uv)
    assert out.shape == uv.shape
    for idx in np.ndindex(uv.shape[:2]):
        p = uv[idx]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        t = np.linspace(0.0, s[-1], len(p))
        ref = np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)
        assert np.allclose(out[idx], ref, atol=1e-9), idx
    assert np.array_equal(resample_equal_arc(uv[1, 3]), out[1, 3])  # one polyline alone, the same bits


def test_a_database_sized_batch_resamples_to_the_bits_of_a_few_locks():
    """Large batches count the segments point by point (no (N, Q, P) temporary), small
    ones in one call: the same counts, so the same bits either way."""
    from hairgraph_nodes.common.arc_length import LOOP_ABOVE, resample_equal_arc

    rng = np.random.default_rng(8)
    uv = np.cumsum(rng.normal(0.0, 5.0, (600, 17, 2)), axis=1).astype(np.float32)
    uv[5, 3] = uv[5, 2]  # a zero-length segment
    assert uv.shape[0] * 17 * 17 > LOOP_ABOVE > 4 * 17 * 17
    whole = resample_equal_arc(uv)
    for i in range(0, 600, 4):
        assert np.array_equal(resample_equal_arc(uv[i : i + 4]), whole[i : i + 4]), i
