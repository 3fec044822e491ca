"""match.project: the database projected into the key cameras."""

import numpy as np

from tests.support.match_scenes import CAM


def test_projection_shapes(setup):
    db, sk, proj, _ = setup
    assert proj.uv.shape == (2, 60, 5, 6, 17, 2) and proj.uv.dtype == np.float32
    assert proj.codes.shape == (2, 6, 16, 300) and proj.codes.dtype == np.uint16
    assert proj.behind.tolist() == [0, 0]
    uv, _ = CAM.project(np.asarray(db.points[7, 2, 3], np.float64))
    assert np.allclose(proj.uv[0, 7, 2, 3], uv, atol=1e-3)
