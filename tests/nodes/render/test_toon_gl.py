"""render.toon's GL renderer against the numpy reference: the same cel look, faster.

Each scene renders the same jobs twice, with ``render_chunk`` (the GL renderer) and
``render_chunk_reference`` (pyrender code renders shaded by numpy), and compares.

The tolerance, and where differences come from:

- Away from the outlines the two agree to within a level or two nearly everywhere. The
  codes are quantised to 8 bits the same way in both; what is left: N.L computed per
  vertex in float32 on the GPU (float64 in the reference) can round to the other side
  of a code step, moving a band edge by a pixel here and there; the head's colour is
  sampled once per pixel where the reference averages its 4x multisampled head pass.
- On the outlines the GL lines are a little thinner. The reference reads its ids from
  pyrender's 4x multisampled code render: where an object's edge crosses a pixel between
  its samples, the resolved id is a blend of the two, differs from both sides, and
  marks one more pixel of line (about 3/4 of a supersampled pixel more on average, and
  none where the blend rounds to one side, as at the head's edge against the
  background: an artefact of the ids' arithmetic). The GL renderer's ids are exact, so
  its lines have the width the parameters give. Pixels on line borders then differ by
  up to the ink's contrast; the amount of ink is compared separately.

So per drawing (320 x 180, where lines are a large part of the frame): (a) outside the
lines of either image and a pixel around them (about 90% of the frame), at least 99.9%
of pixels within 2 levels per channel (measured: 99.96% to 100%); (b) overall, at least
95% within 3 levels (measured: 95.9% to 99.6%) and a mean absolute difference under 2.5
levels (measured: 0.13 to 2.14, the most at supersample 1, whose lines are not
anti-aliased); (c) the GL lines carry 75% to 100% of the reference's ink (measured: 81%
to 96%).
"""

import dataclasses
import os

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from hairgraph import EvalContext  # noqa: E402
from hairgraph_nodes.common.demo_shot import demo_animation, demo_model  # noqa: E402
from hairgraph_nodes.render import _toon_gl  # noqa: E402
from hairgraph_nodes.render import toon as toon_mod  # noqa: E402
from hairgraph_nodes.render.thickness import Thickness  # noqa: E402
from hairgraph_nodes.render.toon import Toon, render_chunk, render_chunk_reference  # noqa: E402
from tests.nodes.render.test_toon import GREEN, RED, _half_texture, _sphere_head, _subset  # noqa: E402

NT = Toon.__hairgraph_node__
W, H = 320, 180


def _reference_available() -> bool:
    try:
        from hairgraph_nodes.render._toon import CodeRenderer

        CodeRenderer(16, 16).close()
        return True
    except Exception:
        return False


pytestmark = pytest.mark.skipif(
    _toon_gl.unavailable() is not None or not _reference_available(),
    reason="no offscreen OpenGL (EGL) context for the GL renderer and the reference",
)


class _Capture(EvalContext):
    """Runs the node's chunks with the reference and keeps the jobs (handed over as a
    cluster's would be, so they are whole jobs)."""

    chunks_run_here = False

    def map(self, fn, items, on_result=None, **kw):
        self.jobs = list(items)
        out = [render_chunk_reference(j) for j in self.jobs]
        for i, part in enumerate(out):
            if on_result is not None:
                on_result(i, part)
        return out


def _frames(scene, head="scene", base_dir=None, **params):
    """(gl, reference, jobs): gl and reference (N, H, W, 3) uint8, the same jobs rendered both ways."""
    scene_head, anim, meshes = scene
    ctx = _Capture("toon", base_dir=base_dir)
    p = {**NT.default_params(), "width": W, "height": H, **params}
    ref = Toon().compute(meshes, anim, scene_head if head == "scene" else head, ctx=ctx, **p)["frames"].images
    gl = np.concatenate([render_chunk(j) for j in ctx.jobs])
    return gl, ref, ctx.jobs


def _compare(scene, head="scene", base_dir=None, **params):
    """Render black-ink and white-ink versions both ways and check the tolerance above."""
    gl, ref, jobs = _frames(scene, head, base_dir, **{**params, "outline_color": [0.0, 0.0, 0.0]})
    gl_w, ref_w, _ = _frames(scene, head, base_dir, **{**params, "outline_color": [1.0, 1.0, 1.0]})
    for i in range(len(gl)):
        a, b = gl[i].astype(int), ref[i].astype(int)
        d = np.abs(a - b).max(-1)
        # where a pixel holds any ink: it changes with the ink's colour
        ink_gl = np.abs(gl_w[i].astype(int) - a).max(-1)
        ink_ref = np.abs(ref_w[i].astype(int) - b).max(-1)
        away = ~binary_dilation((ink_gl > 0) | (ink_ref > 0), structure=np.ones((3, 3), dtype=bool))
        assert away.mean() > 0.5
        assert (d[away] <= 2).mean() >= 0.999, (i, (d[away] <= 2).mean(), d[away].max())
        assert (d <= 3).mean() >= 0.95, (i, (d <= 3).mean())
        assert np.abs(a - b).mean() < 2.5, (i, np.abs(a - b).mean())
        weight = ink_gl.sum() / max(ink_ref.sum(), 1)
        assert 0.75 <= weight <= 1.0, (i, weight)
    return gl, ref, jobs


