"""common.surface_queries: closest points, smooth normals and winding numbers against brute force."""

from __future__ import annotations

import numpy as np
import trimesh

from hairgraph_nodes.common.surface_queries import closest_points, smooth_normals_at, vertex_normals, winding_numbers
from hairgraph_nodes.mesh.load_head import ASSETS


def test_closest_points_match_trimesh_brute_force_on_the_head():
    mesh = trimesh.load(str(ASSETS / "head.ply"), force="mesh", process=False)
    v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    rng = np.random.default_rng(0)
    # near the scalp, where lock roots are: millimetres off, many near-ties between triangles
    pts = v[rng.integers(0, len(v), 300)] + rng.normal(size=(300, 3)) * 0.003
    q, d, face, bary = closest_points(v, f, pts)
    ref_q, ref_d, _ = trimesh.proximity.closest_point_naive(mesh, pts)
    np.testing.assert_allclose(d, ref_d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q - pts, axis=1), d, atol=1e-15)
    # the barycentrics rebuild the point on its face, inside it
    np.testing.assert_allclose(np.einsum("pk,pkj->pj", bary, v[f[face]]), q, atol=1e-12)
    assert bary.min() > -1e-9 and np.allclose(bary.sum(axis=1), 1.0)
    assert closest_points(v, f, np.zeros((0, 3)))[0].shape == (0, 3)


def test_smooth_normals_point_out_of_a_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces, np.int64)
    vn = vertex_normals(v, f)
    np.testing.assert_allclose(np.linalg.norm(vn, axis=1), 1.0)
    assert np.all((vn * v / 0.1).sum(axis=1) > np.cos(np.radians(0.5)))  # radial, to the facets' unevenness
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(50, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    q, _, face, bary = closest_points(v, f, 0.12 * dirs)
    n = smooth_normals_at(v, f, face, bary)
    assert np.all((n * dirs).sum(axis=1) > np.cos(np.radians(2.0)))  # within the facets' 2 degrees


def test_surface_queries_on_a_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64)
    pts = np.array([[0.0, 0.0, 2.0], [0.3, 0.2, 0.1], [0.0, -1.5, 0.0], [0.5, 0.5, 0.5]])
    q, d, face, bary = closest_points(v, f, pts)
    # Brute force against many points on the triangles.
    w = np.random.default_rng(0).dirichlet([1, 1, 1], size=400)
    dense = np.einsum("sk,tkd->tsd", w, v[f]).reshape(-1, 3)
    brute = np.linalg.norm(dense[None] - pts[:, None], axis=2).min(axis=1)
    assert (d <= brute + 1e-12).all() and (brute - d < 0.01).all()
    np.testing.assert_allclose(np.einsum("pk,pkd->pd", bary, v[f[face]]), q, atol=1e-12)
    wn = winding_numbers(v, f, pts)
    np.testing.assert_allclose(wn, [0, 1, 0, 1], atol=1e-6)
