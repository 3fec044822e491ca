"""render.thickness: closed, outward-wound, non-degenerate lock meshes for every lock and frame."""

import numpy as np
import pytest

from hairgraph import NodeInputError
from hairgraph.types.render import ThicknessMeshes
from hairgraph_nodes.common.demo_shot import demo_animation, demo_model
from hairgraph_nodes.render._thickness import lock_meshes, ring_topology
from hairgraph_nodes.render.thickness import Thickness

NT = Thickness.__hairgraph_node__


@pytest.fixture(scope="module")
def anim():
    _, model = demo_model()
    return demo_animation(model, 24, amplitude=0.6)


@pytest.fixture(scope="module")
def meshes(anim):
    return Thickness().compute(anim, **NT.default_params())["meshes"]


def signed_volumes(v, f):
    """(..., V, 3) vertices, (F, 3) faces -> (...,) signed volumes (divergence theorem)."""
    a, b, c = v[..., f[:, 0], :], v[..., f[:, 1], :], v[..., f[:, 2], :]
    return (a * np.cross(b, c)).sum(axis=(-1, -2)) / 6.0


def test_shapes_and_dtypes(meshes, anim):
    t, k, n = anim.points.shape[:3]
    sides = NT.default_params()["sides"]
    assert isinstance(meshes, ThicknessMeshes)
    assert meshes.vertices.shape == (t, k, (n - 1) * sides + 2, 3) and meshes.vertices.dtype == np.float32
    assert meshes.normals.shape == meshes.vertices.shape and meshes.normals.dtype == np.float32
    assert meshes.faces.shape == (2 * sides * (n - 1), 3) and meshes.faces.dtype == np.int32
    assert meshes.lock_ids == anim.lock_ids and np.isfinite(meshes.vertices).all()


def test_closed_and_consistently_wound(meshes):
    # One topology for all: check it once with trimesh, then every lock and frame numerically.
    tm = meshes.to_trimesh(0, 0)
    assert tm.is_watertight and tm.is_winding_consistent
    edges = np.sort(np.concatenate([meshes.faces[:, [0, 1]], meshes.faces[:, [1, 2]], meshes.faces[:, [2, 0]]]), 1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()  # every edge shared by exactly two faces
    v = meshes.vertices.astype(np.float64)
    vol = signed_volumes(v, meshes.faces)
    assert (vol > 0).all(), "some lock is wound inside out"
    for t, k in [(0, 0), (11, 15), (23, 30)]:
        assert meshes.to_trimesh(t, k).volume > 0


def test_no_degenerate_triangles(meshes):
    v = meshes.vertices.astype(np.float64)
    f = meshes.faces
    cross = np.cross(v[:, :, f[:, 1]] - v[:, :, f[:, 0]], v[:, :, f[:, 2]] - v[:, :, f[:, 0]])
    area = 0.5 * np.linalg.norm(cross, axis=-1)  # (T, K, F)
    assert area.min() > 1e-10, area.min()


def test_normals_point_outward(meshes):
    v = meshes.vertices.astype(np.float64)
    f = meshes.faces
    fn = np.cross(v[:, :, f[:, 1]] - v[:, :, f[:, 0]], v[:, :, f[:, 2]] - v[:, :, f[:, 0]])
    vn = meshes.normals[:, :, f[:, 0]]
    assert np.allclose(np.linalg.norm(meshes.normals, axis=-1), 1.0, atol=1e-5)
    assert ((fn * vn).sum(-1) > 0).mean() > 0.95


def test_thickness_follows_the_paper(anim):
    """Half depth = thickness * scale at the root, * tip_ratio toward the tip, along
    (centre->right) x (root->tip)."""
    v, _, _ = lock_meshes(anim.boundary[:1], anim.points[:1], anim.thickness, scale=2.0, tip_ratio=0.5, sides=4)
    b = anim.boundary[0].astype(np.float64)
    centre = b[:, :, :, :].mean(axis=2)
    # Ring vertex 1 (angle 90 degrees) is the centre plus the depth axis times the half depth.
    depth = v[0, :, 1].astype(np.float64) - centre[:, 0]
    assert np.allclose(np.linalg.norm(depth, axis=-1), 2.0 * anim.thickness, rtol=1e-3)
    along = b[:, 1].mean(axis=1) - b[:, 0].mean(axis=1)
    across = b[:, 0, 1] - centre[:, 0]
    expect = np.cross(across, along)
    cos = (expect * depth).sum(-1) / np.linalg.norm(expect, axis=-1) / np.linalg.norm(depth, axis=-1)
    assert (cos > 0.9).all()


def test_zero_width_and_zero_thickness_stay_closed(anim):
    b = anim.boundary[:2].copy()
    b[..., 1, :] = b[..., 0, :]  # no width anywhere
    v, _, f = lock_meshes(b, anim.points[:2], np.zeros(b.shape[1]), sides=6)
    vol = signed_volumes(v.astype(np.float64), f)
    assert np.isfinite(v).all() and (vol > 0).all()
    area = 0.5 * np.linalg.norm(
        np.cross(v[:, :, f[:, 1]] - v[:, :, f[:, 0]], v[:, :, f[:, 2]] - v[:, :, f[:, 0]]), axis=-1
    )
    assert area.min() > 1e-12


def test_topology_counts():
    f = ring_topology(5, 7)
    assert f.shape == (2 * 7 * 5, 3) and f.max() == 5 * 7 + 1


def test_refuses_bad_animation(anim):
    import dataclasses

    bad = dataclasses.replace(anim, boundary=anim.boundary[:, :, :, :1])
    with pytest.raises(NodeInputError, match="boundary"):
        Thickness().compute(bad, **NT.default_params())
    nan = anim.boundary.copy()
    nan[0, 0, 0, 0, 0] = np.nan
    with pytest.raises(NodeInputError, match="non-finite"):
        Thickness().compute(dataclasses.replace(anim, boundary=nan), **NT.default_params())


def test_travels_through_the_cache_codec(meshes):
    from hairgraph.data import decode, encode

    back = decode(encode(meshes))
    assert isinstance(back, ThicknessMeshes) and back.lock_ids == meshes.lock_ids
    assert np.array_equal(back.vertices, meshes.vertices) and np.array_equal(back.faces, meshes.faces)