@pytest.fixture(scope="module")
def model():
    return demo_model()


def _scene(model, camera_position=(0.0, 0.02, 0.7), target=None, n=4):
    head, hair = model
    anim = demo_animation(hair, n, on_twos=True, width=W, height=H, camera_position=camera_position)
    if target is not None:
        cam = dataclasses.replace(anim.camera, targets=np.tile(np.asarray(target, dtype=np.float64), (n, 1)))
        anim = dataclasses.replace(anim, camera=cam)
    meshes = Thickness().compute(anim, **Thickness.__hairgraph_node__.default_params())["meshes"]
    return head, anim, meshes


@pytest.fixture(scope="module")
def scene(model):
    return _scene(model)


@pytest.fixture(scope="module")
def back_scene(scene):
    _, anim, _ = scene
    return _subset(scene, [k for k, g in enumerate(anim.groups) if g == "back"][:3])


def test_demo_scene_matches_the_reference(scene):
    gl, ref, _ = _compare(scene)
    assert gl.shape == ref.shape == (2, H, W, 3)


@pytest.mark.parametrize(
    "params",
    [
        {"bands": 3, "light": [0.9, 0.3, 0.3]},
        {"specular": False},
        {"supersample": 1},
        {"supersample": 3},
        {"light_space": "world", "outline_width": 6.0, "silhouette_width": 9.0},
    ],
    ids=["3-bands", "specular-off", "supersample-1", "supersample-3", "world-light-wide-lines"],
)
def test_options_match_the_reference(scene, params):
    _compare(scene, **params)


def test_group_palettes_match(scene):
    _compare(scene, group_colors=[{"group": "bangs", **GREEN}])


def test_no_head_matches(scene):
    _compare(scene, head=None)


def test_a_textured_head_matches(back_scene):
    gl, _, _ = _compare(back_scene, head=_sphere_head(texture=_half_texture()), scalp_radius=0.0)
    assert ((gl[0] == RED).all(-1)).sum() > 300  # the texture shows


def test_a_vertex_coloured_head_matches(back_scene):
    head = _sphere_head()
    vc = np.where((head.vertices[:, 0] < 0)[:, None], [255, 0, 0], [0, 0, 255]).astype(np.uint8)
    _compare(back_scene, head=dataclasses.replace(head, vertex_colors=vc), scalp_radius=0.0)


def test_a_background_image_matches(scene, tmp_path):
    import imageio.v3 as iio

    rng = np.random.default_rng(0)
    iio.imwrite(tmp_path / "bg.png", (rng.random((30, 40, 3)) * 255).astype(np.uint8))
    gl, _, _ = _compare(scene, base_dir=tmp_path, background_image="bg.png")
    assert len(np.unique(gl[0, :8, :8].reshape(-1, 3), axis=0)) > 4  # the image, not a flat colour


def test_a_window_cut_by_the_frame_edge_matches(model):
    # looking off to the side: the hair runs out of the frame on the left, top and bottom
    gl, _, jobs = _compare(_scene(model, camera_position=(0.0, 0.02, 0.5), target=(0.2, 0.0, 0.0)))
    s = jobs[0]["supersample"]
    cam = toon_mod.frame_camera(
        jobs[0]["cam_positions"][0], jobs[0]["cam_targets"][0], jobs[0]["cam_ups"][0], 30.0, W * s, H * s
    )
    uv, _ = cam.project(jobs[0]["vertices"][0].reshape(-1, 3))
    assert uv[:, 0].min() < 0  # the window is cut
    assert (gl[0][:, 0] != gl[0][0, -1]).any(-1).any()  # and something is drawn at the edge


def test_a_point_behind_the_camera_matches(model):
    # the camera among the locks: some vertices are behind it, the window is the whole frame
    sc = _scene(model, camera_position=(0.0, 0.05, 0.1))
    head, anim, meshes = sc
    s = NT.params["supersample"].default
    cam = anim.camera.camera(0, W * s, H * s)
    _, depth = cam.project(np.concatenate([meshes.vertices[0].reshape(-1, 3), head.vertices]))
    assert depth.min() < 0
    _compare(sc)


