"""The render benchmark: seconds per drawing of ``render.toon`` at 1280x720 on the demo
scene, against a plain pyrender FLAT render of the same meshes at the same size.

The demo-like scene is the built-in head with the default layout (31 locks of 16
links) swaying, seen from the front (``hairgraph_nodes.common.demo_shot``); ``render.thickness`` and
``render.toon`` run as the pipeline runs them. The baseline is what a user would write
for "draw these meshes": per drawing a pyrender Scene with the locks and the head as one
mesh each (vertex colours), an IntrinsicsCamera from the same ``Camera``, and
``OffscreenRenderer.render(scene, flags=FLAT)`` reading colour and depth back, the
renderer made once. The issue's bound is render.toon at most 2.5x that baseline,
measured in the same run. Nothing is written to disk. Used by ``hairgraph bench
pipeline``; returns the bench format's ``results``, ``ratios`` and ``info``.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np


def _flat_renderer(head, meshes, anim, width: int, height: int):
    """The baseline: a function drawing drawing i (pyrender FLAT, colour + depth back)."""
    import pyrender

    from hairgraph_nodes.common.clip_planes import Z_FAR, Z_NEAR
    from hairgraph_nodes.render.toon import Toon, frame_camera

    defaults = Toon.__hairgraph_node__.default_params()
    hair_rgba = np.array([*defaults["hair_color"], 1.0], dtype=np.float32)
    skin_rgba = np.array([*defaults["skin_color"], 1.0], dtype=np.float32)
    k, v = meshes.vertices.shape[1:3]
    lock_faces = (np.asarray(meshes.faces)[None] + (np.arange(k) * v)[:, None, None]).reshape(-1, 3)
    hv, hf = np.asarray(head.vertices, dtype=np.float64), np.asarray(head.faces)
    renderer = pyrender.OffscreenRenderer(width, height)
    cams = anim.camera

    def draw(i: int):
        scene = pyrender.Scene(bg_color=[*defaults["background"], 1.0])
        locks = pyrender.Primitive(
            positions=meshes.vertices[i].reshape(-1, 3),
            color_0=np.tile(hair_rgba, (k * v, 1)),
            indices=lock_faces,
            mode=pyrender.GLTF.TRIANGLES,
        )
        pose = np.asarray(anim.head_pose[i], dtype=np.float64)
        skin = pyrender.Primitive(
            positions=(hv @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32),
            color_0=np.tile(skin_rgba, (len(hv), 1)),
            indices=hf,
            mode=pyrender.GLTF.TRIANGLES,
        )
        scene.add(pyrender.Mesh([locks]))
        scene.add(pyrender.Mesh([skin]))
        cam = frame_camera(cams.positions[i], cams.targets[i], cams.ups[i], float(cams.fov_deg[i]), width, height)
        f = cam.focal_pixels()
        scene.add(
            pyrender.IntrinsicsCamera(fx=f, fy=f, cx=0.5 * width, cy=0.5 * height, znear=Z_NEAR, zfar=Z_FAR),
            pose=cam.gl_pose(),
        )
        return renderer.render(scene, flags=pyrender.RenderFlags.FLAT)

    return draw, renderer


def render_bench(repeats: int = 3, frames: int = 8, width: int = 1280, height: int = 720) -> tuple[dict, dict, dict]:
    """(results, ratios, info): results {"render_toon_WxH", "render_flat_WxH",
    "render_thickness"}: {"seconds", "rate", "unit", "repeats"}, medians over ``repeats``
    runs of ``frames`` distinct drawings each, seconds per drawing; ratios
    {"render_toon_WxH/render_flat_WxH"}: render.toon over the baseline (the issue's bound:
    2.5); info: the renderer render.toon used and the scene. Each repeat times the three
    one after another (so a busy machine slows them alike), after one untimed warm-up
    (the OpenGL contexts, shader compiles)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from hairgraph import EvalContext
    from hairgraph_nodes.common.demo_shot import demo_animation, demo_model
    from hairgraph_nodes.render import _toon_gl
    from hairgraph_nodes.render.thickness import Thickness
    from hairgraph_nodes.render.toon import Toon

    head, model = demo_model()
    anim = demo_animation(model, frames, width=width, height=height)
    tp = Thickness.__hairgraph_node__.default_params()
    rp = {**Toon.__hairgraph_node__.default_params(), "width": width, "height": height}
    ctx = EvalContext("bench.render")
    meshes = Thickness().compute(anim, **tp)["meshes"]
    flat, renderer = _flat_renderer(head, meshes, anim, width, height)
    try:
        Toon().compute(meshes, anim, head, ctx=ctx, **rp)  # warm-up
        flat(0)
        thick, toon, base = [], [], []
        for _ in range(max(1, int(repeats))):
            t0 = time.perf_counter()
            meshes = Thickness().compute(anim, **tp)["meshes"]
            t1 = time.perf_counter()
            Toon().compute(meshes, anim, head, ctx=ctx, **rp)
            t2 = time.perf_counter()
            for i in range(frames):
                flat(i)
            t3 = time.perf_counter()
            thick.append((t1 - t0) / frames)
            toon.append((t2 - t1) / frames)
            base.append((t3 - t2) / frames)
    finally:
        renderer.delete()

    def entry(samples):
        s = statistics.median(samples)
        return {"seconds": s, "rate": 1.0 / s if s > 0 else float("inf"), "unit": "frames/s", "repeats": len(samples)}

    size = f"{width}x{height}"
    results = {
        f"render_toon_{size}": entry(toon),
        f"render_flat_{size}": entry(base),
        "render_thickness": entry(thick),
    }
    ratios = {
        f"render_toon_{size}/render_flat_{size}": results[f"render_toon_{size}"]["seconds"]
        / results[f"render_flat_{size}"]["seconds"]
    }
    why = _toon_gl.unavailable()
    info = {
        "render_scene": f"demo head, {model.n_locks} locks, {frames} drawings at {size}",
        "render_toon_renderer": "GL" if why is None else f"numpy reference ({why})",
        "render_gl_device": _toon_gl.context().renderer if why is None else None,
        "render_toon_bound": 2.5,
    }
    return results, ratios, info
