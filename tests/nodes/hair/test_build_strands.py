"""hair.build_strands: the sparse hair model from the built-in and hand-written layouts, from
other tools' hair curves (USD BasisCurves, OBJ polylines), and fit_to_head."""

import json

import numpy as np
import pytest
import trimesh
from scipy.interpolate import BSpline
from scipy.spatial.transform import Rotation

from hairgraph import EvalContext, NodeInputError
from hairgraph.types import HairModel, HeadMesh
from hairgraph_nodes.common.layouts import LAYOUTS
from hairgraph_nodes.common.surface_queries import closest_points, winding_numbers
from hairgraph_nodes.hair._catmull_rom import catmull_rom_dense
from hairgraph_nodes.hair._retarget import fit_similarity
from hairgraph_nodes.hair.build_strands import BuildStrands
from hairgraph_nodes.mesh.load_head import ASSETS, LoadHead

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
    from hairgraph.catalog import default_registry
    from hairgraph.fileformat import graph_from_document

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


# --- layouts from other tools (USD BasisCurves, OBJ polylines) and fit_to_head ----------


Z_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # file (z up) -> head space (y up)


@pytest.fixture(scope="module")
def head():
    m = trimesh.load(str(ASSETS / "head.ply"), force="mesh", process=False)
    return HeadMesh(np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64), "builtin:head")


@pytest.fixture(scope="module")
def big_head(head):
    """The built-in head 1.3 times larger and off-centre."""
    return HeadMesh(head.vertices * 1.3 + [0.05, -0.1, 0.02], head.faces, "big_head")


@pytest.fixture(scope="module")
def default_locks():
    return json.loads((LAYOUTS / "default.json").read_text())["locks"]


def dist_to_polyline(points: np.ndarray, line: np.ndarray, per_segment: int = 200) -> np.ndarray:
    """(P,) distance of each point to a densely sampled polyline (N, 3)."""
    f = np.linspace(0.0, 1.0, per_segment, endpoint=False)
    dense = (line[:-1, None] + f[None, :, None] * np.diff(line, axis=0)[:, None]).reshape(-1, 3)
    dense = np.concatenate([dense, line[-1:]])
    return np.linalg.norm(points[:, None] - dense[None], axis=2).min(axis=1)


def to_file(p_head: np.ndarray, offset_cm: np.ndarray) -> np.ndarray:
    """Head space metres -> a z-up centimetre file's local coordinates under an Xform at offset_cm."""
    return (p_head @ Z_UP) / 0.01 - offset_cm


def write_usd(path, locks):
    """Two linear curves in one prim (uniform widths) and a nonperiodic cubic bspline
    (vertex widths), under a translated Xform, on a z-up stage in centimetres."""
    from pxr import Gf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    offset = np.array([3.0, -2.0, 5.0])
    xf = UsdGeom.Xform.Define(stage, "/Hair")
    xf.AddTranslateOp().Set(Gf.Vec3d(*offset))

    lin = UsdGeom.BasisCurves.Define(stage, "/Hair/fringe")
    lin.CreateTypeAttr(UsdGeom.Tokens.linear)
    pts = [np.asarray(locks[i]["centerline"]) for i in (0, 1)]
    lin.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(to_file(np.concatenate(pts), offset).astype(np.float32)))
    lin.CreateCurveVertexCountsAttr([len(p) for p in pts])
    lin.CreateWidthsAttr([0.8, 1.2])  # cm
    lin.SetWidthsInterpolation(UsdGeom.Tokens.uniform)

    q = np.asarray(locks[10]["centerline"])
    # A phantom point before the first: the nonperiodic B-spline starts exactly at q[0].
    ctrl = np.concatenate([2 * q[:1] - q[1:2], q, 2 * q[-1:] - q[-2:-1]])
    cub = UsdGeom.BasisCurves.Define(stage, "/Hair/back_lock")
    cub.CreateTypeAttr(UsdGeom.Tokens.cubic)
    cub.CreateBasisAttr(UsdGeom.Tokens.bspline)
    cub.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(to_file(ctrl, offset).astype(np.float32)))
    cub.CreateCurveVertexCountsAttr([len(ctrl)])
    widths = np.linspace(1.0, 0.2, len(ctrl))
    cub.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths.astype(np.float32)))
    cub.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    stage.GetRootLayer().Save()
    return pts, ctrl, widths


