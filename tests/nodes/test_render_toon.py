"""render.toon: a known scene renders as cel animation: few flat tones, outlines, background."""

import dataclasses
import os

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from hairgraph import EvalContext, NodeInputError  # noqa: E402
from hairgraph.types.render import Frames  # noqa: E402
from hairgraph_nodes.render._demo import demo_animation, demo_model  # noqa: E402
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
        assert is_bg[0].all() and is_bg[-1].all() and is_bg[:, 0].all() and is_bg[:, -1].all()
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
