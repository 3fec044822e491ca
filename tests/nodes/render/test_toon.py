"""render.toon: a known scene renders as cel animation: few flat tones, outlines, background."""

import dataclasses
import os

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from hairgraph import EvalContext, NodeInputError  # noqa: E402
from hairgraph.types import HeadMesh  # noqa: E402
from hairgraph.types.render import Frames  # noqa: E402
from hairgraph_nodes.common.demo_shot import demo_animation, demo_model  # noqa: E402
from hairgraph_nodes.render.thickness import Thickness  # noqa: E402
from hairgraph_nodes.render.toon import Toon  # noqa: E402

NT = Toon.__hairgraph_node__
W, H = 320, 180


def _egl_available() -> bool:
    try:
        from hairgraph_nodes.render._toon import CodeRenderer

        CodeRenderer(16, 16).close()
        return True
    except Exception:
        return False


pytestmark = pytest.mark.skipif(not _egl_available(), reason="no offscreen OpenGL (EGL) context")


@pytest.fixture(scope="module")
def scene():
    head, model = demo_model()
    anim = demo_animation(model, 4, on_twos=True, width=W, height=H, camera_position=(0.0, 0.02, 0.7))
    meshes = Thickness().compute(anim, **Thickness.__hairgraph_node__.default_params())["meshes"]
    return head, anim, meshes


def render(scene, with_head=True, **params):
    head, anim, meshes = scene
    p = {**NT.default_params(), "width": W, "height": H, **params}
    return Toon().compute(meshes, anim, head if with_head else None, ctx=EvalContext("toon"), **p)["frames"]


def rgb(c):
    return np.round(np.asarray(c) * 255).astype(np.uint8)


@pytest.fixture(scope="module")
def default_frames(scene):
    return render(scene)


def test_frames_shape_and_on_twos(default_frames):
    f = default_frames
    assert isinstance(f, Frames)
    assert f.images.shape == (2, H, W, 3) and f.images.dtype == np.uint8  # 4 frames, 2 drawings
    assert f.frame_image.tolist() == [0, 0, 1, 1] and f.n_frames == 4 and f.size == (W, H)


def _on_a_blend(img, colours, tol=4.0):
    """(N, 3) pixels -> (N,) bool: within ``tol`` of a segment between two of ``colours``
    (a flat tone, or an anti-aliased edge between two flat tones)."""
    p = img.astype(np.float64)
    c = colours.astype(np.float64)
    best = np.full(len(p), np.inf)
    for i in range(len(c)):
        for j in range(i, len(c)):
            d = c[j] - c[i]
            t = np.clip(((p - c[i]) @ d) / max(d @ d, 1e-9), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(p - (c[i] + t[:, None] * d), axis=1))
    return best <= tol


def hair_tones():
    return np.stack(
        [rgb(NT.params[n].default) for n in ("hair_color", "hair_shadow", "hair_highlight", "outline_color")]
    )


def test_hair_is_mostly_its_few_tones(scene):
    # The hair region: where a hair-only render without lines differs from the background.
    bg = rgb(NT.params["background"].default)
    plain = render(scene, with_head=False, outline_width=0.0, silhouette_width=0.0, supersample=1)
    hair = (plain.images[0] != bg).any(-1)
    assert 0.03 < hair.mean() < 0.6
    tones = hair_tones()
    # Without anti-aliasing every hair pixel is exactly one of its tones or the ink.
    img = render(scene, with_head=False, supersample=1).images[0]
    is_tone = (img[:, :, None, :] == tones[None, None]).all(-1).any(-1)
    assert is_tone[hair].mean() >= 0.9
    used = [(img[hair] == t).all(-1).mean() for t in tones]
    assert sum(u > 0.01 for u in used) >= 3, used  # several tones in use, not one flat fill
    # Anti-aliased (the default): flat tones and edge blends of two of them, no gradients.
    img = render(scene, with_head=False).images[0]
    assert _on_a_blend(img[hair], np.concatenate([tones, bg[None]])).mean() >= 0.9


def test_outlines_on_silhouettes_and_background_elsewhere(scene, default_frames):
    bg = rgb(NT.params["background"].default).astype(int)
    ink = rgb(NT.params["outline_color"].default).astype(int)
    for img, strict in ((render(scene, supersample=1).images[0].astype(int), True), (default_frames.images[0], False)):
        img = img.astype(int)
        is_bg = (img == bg).all(-1)
        # (not the bottom row: the built-in head's neck runs out of the frame there)
        assert is_bg[0].all() and is_bg[:, 0].all() and is_bg[:, -1].all()
        assert is_bg.mean() > 0.3
        # Walking inward from the silhouette, every row meets ink (AA: a clearly darker pixel) at once.
        dark = (img == ink).all(-1) if strict else img.sum(-1) < 0.6 * bg.sum()
        hits = total = 0
        for y in range(H):
            xs = np.flatnonzero(~is_bg[y])
            if xs.size == 0:
                continue
            for x0, step in ((xs[0], 1), (xs[-1], -1)):
                total += 1
                hits += bool(dark[y, x0 : x0 + 2 * step : step].any())
        assert total > 40 and hits / total > 0.95, hits / total


