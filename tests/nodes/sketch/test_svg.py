"""sketch._svg: SVG path data to points, every command, arcs on their ellipses."""

import numpy as np

from hairgraph_nodes.sketch._svg import CURVE_SAMPLES, parse_path


def test_svg_path_commands():
    p = parse_path("m 0 0 l 10 0 h 5 v 5 Q 20 10 25 5 z")
    assert np.allclose(p[0], [0, 0]) and np.allclose(p[1], [10, 0]) and np.allclose(p[2], [15, 0])
    assert np.allclose(p[-1], [0, 0])


def test_svg_arc_path_loads_on_its_ellipse():
    # a half circle of radius 50 about (100, 100) from its top to its bottom, clockwise (sweep 1):
    # through (150, 100); then a relative arc of a 2:1 ellipse rotated 90 degrees back up
    p = parse_path("M 100 50 A 50 50 0 0 1 100 150 a 40 20 90 0 1 0 -80")
    first = p[: CURVE_SAMPLES + 1]
    assert np.allclose(first[0], [100, 50]) and np.allclose(first[-1], [100, 150])
    assert np.allclose(np.linalg.norm(first - [100, 100], axis=1), 50.0)
    assert np.all(first[:, 0] >= 100 - 1e-9) and np.isclose(first[:, 0].max(), 150, atol=0.5)
    second = p[CURVE_SAMPLES + 1 :]
    assert len(second) == CURVE_SAMPLES and np.allclose(second[-1], [100, 70])
    # the ellipse's major axis (40) lies along y after the 90 degree rotation: centre (100, 110)
    rel = second - [100, 110]
    assert np.allclose((rel[:, 0] / 20) ** 2 + (rel[:, 1] / 40) ** 2, 1.0)
    # zero radii: the straight line the SVG spec makes of it
    assert np.allclose(parse_path("M 0 0 A 0 5 0 0 1 10 0"), [[0, 0], [10, 0]])
