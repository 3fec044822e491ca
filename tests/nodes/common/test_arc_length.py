"""common.arc_length: drawn strokes resampled at equal arc length."""

import numpy as np

from hairgraph_nodes.common.arc_length import resample_polyline


def test_resample_equal_arc_length():
    p = resample_polyline(np.array([[0, 0], [0, 0], [10, 0], [10, 30]]), 4)  # duplicate point allowed
    assert p.shape == (5, 2)
    assert np.allclose(np.linalg.norm(np.diff(p, axis=0), axis=1), 10.0)
    assert np.allclose(p[0], [0, 0]) and np.allclose(p[-1], [10, 30])