@pytest.mark.parametrize("ext", ["usda", "usdc"])
def test_usd_basis_curves(tmp_path, head, default_locks, ext):
    pts, ctrl, widths = write_usd(tmp_path / f"hair.{ext}", default_locks)
    m = build(head, tmp_path, layout=f"hair.{ext}")
    assert m.lock_ids == ("fringe_0", "fringe_1", "back_lock")
    assert m.groups == ("Hair", "Hair", "Hair")
    # Linear curves: the styled centerline follows the polyline.
    for k in (0, 1):
        assert dist_to_polyline(m.rest_points[k], pts[k]).max() < 1e-3
        np.testing.assert_allclose(m.rest_points[k, -1], pts[k][-1], atol=1e-5)
    # The cubic: an independent evaluation of the uniform cubic B-spline (scipy).
    n = len(ctrl)
    spline = BSpline(np.arange(n + 4, dtype=float), ctrl, 3)
    truth = spline(np.linspace(3.0, n, 4000))
    np.testing.assert_allclose(truth[0], ctrl[1], atol=1e-12)
    assert np.linalg.norm(m.rest_points[2, :, None] - truth[None], axis=2).min(axis=1).max() < 1e-3
    # Widths (cm) are half thickness in metres; the boundary lines are the width apart.
    root_width = np.dot([1, 4, 1], widths[:3]) / 6
    np.testing.assert_allclose(m.thickness, [0.004, 0.006, 0.005 * root_width], rtol=1e-5)
    gap = np.linalg.norm(m.boundary_offsets[:, 0, 0] - m.boundary_offsets[:, 0, 1], axis=1)
    np.testing.assert_allclose(gap, 2 * m.thickness, rtol=1e-3)
    # ... across the lock, on the hair sheet: perpendicular to the root normal.
    from scipy.spatial.transform import Rotation

    r0 = Rotation.from_quat(m.link_rotations[:, 0]).as_matrix()
    across = np.einsum("kab,kb->ka", r0, m.boundary_offsets[:, 0, 0] - m.boundary_offsets[:, 0, 1])
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    assert np.abs((across * m.root_normals).sum(axis=1)).max() < 0.05


def test_obj_polylines(tmp_path, head, default_locks):
    lines = [np.asarray(default_locks[i]["centerline"]) for i in (3, 12, 20)]
    text, at = ["# polylines"], 1
    for name, line in zip((None, "side_a", "side_b"), lines):
        if name:
            text.append(f"o {name}")
        text += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in line]
        idx = range(at, at + len(line))
        if name == "side_b":  # Blender: one two-vertex 'l' per edge
            text += [f"l {i} {i + 1}" for i in idx[:-1]]
        else:
            text.append("l " + " ".join(str(i) for i in idx))
        at += len(line)
    (tmp_path / "curves.obj").write_text("\n".join(text) + "\n")
    m = build(head, tmp_path, layout="curves.obj", links=12)
    assert m.lock_ids == ("curve_0", "side_a", "side_b") and m.n_links == 12
    for k, line in enumerate(lines):
        assert dist_to_polyline(m.rest_points[k], line).max() < 1e-3
    np.testing.assert_allclose(m.thickness, 0.004)


def test_bad_import_files(tmp_path, head):
    (tmp_path / "none.obj").write_text("v 0 0 0\nv 0 1 0\nf 1 2 1\n")
    with pytest.raises(NodeInputError, match=r"none\.obj: holds no polylines"):
        build(head, tmp_path, layout="none.obj")
    (tmp_path / "idx.obj").write_text("v 0 0 0\nl 1 7\n")
    with pytest.raises(NodeInputError, match=r"idx\.obj: line 2: 'l' index 7"):
        build(head, tmp_path, layout="idx.obj")
    (tmp_path / "bad.usda").write_text("#usda 1.0\nthis is not usd\n")
    with pytest.raises(NodeInputError, match=r"bad\.usda: not a readable USD stage"):
        build(head, tmp_path, layout="bad.usda")
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(tmp_path / "short.usda"))
    c = UsdGeom.BasisCurves.Define(stage, "/c")
    c.CreateTypeAttr(UsdGeom.Tokens.cubic)
    c.CreateBasisAttr(UsdGeom.Tokens.bezier)
    c.CreatePointsAttr([(0, 0.1, 0), (0, 0.12, 0), (0, 0.14, 0), (0, 0.16, 0), (0, 0.18, 0)])
    c.CreateCurveVertexCountsAttr([5])
    stage.GetRootLayer().Save()
    with pytest.raises(NodeInputError, match=r"short\.usda: prim '/c': curve 0: 'curveVertexCounts' 5"):
        build(head, tmp_path, layout="short.usda")


def inside_fraction(h: HeadMesh, m) -> float:
    wn = winding_numbers(h.vertices, h.faces, m.rest_points[:, 1:].reshape(-1, 3))
    return float(np.mean(wn > 0.5))