def test_two_renders_identical(scene, default_frames):
    assert np.array_equal(render(scene).images, default_frames.images)


def test_options_run(scene, tmp_path):
    import imageio.v3 as iio

    bg = np.zeros((30, 40, 3), dtype=np.uint8)
    bg[..., 1] = 200
    iio.imwrite(tmp_path / "bg.png", bg)
    head, anim, meshes = scene
    p = {**NT.default_params(), "width": W, "height": H, "bands": 3, "specular": False, "light_space": "world"}
    p["background_image"] = "bg.png"
    f = Toon().compute(meshes, anim, head, ctx=EvalContext("toon", base_dir=tmp_path), **p)["frames"]
    assert f.images[0, 0, 0].tolist() == [0, 200, 0]
    assert not np.array_equal(f.images[0], render(scene).images[0])


def test_refuses_mismatched_inputs(scene):
    head, anim, meshes = scene
    short = dataclasses.replace(anim, drawing=np.zeros(3, dtype=np.int32))
    with pytest.raises(NodeInputError, match="drawing"):
        Toon().compute(meshes, short, head, **NT.default_params())


def test_frames_travel_through_the_cache_codec(default_frames):
    from hairgraph.data import decode, encode

    back = decode(encode(default_frames))
    assert isinstance(back, Frames) and np.array_equal(back.images, default_frames.images)
    assert np.array_equal(back.frame_image, default_frames.frame_image) and back.fps == 24.0


def test_a_shot_beyond_the_machine_is_refused_with_an_estimate(scene, monkeypatch):
    import hairgraph.limits

    monkeypatch.setattr(hairgraph.limits, "available_memory", lambda: 64 << 20)  # a 64 MiB machine
    with pytest.raises(NodeInputError, match="GiB"):
        render(scene, width=4096, height=4096)


# --- the head's own colours (texture / vertex colours) and per-group hair palettes ---


def _subset(scene, keep):
    """The scene with only the locks ``keep`` (indices), and its head."""
    head, anim, meshes = scene
    keep = list(keep)
    a = dataclasses.replace(
        anim,
        points=anim.points[:, keep],
        boundary=anim.boundary[:, keep],
        lock_ids=tuple(anim.lock_ids[k] for k in keep),
        groups=tuple(anim.groups[k] for k in keep),
        thickness=anim.thickness[keep],
    )
    m = dataclasses.replace(
        meshes,
        vertices=meshes.vertices[:, keep],
        normals=meshes.normals[:, keep],
        lock_ids=a.lock_ids,
        groups=a.groups,
    )
    return head, a, m


def _sphere_head(**fields) -> HeadMesh:
    """A 0.1 m icosphere at the origin, uv from a spherical projection: u = 0.5 at the
    front (+z, toward the camera), u < 0.5 on the -x side (the image's left)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    v = np.asarray(m.vertices, dtype=np.float64)
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    u = np.arctan2(n[:, 0], n[:, 2]) / (2 * np.pi) + 0.5
    vv = np.arcsin(np.clip(n[:, 1], -1, 1)) / np.pi + 0.5
    uv = np.stack([u, vv], axis=1).astype(np.float32)
    fields = {"uv": uv, **fields}
    return HeadMesh(vertices=v, faces=np.asarray(m.faces, dtype=np.int64), name="sphere", **fields)


RED, BLUE = np.array([255, 0, 0], dtype=np.uint8), np.array([0, 0, 255], dtype=np.uint8)


def _half_texture():
    tex = np.empty((64, 128, 3), dtype=np.uint8)
    tex[:, :64] = RED  # u < 0.5
    tex[:, 64:] = BLUE
    return tex


@pytest.fixture(scope="module")
def back_scene(scene):
    """A few back locks only, so the sphere's face is in full view."""
    _, anim, _ = scene
    back = [k for k, g in enumerate(anim.groups) if g == "back"][:3]
    return _subset(scene, back)


def render_head(back_scene, head, **params):
    _, anim, meshes = back_scene
    p = {**NT.default_params(), "width": W, "height": H, "scalp_radius": 0.0, **params}
    return Toon().compute(meshes, anim, head, ctx=EvalContext("toon"), **p)["frames"].images[0]


def _tone_ratio():
    return np.asarray(NT.params["skin_shadow"].default) / np.asarray(NT.params["skin_color"].default)


