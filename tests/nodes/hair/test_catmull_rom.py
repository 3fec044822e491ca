"""Catmull-Rom splines (nodes/hair/_catmull_rom.py) against hand-computed properties."""

import numpy as np

from hairgraph_nodes.hair._catmull_rom import catmull_rom, catmull_rom_dense, sample_at_fraction

# Control points where the uniform spline loops inside its middle segment (two close
# middle points between far outer ones) and the centripetal one does not.
CLASSIC = np.array([[0.0, 0.0], [1.0, 1.0], [1.1, 1.0], [2.1, 0.0]])


def _self_intersects(poly: np.ndarray) -> bool:
    """Does a 2D polyline (M, 2) cross itself (non-adjacent segments)?"""
    a, b = poly[:-1], poly[1:]
    n = len(a)
    for i in range(n):
        p, r = a[i], b[i] - a[i]
        q, s = a[i + 2 :], b[i + 2 :] - a[i + 2 :]
        den = r[0] * s[:, 1] - r[1] * s[:, 0]
        ok = np.abs(den) > 1e-15
        qp = q - p
        t = np.where(ok, (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / np.where(ok, den, 1), -1)
        u = np.where(ok, (qp[:, 0] * r[1] - qp[:, 1] * r[0]) / np.where(ok, den, 1), -1)
        if (ok & (t > 0) & (t < 1) & (u > 0) & (u < 1)).any():
            return True
    return False


def test_passes_through_control_points():
    rng = np.random.default_rng(1)
    pts = np.cumsum(rng.normal(size=(7, 3)), axis=0)
    for alpha in (0.0, 0.5, 1.0):
        got = catmull_rom(pts, np.arange(7.0), alpha)
        np.testing.assert_allclose(got, pts, atol=1e-12)


def test_uniform_matches_the_basis_matrix():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(4, 2))
    m = 0.5 * np.array([[0, 2, 0, 0], [-1, 0, 1, 0], [2, -5, 4, -1], [-1, 3, -3, 1]], dtype=float)
    u = np.linspace(0, 1, 11)
    basis = np.stack([np.ones_like(u), u, u**2, u**3], axis=1) @ m  # (11, 4)
    want = basis @ p
    # Segment 1 of the four points is the P1 -> P2 segment with neighbours P0 and P3.
    got = catmull_rom(p, 1.0 + u, alpha=0.0)
    np.testing.assert_allclose(got[:-1], want[:-1], atol=1e-12)
    np.testing.assert_allclose(got[-1], p[2], atol=1e-12)


def test_centripetal_has_no_loop_where_uniform_has_one():
    u = np.linspace(1.0, 2.0, 400)
    uniform = catmull_rom(CLASSIC, u, alpha=0.0)
    centripetal = catmull_rom(CLASSIC, u, alpha=0.5)
    assert _self_intersects(uniform)
    assert not _self_intersects(centripetal)


def test_centripetal_no_cusp_random_segments():
    rng = np.random.default_rng(3)
    for _ in range(50):
        p = rng.normal(size=(4, 2))
        curve = catmull_rom(p, np.linspace(1.0, 2.0, 300), alpha=0.5)
        assert not _self_intersects(curve)
        speed = np.linalg.norm(np.diff(curve, axis=0), axis=1)
        assert speed.min() > 1e-6 * speed.mean()  # no point where the curve stops (cusp)


def test_two_points_is_a_line_and_dense_ends():
    p = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    d = catmull_rom_dense(p, 16)
    assert d.shape == (17, 3)
    np.testing.assert_allclose(d, np.linspace(0, 1, 17)[:, None] * p[1], atol=1e-12)


def test_sample_at_fraction_equal_arcs():
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])
    got = sample_at_fraction(line, np.array([0.0, 0.25, 0.5, 1.0]))
    np.testing.assert_allclose(got, [[0, 0], [1, 0], [1, 1], [1, 3]], atol=1e-12)
