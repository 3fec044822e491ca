"""mesh.load_head: built-in heads, files in other units and axes, bad files."""

import numpy as np
import pytest
import trimesh

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.mesh._surface import closest_points, winding_numbers
from hairgraph_nodes.mesh.load_head import LoadHead

NT = LoadHead.__hairgraph_node__


def load(tmp_path, **params):
    return LoadHead().compute(**{**NT.default_params(), **params}, ctx=EvalContext("head", base_dir=tmp_path))["head"]


@pytest.mark.parametrize("name", ["builtin:head", "builtin:head2"])
def test_builtin_heads(tmp_path, name):
    head = load(tmp_path, path=name)
    assert head.vertices.dtype == np.float64 and head.vertices.shape[1] == 3
    assert head.faces.dtype == np.int64 and head.faces.shape[1] == 3
    assert np.isfinite(head.vertices).all()
    mesh = head.to_trimesh()
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    ext = np.ptp(head.vertices, axis=0)
    assert 0.18 <= ext[1] <= 0.25  # height, metres
    assert np.abs(head.vertices.mean(axis=0)).max() < 0.02  # origin near the centre
    assert head.name == name


def test_builtin_heads_differ(tmp_path):
    a, b = load(tmp_path, path="builtin:head"), load(tmp_path, path="builtin:head2")
    ea, eb = np.ptp(a.vertices, axis=0), np.ptp(b.vertices, axis=0)
    assert eb[0] / eb[1] > ea[0] / ea[1] + 0.15  # the second head is clearly wider


def _zup_cm_box():
    # A box 10 x 20 x 40 cm with its long side on z (up in the file).
    return trimesh.creation.box(extents=(10.0, 20.0, 40.0))


@pytest.mark.parametrize("ext", ["obj", "ply", "stl"])
def test_units_and_up_axis(tmp_path, ext):
    mesh = _zup_cm_box()
    mesh.apply_translation([0.0, 0.0, 5.0])
    mesh.export(tmp_path / f"box.{ext}")
    head = load(tmp_path, path=f"box.{ext}", unit="cm", up_axis="z")
    np.testing.assert_allclose(np.ptp(head.vertices, axis=0), [0.1, 0.4, 0.2], atol=1e-9)
    # z up: (x, y, z) -> (x, z, -y), so the file's +5 cm along z is +0.05 m along y.
    np.testing.assert_allclose(head.vertices.mean(axis=0), [0.0, 0.05, 0.0], atol=1e-9)
    assert head.to_trimesh().volume > 0
    centred = load(tmp_path, path=f"box.{ext}", unit="cm", up_axis="z", recenter=True)
    np.testing.assert_allclose(centred.vertices.min(axis=0) + centred.vertices.max(axis=0), 0.0, atol=1e-12)


def test_front_axis_and_inverted_mesh(tmp_path):
    mesh = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    mesh.invert()
    mesh.export(tmp_path / "inv.ply")
    head = load(tmp_path, path="inv.ply", front_axis="+x")
    np.testing.assert_allclose(np.ptp(head.vertices, axis=0), [0.3, 0.2, 0.1], atol=1e-9)
    assert head.to_trimesh().volume > 0  # turned outward


def test_glb_scene_is_concatenated(tmp_path):
    a = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    b = trimesh.creation.icosphere(radius=0.05)
    b.apply_translation([0.3, 0.0, 0.0])
    trimesh.Scene([a, b]).export(tmp_path / "scene.glb")
    head = load(tmp_path, path="scene.glb")
    assert len(head.vertices) == len(a.vertices) + len(b.vertices)


def test_fingerprint(tmp_path):
    node = LoadHead()
    ctx = EvalContext("head", base_dir=tmp_path)
    assert node.fingerprint({"path": "builtin:head"}, ctx)["builtin"] == "builtin:head"
    (tmp_path / "a.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    fp1 = node.fingerprint({"path": "a.obj"}, ctx)
    assert set(fp1) == {"size", "mtime_ns", "sha256"}
    (tmp_path / "a.obj").write_text("v 0 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\n")
    assert node.fingerprint({"path": "a.obj"}, ctx)["sha256"] != fp1["sha256"]
    assert node.fingerprint({"path": "nope.obj"}, ctx) == {"missing": "nope.obj"}


@pytest.mark.parametrize(
    "name, content, match",
    [
        ("missing.obj", None, "missing.obj: no such file"),
        ("head.xyz2", "1 2 3", "unknown mesh extension"),
        ("empty.obj", "# nothing\n", "empty.obj"),
        ("garbage.ply", "this is not a ply file\x00\x01", "garbage.ply"),
        ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "nan.obj"),
        ("builtin:nope", None, "no such built-in head"),
    ],
)
def test_bad_files(tmp_path, name, content, match):
    if content is not None:
        (tmp_path / name).write_text(content)
    with pytest.raises(NodeInputError, match=match):
        load(tmp_path, path=name)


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
