"""mesh.load_head: every mesh format and unit, colours and textures, the clear errors, and the
built-in heads with their painted faces and their necks (a second closed part of each PLY,
under the jaw and joined to the head without a gap, the head part kept exactly as the
layouts were styled on, the neck mapped to plain skin, fit_to_head's note rule measuring
the head part only)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import trimesh

from hairgraph import EvalContext, NodeInputError
from hairgraph.types import HeadMesh
from hairgraph_nodes.common.layouts import LAYOUTS
from hairgraph_nodes.common.surface_queries import closest_points, winding_numbers
from hairgraph_nodes.hair._retarget import builtin_head_vertices
from hairgraph_nodes.hair.build_strands import BuildStrands
from hairgraph_nodes.mesh._builtin_uv import NECK_PATCH, face_uv, head_part
from hairgraph_nodes.mesh.load_head import ASSETS, BUILTIN_HEADS, LoadHead, builtin_head_part
from tests.support.tools import load_tool

# The built-in faces' styles and skin colour are the generator's (tools/make_builtin_heads.py).
HEADS_TOOL = load_tool("make_builtin_heads")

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
    # The head part (the neck comes after it, see the neck tests below) is the head space's
    # reference: about 20 cm tall and centred on the origin.
    hv, _ = builtin_head_part(name)
    np.testing.assert_array_equal(head.vertices[: len(hv)], hv)
    ext = np.ptp(hv, axis=0)
    assert 0.18 <= ext[1] <= 0.25  # height, metres
    assert np.abs(hv.mean(axis=0)).max() < 0.02  # origin near the centre
    assert head.name == name


def test_builtin_heads_differ(tmp_path):
    a, b = load(tmp_path, path="builtin:head"), load(tmp_path, path="builtin:head2")
    ea, eb = (np.ptp(builtin_head_part(h.name)[0], axis=0) for h in (a, b))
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


# --- heads from the wild: formats, colours, sizes -------------------------------------


def _sphere(subdivisions=2, radius=0.1):
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices, dtype=np.float64), np.asarray(s.faces, dtype=np.int64)


def _image(h=16, w=32, channels=3, seed=0):
    from PIL import Image

    arr = (np.random.default_rng(seed).random((h, w, channels)) * 255).astype(np.uint8)
    return Image.fromarray(arr), arr[..., :3]


def _by_position(head_vertices, ref_vertices, scale=1.0):
    """Index into ref_vertices of each loaded vertex (matched by position)."""
    d = np.linalg.norm(head_vertices[:, None] / scale - ref_vertices[None], axis=2)
    idx = d.argmin(axis=1)
    assert d[np.arange(len(idx)), idx].max() < 1e-6
    return idx


def _textured_sphere(image):
    v, f = _sphere()
    uv = np.stack([0.5 + 0.5 * v[:, 0] / 0.1, 0.5 + 0.5 * v[:, 1] / 0.1], axis=1)
    return trimesh.Trimesh(v, f, visual=trimesh.visual.TextureVisuals(uv=uv, image=image), process=False), uv


def test_obj_with_mtl_and_texture(tmp_path):
    img, arr = _image()
    mesh, uv = _textured_sphere(img)
    (tmp_path / "obj").mkdir()
    mesh.export(tmp_path / "obj" / "head.obj")
    assert (tmp_path / "obj" / "material.mtl").is_file()
    head = load(tmp_path, path="obj/head.obj")
    assert head.uv.dtype == np.float32 and head.uv.shape == (len(head.vertices), 2)
    assert head.texture.dtype == np.uint8 and head.texture.shape == (16, 32, 3)
    np.testing.assert_array_equal(head.texture, arr)
    idx = _by_position(head.vertices, np.asarray(mesh.vertices))
    np.testing.assert_allclose(head.uv, uv[idx], atol=1e-6)
    assert head.vertex_colors is None
    assert head.to_trimesh().volume > 0


def test_uv_seams_are_not_merged(tmp_path):
    # A box with a UV island per side: 24 vertices on 8 corners. The seams stay split
    # (so the UVs stay right) and the box still counts as closed.
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.15))
    tri = np.asarray(box.vertices)[box.faces]  # (12, 3, 3) soup
    uv = np.tile([[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]], (12, 1)) * np.repeat(np.linspace(0.5, 1, 12), 3)[:, None]
    img, _ = _image()
    soup = trimesh.Trimesh(
        tri.reshape(-1, 3),
        np.arange(36).reshape(12, 3),
        visual=trimesh.visual.TextureVisuals(uv=uv, image=img),
        process=False,
    )
    soup.export(tmp_path / "box.obj")
    ctx = EvalContext("head", base_dir=tmp_path)
    head = LoadHead().compute(**{**NT.default_params(), "path": "box.obj"}, ctx=ctx)["head"]
    assert len(head.vertices) > 8 and head.uv.shape == (len(head.vertices), 2)
    # Every triangle keeps the UVs it had.
    got = {tuple(np.round(head.vertices[t].mean(axis=0), 6)): np.sort(head.uv[t], axis=0) for t in head.faces}
    for k in range(12):
        key = tuple(np.round(tri[k].mean(axis=0), 6))
        np.testing.assert_allclose(got[key], np.sort(uv[3 * k : 3 * k + 3], axis=0), atol=1e-6)
    assert not any("watertight" in w for w in ctx.warnings)
    assert trimesh.Trimesh(head.vertices, head.faces).volume > 0  # merged by position: outward


def _write_uv_ply(path, v, f, uv, encoding, colours=None, texture_file=None):
    """A PLY with per-vertex s, t (and red, green, blue), written by hand as tools do."""
    props = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("s", "f4"), ("t", "f4")]
    if colours is not None:
        props += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    names = {"f4": "float", "u1": "uchar"}
    head = ["ply", f"format {encoding} 1.0"]
    head += [f"comment TextureFile {texture_file}"] if texture_file else []
    head += [f"element vertex {len(v)}", *(f"property {names[t]} {n}" for n, t in props)]
    head += [f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    cols = [v[:, 0], v[:, 1], v[:, 2], uv[:, 0], uv[:, 1]] + ([] if colours is None else list(colours.T))
    if encoding == "ascii":
        rows = [" ".join(str(c[i]) for c in cols) for i in range(len(v))]
        body = "\n".join(rows + [f"3 {a} {b} {c}" for a, b, c in f]) + "\n"
        path.write_text("\n".join(head) + "\n" + body)
        return
    vert = np.zeros(len(v), dtype=[(n, "<" + t) for n, t in props])
    for (n, _), c in zip(props, cols):
        vert[n] = c
    face = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, f
    path.write_bytes(("\n".join(head) + "\n").encode() + vert.tobytes() + face.tobytes())


@pytest.mark.parametrize("encoding", ["ascii", "binary_little_endian"])
def test_ply_of_two_parts_with_uv(tmp_path, encoding):
    """A head and a neck as two closed parts of one PLY with UVs (and no texture file):
    both parts load in the file's vertex order, closed, without a made-up texture; with
    vertex colours too they are kept; with a TextureFile the texture is used."""
    head_v, head_f = _sphere()
    neck = trimesh.creation.cylinder(radius=0.03, height=0.15)
    neck.apply_translation([0.0, -0.12, 0.0])  # its top 3 cm inside the sphere
    v = np.concatenate([head_v, neck.vertices])
    f = np.concatenate([head_f, np.asarray(neck.faces) + len(head_v)])
    uv = np.stack([0.5 + 2.0 * v[:, 0], 0.5 + 2.0 * v[:, 2]], axis=1)
    _write_uv_ply(tmp_path / "two.ply", v, f, uv, encoding)
    ctx = EvalContext("head", base_dir=tmp_path)
    head = LoadHead().compute(**{**NT.default_params(), "path": "two.ply"}, ctx=ctx)["head"]
    np.testing.assert_allclose(head.vertices, v.astype(np.float32), atol=0)
    np.testing.assert_array_equal(head.faces, f)
    mesh = head.to_trimesh()
    assert mesh.body_count == 2 and mesh.is_watertight and mesh.volume > 0
    assert head.texture is None and head.uv is None and head.vertex_colors is None  # flat skin, not trimesh's grey
    assert not ctx.warnings

    colours = np.tile(np.array([[200, 40, 40]], np.uint8), (len(v), 1))
    colours[len(head_v) :] = (40, 40, 200)
    _write_uv_ply(tmp_path / "coloured.ply", v, f, uv, encoding, colours=colours)
    head = load(tmp_path, path="coloured.ply")
    np.testing.assert_array_equal(head.vertex_colors, colours)

    img, arr = _image()
    img.save(tmp_path / "skin.png")
    _write_uv_ply(tmp_path / "textured.ply", v, f, uv, encoding, texture_file="skin.png")
    head = load(tmp_path, path="textured.ply")
    np.testing.assert_array_equal(head.texture, arr)
    idx = _by_position(head.vertices, v)
    np.testing.assert_allclose(head.uv, uv[idx], atol=1e-6)


@pytest.mark.parametrize("channels", [3, 4])
def test_glb_with_base_colour_texture(tmp_path, channels):
    img, arr = _image(channels=channels)
    v, f = _sphere()
    uv = np.stack([0.5 + 0.5 * v[:, 0] / 0.1, 0.5 + 0.5 * v[:, 2] / 0.1], axis=1)
    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=img, baseColorFactor=[255, 255, 255, 255])
    mesh = trimesh.Trimesh(v, f, visual=trimesh.visual.TextureVisuals(uv=uv, material=mat), process=False)
    mesh.export(tmp_path / "head.glb")
    head = load(tmp_path, path="head.glb")
    assert head.texture.shape == (16, 32, 3) and head.texture.dtype == np.uint8
    np.testing.assert_array_equal(head.texture, arr)
    idx = _by_position(head.vertices, v)
    np.testing.assert_allclose(head.uv, uv[idx], atol=1e-6)


def test_glb_with_vertex_colours(tmp_path):
    v, f = _sphere()
    colours = (np.random.default_rng(1).random((len(v), 3)) * 255).astype(np.uint8)
    rgba = np.concatenate([colours, np.full((len(v), 1), 255, np.uint8)], axis=1)
    trimesh.Trimesh(v, f, vertex_colors=rgba, process=False).export(tmp_path / "head.glb")
    head = load(tmp_path, path="head.glb")
    assert head.uv is None and head.texture is None
    assert head.vertex_colors.dtype == np.uint8 and head.vertex_colors.shape == (len(head.vertices), 3)
    np.testing.assert_array_equal(head.vertex_colors, colours[_by_position(head.vertices, v)])


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_ply_with_vertex_colours(tmp_path, encoding):
    v, f = _sphere()
    colours = (np.random.default_rng(2).random((len(v), 3)) * 255).astype(np.uint8)
    mesh = trimesh.Trimesh(v, f, vertex_colors=colours, process=False)
    (tmp_path / "head.ply").write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding=encoding))
    head = load(tmp_path, path="head.ply")
    assert len(head.faces) == len(f) and head.to_trimesh().is_watertight
    np.testing.assert_array_equal(head.vertex_colors, colours[_by_position(head.vertices, v)])


def test_strips_to_triangles_keep_the_winding():
    from hairgraph_nodes.mesh._ply import strips_to_triangles

    # A two-quad strip over a row of the grid 0 1 2 / 3 4 5 (y down), then a restart.
    tri = strips_to_triangles([np.array([3, 0, 4, 1, 5, 2, -1, 6, 7, 8, 8, 9])])
    np.testing.assert_array_equal(tri, [[3, 0, 4], [4, 0, 1], [4, 1, 5], [5, 1, 2], [6, 7, 8]])


def _write_strip_ply(path, v, strips, encoding, colours=None):
    """A PLY with the faces as a `tristrips` element (several strips of different lengths)."""
    cprops = "property uchar red\nproperty uchar green\nproperty uchar blue\n" if colours is not None else ""
    fmt = "ascii" if encoding == "ascii" else "binary_little_endian"
    header = (
        f"ply\nformat {fmt} 1.0\ncomment strips\nelement vertex {len(v)}\n"
        f"property float x\nproperty float y\nproperty float z\n{cprops}"
        f"element tristrips {len(strips)}\nproperty list int int vertex_indices\nend_header\n"
    )
    if encoding == "ascii":
        rows = [
            " ".join(f"{c:.9g}" for c in p) + ("" if colours is None else " " + " ".join(map(str, colours[i])))
            for i, p in enumerate(v)
        ]
        rows += [" ".join(map(str, [len(s), *s])) for s in strips]
        path.write_bytes((header + "\n".join(rows) + "\n").encode())
    else:
        dt = [("xyz", "<f4", 3)] + ([("rgb", "u1", 3)] if colours is not None else [])
        vert = np.zeros(len(v), dtype=dt)
        vert["xyz"] = v
        if colours is not None:
            vert["rgb"] = colours
        body = vert.tobytes() + b"".join(np.asarray([len(s), *s], dtype="<i4").tobytes() for s in strips)
        path.write_bytes(header.encode() + body)


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_ply_with_triangle_strips(tmp_path, encoding):
    v, f = _sphere()
    # Every triangle as a strip of its own (runs cut by -1), in two strips of
    # different lengths, plus the degenerate joins strippers write.
    runs = [list(t) + [-1] for t in f]
    strips = [np.concatenate(runs[:7])[:-1], np.concatenate(runs[7:] + [[int(f[0, 0])] * 3])]
    colours = (np.arange(len(v))[:, None] * [1, 3, 7] % 256).astype(np.uint8)
    _write_strip_ply(tmp_path / "strips.ply", v, strips, encoding, colours)
    head = load(tmp_path, path="strips.ply")
    assert len(head.faces) == len(f)
    mesh = head.to_trimesh()
    assert mesh.is_watertight and mesh.volume > 0
    np.testing.assert_allclose(mesh.volume, trimesh.Trimesh(v, f).volume, rtol=1e-5)
    np.testing.assert_array_equal(head.vertex_colors, colours[_by_position(head.vertices, v)])


@pytest.mark.parametrize("binary", [True, False])
def test_stl_soup_is_merged(tmp_path, binary):
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.15))
    data = trimesh.exchange.stl.export_stl(box) if binary else trimesh.exchange.stl.export_stl_ascii(box).encode()
    (tmp_path / "box.stl").write_bytes(data)
    head = load(tmp_path, path="box.stl")
    assert len(head.vertices) == 8 and len(head.faces) == 12
    assert head.to_trimesh().is_watertight and head.to_trimesh().volume > 0
    assert head.uv is None and head.texture is None and head.vertex_colors is None


def _wild_scene():
    # An open, off-centre head in arbitrary units, in two parts (a scene with transforms).
    v, f = _sphere(subdivisions=3, radius=1.0)
    skull = trimesh.Trimesh(v * 2.7, np.delete(f, [3, 40, 41], axis=0), process=False)
    nose = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    scene = trimesh.Scene()
    scene.add_geometry(skull, transform=trimesh.transformations.translation_matrix([5.0, -3.0, 10.0]))
    scene.add_geometry(nose, transform=trimesh.transformations.translation_matrix([5.0, -3.0, 12.8]))
    return scene


@pytest.mark.parametrize("ext", ["glb", "obj"])
def test_off_centre_open_mesh_in_arbitrary_units(tmp_path, ext):
    _wild_scene().export(tmp_path / f"wild.{ext}")
    ctx = EvalContext("head", base_dir=tmp_path)
    raw = LoadHead().compute(**{**NT.default_params(), "path": f"wild.{ext}"}, ctx=ctx)["head"]
    assert any("not watertight" in w for w in ctx.warnings)
    np.testing.assert_allclose(np.ptp(raw.vertices[:, 1]), 5.4, rtol=1e-6)  # both parts, placed
    assert raw.vertices[:, 2].max() == pytest.approx(13.05, rel=1e-6)
    head = load(tmp_path, path=f"wild.{ext}", fit_height=0.22, recenter=True)
    assert np.ptp(head.vertices[:, 1]) == pytest.approx(0.22, rel=1e-9)
    np.testing.assert_allclose(head.vertices.min(axis=0) + head.vertices.max(axis=0), 0.0, atol=1e-12)
    # fit_height alone scales about the origin.
    scaled = load(tmp_path, path=f"wild.{ext}", fit_height=0.22)
    s = 0.22 / 5.4
    np.testing.assert_allclose(scaled.vertices, raw.vertices * s, atol=1e-9)


def test_fit_height_after_the_axis_turn(tmp_path):
    _zup_cm_box().export(tmp_path / "box.ply")
    head = load(tmp_path, path="box.ply", unit="cm", up_axis="z", fit_height=0.2)
    np.testing.assert_allclose(np.ptp(head.vertices, axis=0), [0.05, 0.2, 0.1], atol=1e-12)


def test_latin1_obj_loads(tmp_path):
    (tmp_path / "tête.obj").write_bytes(
        "# t\xeate mod\xe9lis\xe9e\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n".encode("latin-1")
    )
    head = load(tmp_path, path="tête.obj")
    assert len(head.faces) == 1


def _png_bytes():
    import io

    img, _ = _image()
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


@pytest.mark.parametrize(
    "name, content, match",
    [
        ("png.obj", "png", "png.obj: the file is a PNG image, not OBJ"),
        ("png.glb", "png", "png.glb: the file is a PNG image"),
        ("jpeg.stl", b"\xff\xd8\xff\xe0" + bytes(200), "jpeg.stl: the file is a JPEG image"),
        ("zip.ply", b"PK\x03\x04" + bytes(100), "zip.ply: the file is a ZIP archive"),
        ("empty.obj", b"", "empty.obj: the file is empty"),
        ("empty.glb", b"", "empty.glb: the file is empty"),
        ("random.obj", "random", "random.obj: the file holds binary data"),
        ("random.stl", "random", "random.stl: not an STL file"),
        ("random.ply", "random", "random.ply: not a PLY file"),
        ("random.glb", "random", "random.glb: not a GLB file"),
        ("random.gltf", "random", "random.gltf: the file holds binary data"),
        ("text.gltf", b"hello", "text.gltf: not a glTF file"),
        ("broken.glb", b"glTF" + bytes(40), "broken.glb: not a readable GLB file"),
        ("broken.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n", "broken.ply"),
        (
            "strips.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
            b"property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n0 0 0\n4 0 0\n",
            "strips.ply: not a readable PLY file",
        ),
    ],
)
def test_unreadable_files_give_one_clear_line(tmp_path, name, content, match):
    if content == "png":
        content = _png_bytes()
    elif content == "random":
        content = np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8).tobytes()
    (tmp_path / name).write_bytes(content)
    with pytest.raises(NodeInputError, match=match) as err:
        load(tmp_path, path=name)
    msg = str(err.value)
    assert "\n" not in msg and name in msg
    assert "module" not in msg.lower() and "charset" not in msg.lower()


@pytest.mark.parametrize("name", ["builtin:head", "builtin:head2"])
def test_builtin_heads_have_a_face(tmp_path, name):
    FACE_STYLES, SKIN = HEADS_TOOL.FACE_STYLES, HEADS_TOOL.SKIN

    head = load(tmp_path, path=name)
    assert head.uv.dtype == np.float32 and head.uv.shape == (len(head.vertices), 2)
    assert head.uv.min() >= 0.0 and head.uv.max() <= 1.0
    assert head.texture.dtype == np.uint8 and head.texture.ndim == 3 and head.texture.shape[2] == 3
    assert head.vertex_colors is None

    def colour_at(x, y):
        """The texture seen from the front at head-space (x, y): the frontmost surface point."""
        tri = head.vertices[head.faces]
        a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
        with np.errstate(divide="ignore", invalid="ignore"):
            den = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
            l1 = ((x - a[:, 0]) * (c[:, 1] - a[:, 1]) - (y - a[:, 1]) * (c[:, 0] - a[:, 0])) / den
            l2 = ((b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (b[:, 1] - a[:, 1]) * (x - a[:, 0])) / den
            bary = np.stack([1 - l1 - l2, l1, l2], axis=1)
        hit = np.flatnonzero((bary >= 0).all(axis=1))
        front = hit[np.argmax((bary[hit] * tri[hit, :, 2]).sum(axis=1))]
        uv = (bary[front][:, None] * head.uv[head.faces[front]]).sum(axis=0)
        h, w = head.texture.shape[:2]
        return head.texture[int((1 - uv[1]) * h), int(uv[0] * w)].astype(int)

    style = FACE_STYLES[name.split(":")[1]]
    for side in (-1, 1):
        pupil = colour_at(side * style["eye_x"], style["eye_y"])
        assert pupil.sum() < 200, pupil  # dark pupils, at the eyes' height
    mouth = colour_at(0.0, style["mouth_y"])
    assert mouth[0] > mouth[1] + 40  # reddish
    for x, y in [(0.0, 0.06), (0.0, -0.025), (0.06, 0.04), (0.0, -0.085)]:
        np.testing.assert_array_equal(colour_at(x, y), SKIN)  # forehead, nose bridge, temple, chin


def test_version_and_params():
    assert NT.version == 2
    params = NT.default_params()
    assert params["fit_height"] == 0.0 and params["recenter"] is False


def test_scene_of_textured_and_coloured_parts_shares_one_texture(tmp_path):
    img, arr = _image()
    sphere, uv = _textured_sphere(img)
    sphere.visual = trimesh.visual.TextureVisuals(
        uv=uv, material=trimesh.visual.material.PBRMaterial(baseColorTexture=img, baseColorFactor=[1.0, 1.0, 1.0, 1.0])
    )
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    box.visual = trimesh.visual.ColorVisuals(box, vertex_colors=np.tile([10, 200, 30, 255], (len(box.vertices), 1)))
    scene = trimesh.Scene()
    scene.add_geometry(sphere)
    scene.add_geometry(box, transform=trimesh.transformations.translation_matrix([0.3, 0.0, 0.0]))
    scene.export(tmp_path / "parts.glb")
    head = load(tmp_path, path="parts.glb")
    assert head.texture.shape[0] == 16 and head.texture.shape[1] > 32
    h, w = head.texture.shape[:2]

    def sample(uv):
        return head.texture[
            np.clip(((1 - uv[:, 1]) * h).astype(int), 0, h - 1), np.clip((uv[:, 0] * w).astype(int), 0, w - 1)
        ]

    on_box = head.vertices[:, 0] > 0.2
    np.testing.assert_array_equal(sample(head.uv[on_box]), np.tile([10, 200, 30], (on_box.sum(), 1)))
    # The sphere's texels are where its UVs said (away from texel edges).
    idx = _by_position(head.vertices[~on_box], np.asarray(sphere.vertices))
    ref_uv = uv[idx]
    px, py = ref_uv[:, 0] * 32, (1 - ref_uv[:, 1]) * 16
    inner = (np.abs(px - np.round(px)) > 0.05) & (np.abs(py - np.round(py)) > 0.05)
    ref = arr[np.clip(py.astype(int), 0, 15), np.clip(px.astype(int), 0, 31)]
    np.testing.assert_array_equal(sample(head.uv[~on_box].astype(np.float64))[inner], ref[inner])


def test_material_colour_without_texture_becomes_vertex_colours(tmp_path):
    v, f = _sphere()
    mat = trimesh.visual.material.PBRMaterial(baseColorFactor=[250, 120, 40, 255])
    trimesh.Trimesh(v, f, visual=trimesh.visual.TextureVisuals(material=mat), process=False).export(tmp_path / "m.glb")
    head = load(tmp_path, path="m.glb")
    assert head.texture is None
    np.testing.assert_array_equal(head.vertex_colors, np.tile([250, 120, 40], (len(head.vertices), 1)))


# --- the built-in heads' necks ------------------------------------------------------------


NAMES = ["builtin:head", "builtin:head2"]


LAYOUT_OF = {"builtin:head": "default.json", "builtin:head2": "second.json"}


# sha256 (first 16 hex digits) of the head part's float32 vertices and int64 faces as
# shipped before the neck: the layouts' roots, and the shipped graphs' results, sit on it
HEAD_PART_SHA = {"builtin:head": "ab95773392e2595b", "builtin:head2": "8c6bdacb5d8634a1"}


def load_builtin(name: str) -> HeadMesh:
    nt = LoadHead.__hairgraph_node__
    return LoadHead().compute(**{**nt.default_params(), "path": name}, ctx=EvalContext("head"))["head"]


def parts(name: str):
    """The PLY as trimesh reads it, split: (head vertices, head faces, neck vertices, neck faces)."""
    m = trimesh.load(str(ASSETS / BUILTIN_HEADS[name]), process=False)
    v, f = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)
    head = head_part(f, len(v))
    n = int(head.sum())
    assert head[:n].all() and not head[n:].any()  # the head's vertices first, then the neck's
    in_head = head[f[:, 0]]
    assert in_head[: in_head.sum()].all()  # and its faces first
    return v[:n], f[in_head], v[n:], f[~in_head] - n


@pytest.mark.parametrize("name", NAMES)
def test_two_closed_parts_the_head_unchanged(name):
    hv, hf, nv, nf = parts(name)
    for v, f in ((hv, hf), (nv, nf)):
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
        assert mesh.body_count == 1
    digest = hashlib.sha256(np.ascontiguousarray(hv, np.float32).tobytes() + hf.tobytes()).hexdigest()[:16]
    assert digest == HEAD_PART_SHA[name]
    bv, bf = builtin_head_part(name)
    np.testing.assert_array_equal(bv, hv)
    np.testing.assert_array_equal(bf, hf)


@pytest.mark.parametrize("name", NAMES)
def test_the_neck_is_under_the_jaw_and_joined_to_it(name):
    hv, hf, nv, nf = parts(name)
    chin = hv[:, 1].min()
    assert nv[:, 1].min() < chin - 0.2  # down past the bottom of the shipped frames
    inside = winding_numbers(hv, hf, nv) > 0.5
    # The top 2 cm of the neck (its dome and first rings) are buried in the head: the
    # union has no gap at the jaw; below the chin the neck is outside the head.
    top = nv[:, 1] > nv[:, 1].max() - 0.02
    assert inside[top].all()
    assert not inside[nv[:, 1] < chin].any()
    assert inside.any() and not inside.all()
    # Under the head, not beside or in front of it, where the frames show it (down to
    # 12 cm under the chin; lower down the flare toward the shoulders widens it), and
    # about 40-45% of the head's width under the jaw.
    seen = nv[nv[:, 1] > chin - 0.12]
    assert np.abs(seen[:, 0].mean()) < 1e-6
    assert hv[:, 2].min() < seen[:, 2].min() and seen[:, 2].max() < hv[:, 2].max()
    assert np.ptp(seen[:, 0]) < 0.5 * np.ptp(hv[:, 0])
    width = np.ptp(hv[:, 0])
    for y in (chin - 0.005, chin - 0.04):
        ring = nv[np.abs(nv[:, 1] - y) < 0.0031]
        assert 0.39 <= np.ptp(ring[:, 0]) / width <= 0.46, (y, np.ptp(ring[:, 0]) / width)
    # The whole built-in, as mesh.load_head gives it: one watertight mesh of both parts.
    head = load_builtin(name)
    assert len(head.vertices) == len(hv) + len(nv)
    np.testing.assert_array_equal(head.vertices[: len(hv)], hv)
    np.testing.assert_array_equal(head.faces[: len(hf)], hf)
    mesh = head.to_trimesh()
    assert mesh.is_watertight and mesh.volume > 0 and mesh.body_count == 2


@pytest.mark.parametrize("name", NAMES)
def test_the_layouts_roots_stay_on_the_head_part(name):
    hv, hf, _, _ = parts(name)
    locks = json.loads((LAYOUTS / LAYOUT_OF[name]).read_text())["locks"]
    roots = np.array([lk["root"] for lk in locks], np.float64)
    _, d, _, _ = closest_points(hv, hf, roots)
    assert d.max() < 1e-3
    # ... and the whole mesh's nearest surface to each root is the head's (not the neck).
    head = load_builtin(name)
    _, d_all, face, _ = closest_points(head.vertices, head.faces, roots)
    np.testing.assert_allclose(d_all, d, atol=1e-9)
    assert (face < len(hf)).all()


@pytest.mark.parametrize("name", NAMES)
def test_the_neck_is_mapped_to_plain_skin(name):
    hv, _, nv, _ = parts(name)
    head = load_builtin(name)
    n = len(hv)
    # The face keeps its map exactly (from the head part's own bounding box).
    np.testing.assert_array_equal(head.uv[:n], face_uv(hv).astype(np.float32))
    u0, v0, side = NECK_PATCH
    uv = head.uv[n:].astype(np.float64)
    assert (uv >= np.array([u0, v0]) - 1e-6).all() and (uv <= np.array([u0, v0]) + side + 1e-6).all()
    # Every texel the bilinear filter reads in the patch is skin, as is the patch itself.
    h, w = head.texture.shape[:2]
    c0, c1 = int(np.floor(u0 * w)) - 1, int(np.ceil((u0 + side) * w)) + 1
    r0, r1 = int(np.floor((1 - v0 - side) * h)) - 1, int(np.ceil((1 - v0) * h)) + 1
    assert (head.texture[r0:r1, c0:c1] == HEADS_TOOL.SKIN).all()
    # The patch is clear of the face's disc, and of every head uv.
    centre_gap = np.linalg.norm(np.array([u0 + side, v0 + side]) - 0.5)
    assert centre_gap > np.linalg.norm(head.uv[:n] - 0.5, axis=1).max() + 0.05


def test_the_note_rule_measures_the_head_part_only():
    """fit_to_head on a 1.3 times larger, off-centre builtin:head without its neck (a user's
    head): the layout styled on builtin:head is scaled by exactly 1.3, as without a neck."""
    hv, hf = builtin_head_vertices("builtin:head")
    np.testing.assert_array_equal(hv, builtin_head_part("builtin:head")[0])
    assert np.ptp(hv[:, 1]) < 0.25 < np.ptp(load_builtin("builtin:head").vertices[:, 1])  # the neck is left out
    assert builtin_head_vertices("elsewhere") is None

    nt = BuildStrands.__hairgraph_node__

    def build(head):
        params = {**nt.default_params(), "fit_to_head": head.name == "big"}
        return BuildStrands().compute(head, **params, ctx=EvalContext("strands"))["model"]

    offset = np.array([0.05, -0.1, 0.02])
    big = build(HeadMesh(np.asarray(hv) * 1.3 + offset, np.asarray(hf), "big"))
    ref = build(HeadMesh(np.asarray(hv), np.asarray(hf), "builtin:head"))
    np.testing.assert_allclose(big.thickness, 1.3 * ref.thickness)
    assert np.abs(big.rest_points - (ref.rest_points * 1.3 + offset)).max() < 2e-3