def _check_banded_halves(plain, img, where_mask=None):
    """Where the flat-skin render is lit skin, ``img`` is pure red or blue; where it is
    skin shadow, red or blue times the tone; red on the left of the head, blue right."""
    lit = (plain == rgb(NT.params["skin_color"].default)).all(-1)
    shd = (plain == rgb(NT.params["skin_shadow"].default)).all(-1)
    assert lit.sum() > 500 and shd.sum() > 500, (lit.sum(), shd.sum())
    r = _tone_ratio()
    red_s, blue_s = np.round(RED * r).astype(int), np.round(BLUE * r).astype(int)

    def near(mask, c):
        return mask & (np.abs(img.astype(int) - c).max(-1) <= 1)

    red_l, blue_l = near(lit, RED.astype(int)), near(lit, BLUE.astype(int))
    red_d, blue_d = near(shd, red_s), near(shd, blue_s)
    assert (red_l | blue_l)[lit].mean() > 0.93 and (red_d | blue_d)[shd].mean() > 0.93
    for m in (red_l, blue_l, red_d, blue_d):  # both colours, each in both bands
        assert m.sum() > 100, [x.sum() for x in (red_l, blue_l, red_d, blue_d)]
    cols = np.flatnonzero((lit | shd).any(axis=0))
    mid = 0.5 * (cols[0] + cols[-1])
    xs = np.arange(img.shape[1])[None, :]
    for m, left in ((red_l, True), (red_d, True), (blue_l, False), (blue_d, False)):
        side = (xs < mid) if left else (xs > mid)
        assert (m & side).sum() / m.sum() > 0.97
    # the shadow band is darker than the lit band, by the skin's tone ratio
    assert img[blue_d][:, 2].mean() < img[blue_l][:, 2].mean() - 40
    assert abs(img[red_d][:, 0].mean() - 255 * r[0]) < 1.5


def test_a_textured_head_shows_its_texture_under_the_bands(back_scene):
    plain = render_head(back_scene, _sphere_head(), supersample=1)
    img = render_head(back_scene, _sphere_head(texture=_half_texture()), supersample=1)
    _check_banded_halves(plain, img)
    # anti-aliased (the default) as well: both colours, on their sides
    aa = render_head(back_scene, _sphere_head(texture=_half_texture()))
    red = (aa[..., 0] > 200) & (aa[..., 2] < 40)
    blue = (aa[..., 2] > 180) & (aa[..., 0] < 40)
    assert red.sum() > 500 and blue.sum() > 500
    assert np.flatnonzero(red.any(0)).mean() < np.flatnonzero(blue.any(0)).mean()


def test_vertex_colours_likewise(back_scene):
    head = _sphere_head()
    vc = np.where((head.vertices[:, 0] < 0)[:, None], RED, BLUE).astype(np.uint8)
    plain = render_head(back_scene, head, supersample=1)
    img = render_head(back_scene, dataclasses.replace(head, vertex_colors=vc), supersample=1)
    _check_banded_halves(plain, img)


def test_three_bands_darken_a_coloured_head_further(back_scene):
    tex = _sphere_head(texture=_half_texture())
    p = {"bands": 3, "supersample": 1, "light": [0.9, 0.3, 0.3]}
    plain = render_head(back_scene, _sphere_head(), **p)
    img = render_head(back_scene, tex, **p)
    deep = (plain == rgb(np.asarray(NT.params["skin_shadow"].default) * 0.72)).all(-1)
    assert deep.sum() > 200
    want = np.round(RED * _tone_ratio() * 0.72)
    assert (np.abs(img[deep].astype(int) - want).max(-1) <= 1).mean() > 0.9


def test_a_skin_coloured_texture_looks_like_the_flat_skin(back_scene):
    skin = np.empty((8, 8, 3), dtype=np.uint8)
    skin[:] = rgb(NT.params["skin_color"].default)
    for ss in (1, 2):
        plain = render_head(back_scene, _sphere_head(), supersample=ss).astype(int)
        img = render_head(back_scene, _sphere_head(texture=skin), supersample=ss).astype(int)
        assert np.abs(img - plain).max() <= 1


def test_no_colours_render_exactly_as_before(scene, back_scene, default_frames):
    # uv alone (no texture, no vertex colours) changes nothing
    assert np.array_equal(render_head(back_scene, _sphere_head()), render_head(back_scene, _sphere_head(uv=None)))
    # the built-in head without its colours: the flat skin tones, exactly the default look
    head, anim, meshes = scene
    bare = dataclasses.replace(head, uv=None, texture=None, vertex_colors=None)
    p = {**NT.default_params(), "width": W, "height": H}
    f = Toon().compute(meshes, anim, bare, ctx=EvalContext("toon"), **p)["frames"]
    if head.texture is None and head.vertex_colors is None:
        assert np.array_equal(f.images, default_frames.images)
    img = render_head(back_scene, _sphere_head(), supersample=1)
    skin = np.stack([rgb(NT.params[n].default) for n in ("skin_color", "skin_shadow", "outline_color", "background")])
    head_px = ~(img == rgb(NT.params["background"].default)).all(-1)
    assert (img[head_px][:, None] == skin[None]).all(-1).any(-1).mean() > 0.95