def test_the_same_job_gives_the_same_pixels(scene):
    gl, _, jobs = _frames(scene)
    # the node's own run, its chunks drawing straight into its output, as a cluster's returned chunks
    head, anim, meshes = scene
    p = {**NT.default_params(), "width": W, "height": H}
    here = Toon().compute(meshes, anim, head, ctx=EvalContext("toon"), **p)["frames"].images
    assert np.array_equal(here, gl)
    # a chunk per drawing: render_threads' threads draw them at once, on their two displays
    apart = Toon().compute(meshes, anim, head, ctx=EvalContext("toon"), **{**p, "chunk_frames": 1})["frames"].images
    assert np.array_equal(apart, gl)
    first = render_chunk(jobs[0])
    assert np.array_equal(first, render_chunk(jobs[0]))
    assert np.array_equal(first, np.concatenate([render_chunk({**jobs[0], **_one(jobs[0], i)}) for i in range(2)]))


def test_a_kept_renderer_draws_as_a_fresh_one_after_another_shot(scene):
    # a thread keeps its renderer for the next chunk of the same shot (an edit redraws a
    # drawing or two); another shot in between must leave nothing behind
    gl, _, jobs = _frames(scene)
    _, _, other_jobs = _frames(scene, outline_color=[1.0, 1.0, 1.0], supersample=1)
    assert jobs[0]["shot"] != other_jobs[0]["shot"]
    again = render_chunk(jobs[0])  # this thread's renderer was made for the other shot meanwhile
    assert np.array_equal(again, gl[: len(again)])
    assert np.array_equal(render_chunk(jobs[0]), again)  # and kept for this one now
    assert np.array_equal(render_chunk({**jobs[0], "shot": None}), again)  # a renderer of its own, not kept


_PER_DRAWING = ("vertices", "normals", "cam_positions", "cam_targets", "cam_ups", "fov_deg", "head_pose")


def _one(job, i):
    return {k: job[k][i : i + 1] for k in _PER_DRAWING}


def test_a_turning_head_matches_and_no_drawing_depends_on_the_one_before(model):
    """The head is drawn once while the camera and its pose stay and copied into each
    drawing: a turning head, a moving camera and a pose that comes back all give each
    drawing the pixels it has alone (and the reference's, within the tolerance)."""
    from scipy.spatial.transform import Rotation

    head, anim, meshes = _scene(model, n=6)  # on twos: drawings 0, 2, 4
    pose = np.array(anim.head_pose, dtype=np.float64)
    turn = Rotation.from_euler("y", [[0.0], [0.0], [8.0], [8.0], [16.0], [16.0]], degrees=True).as_matrix()
    pose[:, :3, :3] = turn @ pose[:, :3, :3]
    gl, _, jobs = _compare((head, dataclasses.replace(anim, head_pose=pose.astype(np.float32)), meshes))
    assert len(jobs) == 1 and len(gl) == 3 and not np.array_equal(gl[0], gl[1])
    job = jobs[0]
    # a drawing again (its head kept), the first pose after another, the camera moved
    order = [0, 0, 1, 0, 2, 2]
    mixed = {**job, **{k: np.asarray(job[k])[order] for k in _PER_DRAWING}}
    mixed["cam_positions"] = np.array(mixed["cam_positions"])
    mixed["cam_positions"][5] += [0.03, 0.0, 0.0]
    got = render_chunk(mixed)
    alone = [render_chunk({**mixed, **_one(mixed, i)})[0] for i in range(len(order))]
    assert all(np.array_equal(g, a) for g, a in zip(got, alone))
    assert np.array_equal(got[1], gl[0]) and np.array_equal(got[3], gl[0]) and np.array_equal(got[4], gl[2])
    assert not np.array_equal(got[5], got[4])


def test_without_gl_the_node_warns_and_draws_with_the_reference(scene, monkeypatch):
    head, anim, meshes = scene
    p = {**NT.default_params(), "width": W, "height": H}
    want = Toon().compute(meshes, anim, head, ctx=_Capture("toon"), **p)["frames"].images

    def no_context():
        raise _toon_gl.GLUnavailable("no EGL here (test)")

    monkeypatch.setattr(_toon_gl, "context", no_context)
    ctx = EvalContext("toon")
    got = Toon().compute(meshes, anim, head, ctx=ctx, **p)["frames"].images
    assert np.array_equal(got, want)
    assert len(ctx.warnings) == 1 and "no EGL here" in ctx.warnings[0] and "slower" in ctx.warnings[0]


def test_outlines_beyond_the_gl_renderer_fall_back(scene):
    style = dataclasses.replace(
        toon_mod.ToonStyle(), outline_width=20.0, silhouette_width=20.0
    )  # at 8192 lines and supersample 4: radii of hundreds of pixels
    assert "radius" in _toon_gl.unavailable(style, 4, 8192)
    assert _toon_gl.unavailable(style, 2, 720) is None


def test_the_render_threads_draw_on_displays_of_their_own():
    import ctypes
    import threading

    pool = _toon_gl.render_threads()
    n = pool._max_workers
    meet = threading.Barrier(n, timeout=30)  # one task per thread

    def display(_):
        meet.wait()
        return ctypes.cast(_toon_gl.context()._display, ctypes.c_void_p).value

    displays = list(pool.map(display, range(n)))
    assert len(set(displays)) == n
