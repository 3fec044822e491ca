"""hair.build_strands: the sparse hair model from the built-in and hand-written layouts."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hairgraph import EvalContext, NodeInputError
from hairgraph.types import HairModel
from hairgraph_nodes.hair._catmull_rom import catmull_rom_dense
from hairgraph_nodes.hair._layout import LAYOUTS
from hairgraph_nodes.hair.build_strands import BuildStrands
from hairgraph_nodes.mesh._surface import closest_points, winding_numbers
from hairgraph_nodes.mesh.load_head import LoadHead

NT = BuildStrands.__hairgraph_node__


@pytest.fixture(scope="module")
def heads():
    ctx = EvalContext("head")
    p = LoadHead.__hairgraph_node__.default_params()
    return {n: LoadHead().compute(**{**p, "path": n}, ctx=ctx)["head"] for n in ("builtin:head", "builtin:head2")}


def build(head, tmp_path=None, **params):
    ctx = EvalContext("hair", base_dir=tmp_path)
    return BuildStrands().compute(head, **{**NT.default_params(), **params}, ctx=ctx)["model"]


@pytest.fixture(scope="module")
def model(heads):
    return build(heads["builtin:head"])


def frames_of(m: HairModel) -> np.ndarray:
    k, l_n = m.link_lengths.shape
    return Rotation.from_quat(m.link_rotations.reshape(-1, 4)).as_matrix().reshape(k, l_n, 3, 3)


def test_shapes_and_dtypes(model):
    k, l_n = model.n_locks, model.n_links
    assert 20 <= k <= 40 and l_n == 16
    assert len(model.lock_ids) == len(set(model.lock_ids)) == k and len(model.groups) == k
    assert {"bangs", "side", "back"} <= set(model.groups)
    shapes = {
        "rest_points": (k, l_n + 1, 3),
        "link_rotations": (k, l_n, 4),
        "link_lengths": (k, l_n),
        "masses": (k, l_n),
        "inertias": (k, l_n, 3),
        "stiffness": (k, l_n),
        "damping": (k, l_n),
        "boundary_offsets": (k, l_n + 1, 2, 3),
        "root_normals": (k, 3),
        "thickness": (k,),
    }
    for name, shape in shapes.items():
        arr = getattr(model, name)
        assert arr.shape == shape, name
        assert arr.dtype == np.float64, name
        assert np.isfinite(arr).all(), name
    assert isinstance(model.boundary_stiffness, float) and isinstance(model.boundary_damping, float)
    assert (model.link_lengths > 0).all() and (model.thickness > 0).all()
    assert (3e-5 <= model.masses).all() and (model.masses <= 1e-3).all()
    assert 1e-4 <= np.median(model.masses) <= 1e-3  # short locks (the ahoge) are lighter
    ixx, iyy, izz = np.moveaxis(model.inertias, 2, 0)
    r, m, length = NT.params["lock_radius"].default, model.masses, model.link_lengths
    np.testing.assert_allclose(ixx, m * (3 * r**2 + length**2) / 12)  # solid cylinder about its COM
    np.testing.assert_allclose(izz, ixx)
    np.testing.assert_allclose(iyy, 0.5 * m * r**2)
    assert (np.diff(model.stiffness, axis=1) < 0).all()  # softer towards the tip


def test_equal_link_lengths(model):
    rel = np.abs(model.link_lengths / model.link_lengths[:, :1] - 1.0)
    assert rel.max() < 1e-9
    seg = np.linalg.norm(np.diff(model.rest_points, axis=1), axis=2)
    np.testing.assert_allclose(seg, model.link_lengths, rtol=1e-12)


def test_roots_on_surface_and_points_outside(model, heads):
    head = heads["builtin:head"]
    _, d, _, _ = closest_points(head.vertices, head.faces, model.rest_points[:, 0])
    assert d.max() < 1e-3
    wn = winding_numbers(head.vertices, head.faces, model.rest_points[:, 1:].reshape(-1, 3))
    assert (wn < 0.5).all(), "rest centerline points inside the head"
    np.testing.assert_allclose(np.linalg.norm(model.root_normals, axis=1), 1.0, atol=1e-12)
    # Normals point out of the head: away from its centre, roughly.
    out = model.rest_points[:, 0] / np.linalg.norm(model.rest_points[:, 0], axis=1, keepdims=True)
    assert ((model.root_normals * out).sum(1) > 0.5).all()


def test_tip_reaches_the_spline_end(model):
    doc = json.loads((LAYOUTS / "default.json").read_text())
    tips = np.array([lk["centerline"][-1] for lk in doc["locks"]])
    assert np.linalg.norm(model.rest_points[:, -1] - tips, axis=1).max() < 1e-6


def test_frames(model):
    q = model.link_rotations
    np.testing.assert_allclose(np.linalg.norm(q, axis=2), 1.0, atol=1e-12)
    r = frames_of(model)
    d = np.diff(model.rest_points, axis=1) / model.link_lengths[..., None]
    np.testing.assert_allclose(r @ np.array([0.0, -1.0, 0.0]), d, atol=1e-9)
    x = r[..., :, 0]
    assert ((x[:, 1:] * x[:, :-1]).sum(axis=2) > 0).all(), "a frame flips"
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-9)


def test_boundary_offsets_reproduce_the_boundary_lines(model):
    doc = json.loads((LAYOUTS / "default.json").read_text())
    r = frames_of(model)
    l_n = model.n_links
    fidx = np.minimum(np.arange(l_n + 1), l_n - 1)
    world = model.rest_points[:, :, None, :] + np.einsum("kjab,kjsb->kjsa", r[:, fidx], model.boundary_offsets)
    for k, lk in enumerate(doc["locks"]):
        for side, key in enumerate(("left", "right")):
            ctrl = np.asarray(lk[key])
            dense = catmull_rom_dense(ctrl, 256)
            dist = np.linalg.norm(world[k, :, side, None, :] - dense[None], axis=2).min(axis=1)
            assert dist.max() < 2e-4, (lk["id"], key)
            np.testing.assert_allclose(world[k, 0, side], ctrl[0], atol=1e-9)
            np.testing.assert_allclose(world[k, -1, side], ctrl[-1], atol=1e-5)


def test_second_layout_on_second_head(heads):
    head = heads["builtin:head2"]
    m = build(head, layout="builtin:second", links=8)
    assert 16 <= m.n_locks <= 24 and m.n_links == 8
    _, d, _, _ = closest_points(head.vertices, head.faces, m.rest_points[:, 0])
    assert d.max() < 1e-3
    wn = winding_numbers(head.vertices, head.faces, m.rest_points[:, 1:].reshape(-1, 3))
    assert (wn < 0.5).all()


def test_params_scale_the_model(heads, model):
    m = build(
        heads["builtin:head"], links=32, density=0.04, thickness_scale=2.0, stiffness=0.1, stiffness_tip_ratio=1.0
    )
    assert m.n_links == 32
    np.testing.assert_allclose(m.masses, 0.04 * m.link_lengths)
    np.testing.assert_allclose(m.thickness, 2.0 * model.thickness)
    np.testing.assert_allclose(m.stiffness, 0.1)
    # The same curve, finer: lock lengths agree.
    np.testing.assert_allclose(m.link_lengths.sum(1), model.link_lengths.sum(1), rtol=1e-2)


def _lock(lock_id="a", root=(0.0, 0.105, 0.0), **extra):
    x, y, z = root
    lk = {
        "id": lock_id,
        "group": "top",
        "root": [x, y, z],
        "centerline": [[x, y, z], [x, y + 0.02, z + 0.01], [x, y + 0.03, z + 0.04]],
        "left": [[x + 0.01, y, z], [x + 0.005, y + 0.03, z + 0.04]],
        "right": [[x - 0.01, y, z], [x - 0.005, y + 0.03, z + 0.04]],
    }
    lk.update(extra)
    return lk


def _write(tmp_path, doc, name="lay.json"):
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return name


def test_user_layout(tmp_path, heads):
    name = _write(tmp_path, {"format": "hglayout", "version": 1, "locks": [_lock(), _lock("b", (0.02, 0.1, 0.0))]})
    m = build(heads["builtin:head"], tmp_path, layout=name, links=4)
    assert m.lock_ids == ("a", "b") and m.rest_points.shape == (2, 5, 3)
    fp = BuildStrands().fingerprint({"layout": name}, EvalContext("hair", base_dir=tmp_path))
    assert "sha256" in fp


@pytest.mark.parametrize(
    "doc, match",
    [
        ("{not json", "not a valid layout JSON"),
        ({"format": "hgsketch", "version": 1, "locks": []}, "not a lock layout"),
        ({"format": "hglayout", "version": 2, "locks": [_lock()]}, "version 2"),
        ({"format": "hglayout", "version": 1, "locks": []}, "non-empty list"),
        ({"format": "hglayout", "version": 1, "locks": [_lock(centerline=[[0, 0.1, 0]])]}, "at least 2 control points"),
        ({"format": "hglayout", "version": 1, "locks": [_lock(), _lock()]}, "duplicate lock id"),
        ({"format": "hglayout", "version": 1, "locks": [_lock(left=[[0, 0, "x"], [0, 1, 0]])]}, "not a number"),
        ({"format": "hglayout", "version": 1, "locks": [_lock(root=(0.0, 0.3, 0.0))]}, r"'root' is 19\d\.\d mm from"),
        ({"format": "hglayout", "version": 1, "locks": [_lock(thickness=-1)]}, "thickness"),
    ],
)
def test_bad_layouts(tmp_path, heads, doc, match):
    name = _write(tmp_path, doc)
    with pytest.raises(NodeInputError, match=match) as e:
        build(heads["builtin:head"], tmp_path, layout=name)
    assert "lay.json" in str(e.value)


def test_non_finite_and_missing_layouts(tmp_path, heads):
    text = json.dumps({"format": "hglayout", "version": 1, "locks": [_lock()]}).replace("0.105", "NaN", 1)
    with pytest.raises(NodeInputError, match="non-finite"):
        build(heads["builtin:head"], tmp_path, layout=_write(tmp_path, text))
    with pytest.raises(NodeInputError, match="nope.json: cannot read"):
        build(heads["builtin:head"], tmp_path, layout="nope.json")
    with pytest.raises(NodeInputError, match="no such built-in layout"):
        build(heads["builtin:head"], tmp_path, layout="builtin:nope")


def test_version_3_keeps_old_parameters():
    from hairgraph.fileformat import graph_from_document
    from hairgraph.registry import default_registry

    assert NT.version == 3 and NT.params["fit_to_head"].default is False
    doc = {
        "format": "hgraph",
        "version": 1,
        "nodes": {
            "s": {"type": "hair.build_strands", "type_version": 2, "params": {"links": 6, "root_tolerance": 0.03}}
        },
        "edges": [],
    }
    g = graph_from_document(doc, "old.hgraph", default_registry())
    params = g.nodes["s"].params
    assert params["links"] == 6 and params["root_tolerance"] == 0.03 and params["fit_to_head"] is False


def test_fit_to_head_on_the_layouts_own_head(heads, model):
    m = build(heads["builtin:head"], fit_to_head=True)
    assert m.lock_ids == model.lock_ids
    assert np.abs(m.rest_points - model.rest_points).max() < 1e-3