def test_fit_to_head_scaled_offcentre_head(tmp_path, big_head, head):
    with pytest.raises(NodeInputError) as e:
        build(big_head, tmp_path)
    msg = str(e.value)
    assert "builtin:default: 31 locks cannot be placed on 'big_head'" in msg
    assert msg.count("'root' is") == 31 and "'bang_l4'" in msg and "'back_09'" in msg
    assert "set fit_to_head, or root_tolerance >=" in msg

    m = build(big_head, tmp_path, fit_to_head=True)  # the note rule: head "builtin:head"
    _, d, _, _ = closest_points(big_head.vertices, big_head.faces, m.rest_points[:, 0])
    assert d.max() < 1e-3
    assert inside_fraction(big_head, m) <= 0.01
    # A scaled copy of the layout's own head: the locks are the layout's, scaled and moved.
    ref = build(head, tmp_path)
    np.testing.assert_allclose(m.thickness, 1.3 * ref.thickness)
    moved = ref.rest_points * 1.3 + [0.05, -0.1, 0.02]
    assert np.abs(m.rest_points - moved).max() < 2e-3


def test_fit_to_head_without_a_note(tmp_path, big_head, head):
    doc = json.loads((LAYOUTS / "default.json").read_text())
    del doc["head"]
    for lk in doc["locks"]:  # styled on a smaller head elsewhere: the roots' fit finds it
        for key in ("root", "centerline", "left", "right"):
            lk[key] = (np.asarray(lk[key]) * 0.8 + [0.2, 0.3, -0.1]).tolist()
    (tmp_path / "elsewhere.json").write_text(json.dumps(doc))
    roots = np.array([lk["root"] for lk in doc["locks"]])
    s, t = fit_similarity(roots, big_head.vertices, big_head.faces)
    assert s == pytest.approx(1.3 / 0.8, rel=2e-3)
    m = build(big_head, tmp_path, layout="elsewhere.json", fit_to_head=True)
    _, d, _, _ = closest_points(big_head.vertices, big_head.faces, m.rest_points[:, 0])
    assert d.max() < 1e-3
    assert inside_fraction(big_head, m) <= 0.01


def test_fit_to_head_imported_curves(tmp_path, big_head, default_locks):
    write_usd(tmp_path / "hair.usda", default_locks)
    m = build(big_head, tmp_path, layout="hair.usda", fit_to_head=True)
    assert m.n_locks == 3
    _, d, _, _ = closest_points(big_head.vertices, big_head.faces, m.rest_points[:, 0])
    assert d.max() < 1e-3
    assert inside_fraction(big_head, m) <= 0.01


def test_all_far_locks_in_one_message(tmp_path, head):
    def lock(lid, y):
        return {
            "id": lid,
            "centerline": [[0, y, 0], [0, y + 0.02, 0.01], [0, y + 0.03, 0.04]],
            "left": [[0.01, y, 0], [0.005, y + 0.03, 0.04]],
            "right": [[-0.01, y, 0], [-0.005, y + 0.03, 0.04]],
        }

    locks = [lock("near", 0.105), lock("far_a", 0.135), lock("far_b", 0.16), lock("far_c", 0.2)]
    (tmp_path / "lay.json").write_text(json.dumps({"format": "hglayout", "version": 1, "locks": locks}))
    with pytest.raises(NodeInputError) as e:
        build(head, tmp_path, layout="lay.json")
    msg = str(e.value)
    assert msg.startswith("lay.json: 3 locks cannot be placed on 'builtin:head'")
    assert "'near'" not in msg
    for lid in ("far_a", "far_b", "far_c"):
        assert f"lock {lid!r}: 'root' is" in msg
    assert msg.index("far_c") < msg.index("far_b") < msg.index("far_a")  # farthest first
    assert "root_tolerance >= 99 mm" in msg
    # What the message says to change works.
    assert build(head, tmp_path, layout="lay.json", root_tolerance=0.099).n_locks == 4
    assert build(head, tmp_path, layout="lay.json", fit_to_head=True).n_locks == 4