def test_a_textured_head_renders_alike_in_any_chunking(back_scene):
    # the texture stays on the GPU across a chunk's drawings and is made anew per chunk
    _, anim, meshes = back_scene
    head = _sphere_head(texture=_half_texture())
    p = {**NT.default_params(), "width": W, "height": H, "scalp_radius": 0.0}
    one = Toon().compute(meshes, anim, head, ctx=EvalContext("toon"), **p)["frames"].images
    each = Toon().compute(meshes, anim, head, ctx=EvalContext("toon"), **{**p, "chunk_frames": 1})["frames"].images
    assert one.shape[0] == 2 and np.array_equal(one, each)
    assert np.array_equal(one[0], render_head(back_scene, head))


def test_a_textured_head_is_refused_without_uv(back_scene):
    _, anim, meshes = back_scene
    bad = dataclasses.replace(_sphere_head(texture=_half_texture()), uv=None)
    with pytest.raises(NodeInputError, match="uv"):
        Toon().compute(meshes, anim, bad, **NT.default_params())


GREEN = {"hair_color": [0.1, 0.7, 0.2], "hair_shadow": [0.05, 0.4, 0.1], "hair_highlight": [0.6, 1.0, 0.6]}


def test_group_palette_colours_its_locks_only(scene):
    _, anim, _ = scene
    bangs = [k for k, g in enumerate(anim.groups) if g == "bangs"]
    others = [k for k, g in enumerate(anim.groups) if g != "bangs"]
    assert bangs and others
    flat = {"with_head": False, "supersample": 1, "outline_width": 0.0, "silhouette_width": 0.0}
    img = render(scene, group_colors=[{"group": "bangs", **GREEN}], **flat).images[0]
    green = np.stack([rgb(GREEN[n]) for n in ("hair_color", "hair_shadow", "hair_highlight")])
    brown = np.stack([rgb(NT.params[n].default) for n in ("hair_color", "hair_shadow", "hair_highlight")])
    is_green = (img[:, :, None] == green[None, None]).all(-1).any(-1)
    is_brown = (img[:, :, None] == brown[None, None]).all(-1).any(-1)
    assert is_green.sum() > 300 and is_brown.sum() > 300
    bg = rgb(NT.params["background"].default)
    bangs_only = render(_subset(scene, bangs), group_colors=[{"group": "bangs", **GREEN}], **flat).images[0]
    others_only = render(_subset(scene, others), **flat).images[0]
    assert not (is_green & (bangs_only == bg).all(-1)).any()  # green only where a bangs lock is
    assert not (is_brown & (others_only == bg).all(-1)).any()  # the default only where the others are
    green_ink = np.concatenate([green, rgb(NT.params["outline_color"].default)[None]])  # thin fold lines stay
    assert (bangs_only[(bangs_only != bg).any(-1)][:, None] == green_ink[None]).all(-1).any(-1).all()
    # a field left out keeps the node-wide colour
    part = render(scene, group_colors=[{"group": "bangs", "hair_color": GREEN["hair_color"]}], **flat).images[0]
    assert (part == rgb(GREEN["hair_color"])).all(-1).sum() > 100
    assert not (part == rgb(GREEN["hair_shadow"])).all(-1).any()
    # the default (no entries) is the single palette
    assert np.array_equal(render(scene, group_colors=[], **flat).images[0], render(scene, **flat).images[0])


@pytest.mark.parametrize(
    "entries, match",
    [
        (["bangs"], r"group_colors\[0\]: expected an object"),
        ([{"hair_color": [1, 0, 0]}], r"group_colors\[0\]: 'group'"),
        ([{"group": "bangs", "hair_colour": [1, 0, 0]}], r"group_colors\[0\] \('bangs'\): unknown field.*hair_colour"),
        ([{"group": "bangs", "hair_shadow": [1, 0]}], r"group_colors\[0\] \('bangs'\): 'hair_shadow'"),
        ([{"group": "bangs", "hair_highlight": [1, 2, 0]}], r"'hair_highlight' must be \[r, g, b\]"),
        ([{"group": "bangs"}, {"group": "bangs"}], r"group_colors\[1\] \('bangs'\): .*twice"),
        ([{"group": "bang", **GREEN}], r"group_colors\[0\] \('bang'\): .*no lock in group"),
    ],
)
def test_group_palette_refuses_bad_entries(scene, entries, match):
    head, anim, meshes = scene
    with pytest.raises(NodeInputError, match=match):
        Toon().compute(meshes, anim, head, **{**NT.default_params(), "group_colors": entries})
