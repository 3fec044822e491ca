"""common.cameras: the checked pinhole camera's conventions (origin top left, v down)."""

import numpy as np

from hairgraph_nodes.common.cameras import make_camera


def test_pinhole_origin_top_left_v_down():
    cam = make_camera([0, 0, 1], [0, 0, 0], [0, 1, 0], 90.0, 200, 100)
    uv, z = cam.project(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]))
    assert np.allclose(uv[0], [100, 50]) and np.allclose(z, 1.0)
    assert uv[1, 0] > 100 and np.isclose(uv[1, 1], 50)  # +x is to the right
    assert uv[2, 1] < 50  # up is toward v = 0 (v grows downward)
    assert np.isclose(uv[2, 1], 50 - 0.1 * 50)  # focal = (h/2)/tan(45 deg) = 50 px