def test_usd_bases_transform_and_y_up(tmp_path, head, default_locks):
    """A y-up metre stage, a rotated and scaled Xform, bezier and pinned catmullRom curves."""
    from pxr import Gf, Usd, UsdGeom

    from hairgraph_nodes.hair._catmull_rom import catmull_rom

    stage = Usd.Stage.CreateNew(str(tmp_path / "bases.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)  # unauthored, USD means centimetres
    xf = UsdGeom.Xform.Define(stage, "/Groom")
    xf.AddTranslateOp().Set(Gf.Vec3d(0.01, 0.02, -0.03))
    xf.AddRotateYOp().Set(30.0)
    xf.AddScaleOp().Set(Gf.Vec3f(2.0, 2.0, 2.0))
    mat = np.asarray(xf.ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    inv = np.linalg.inv(mat)

    def local(p):
        return p @ inv[:3, :3] + inv[3, :3]

    q = np.asarray(default_locks[5]["centerline"])[:4]  # 4 points: one bezier segment
    bez = UsdGeom.BasisCurves.Define(stage, "/Groom/bez")
    bez.CreateTypeAttr(UsdGeom.Tokens.cubic)
    bez.CreateBasisAttr(UsdGeom.Tokens.bezier)
    bez.CreatePointsAttr([Gf.Vec3f(*p) for p in local(q)])
    bez.CreateCurveVertexCountsAttr([4])
    bez.CreateWidthsAttr([0.003])  # world 0.006 m after the Xform's scale
    bez.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    c = np.asarray(default_locks[25]["centerline"])
    cr = UsdGeom.BasisCurves.Define(stage, "/Groom/cr")
    cr.CreateTypeAttr(UsdGeom.Tokens.cubic)
    cr.CreateBasisAttr(UsdGeom.Tokens.catmullRom)
    cr.CreateWrapAttr(UsdGeom.Tokens.pinned)
    cr.CreatePointsAttr([Gf.Vec3f(*p) for p in local(c)])
    cr.CreateCurveVertexCountsAttr([len(c)])
    stage.GetRootLayer().Save()

    m = build(head, tmp_path, layout="bases.usda")
    assert m.lock_ids == ("bez", "cr") and m.groups == ("Groom", "Groom")
    t = np.linspace(0.0, 1.0, 4000)[:, None]
    bez_truth = (1 - t) ** 3 * q[0] + 3 * (1 - t) ** 2 * t * q[1] + 3 * (1 - t) * t**2 * q[2] + t**3 * q[3]
    cr_truth = catmull_rom(c, np.linspace(0.0, len(c) - 1.0, 4000), alpha=0.0)  # uniform, ends pinned
    for k, truth in enumerate((bez_truth, cr_truth)):
        assert np.linalg.norm(m.rest_points[k, :, None] - truth[None], axis=2).min(axis=1).max() < 1e-3
    np.testing.assert_allclose(m.thickness, [0.003, 0.004], rtol=1e-5)  # no widths: the default


def test_fit_to_head_another_head_keeps_the_root_angles(tmp_path, head):
    """builtin:default (styled on builtin:head) onto the wider builtin:head2: each lock is
    turned with the surface normal, so its first link leaves the scalp at the same angle."""
    m = trimesh.load(str(ASSETS / "head2.ply"), force="mesh", process=False)
    head2 = HeadMesh(np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64), "builtin:head2")
    fitted, ref = build(head2, tmp_path, fit_to_head=True), build(head, tmp_path)

    def leave_cos(model):
        d = model.rest_points[:, 1] - model.rest_points[:, 0]
        return (d / np.linalg.norm(d, axis=1, keepdims=True) * model.root_normals).sum(axis=1)

    assert np.abs(leave_cos(fitted) - leave_cos(ref)).max() < 0.02
    _, d, _, _ = closest_points(head2.vertices, head2.faces, fitted.rest_points[:, 0])
    assert d.max() < 1e-3
    assert inside_fraction(head2, fitted) <= 0.01


def test_fit_to_head_many_usd_curves(tmp_path, big_head, head, default_locks):
    """Another tool's curves (no head note): the roots' fit sizes them to the head."""
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateNew(str(tmp_path / "many.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    lines = [np.asarray(lk["centerline"]) for lk in default_locks]
    c = UsdGeom.BasisCurves.Define(stage, "/hair_curves")
    c.CreateTypeAttr(UsdGeom.Tokens.linear)
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.concatenate(lines).astype(np.float32)))
    c.CreateCurveVertexCountsAttr([len(p) for p in lines])
    stage.GetRootLayer().Save()
    ref = build(head, tmp_path, layout="many.usda")
    assert ref.groups[0] == "hair" and ref.lock_ids[30] == "hair_curves_30"
    m = build(big_head, tmp_path, layout="many.usda", fit_to_head=True)
    _, d, _, _ = closest_points(big_head.vertices, big_head.faces, m.rest_points[:, 0])
    assert d.max() < 1e-3
    assert inside_fraction(big_head, m) <= 0.01
    np.testing.assert_allclose(m.link_lengths.sum(axis=1), 1.3 * ref.link_lengths.sum(axis=1), rtol=0.02)
    np.testing.assert_allclose(m.thickness, 1.3 * 0.004, rtol=2e-3)
