"""The ``render.toon`` node: cel-shaded frames of the head and the locks.

It owns the node's parameters (the per-group hair palettes' validation included),
the scene data of the shot (lock and head vertices, the head's own colours, texture or
vertex colours, one per face corner), the chunking of drawings into tasks, and which
renderer draws a chunk: ``_toon_gl.ToonGL`` (the shading, outlines and filtering in
OpenGL, only the output image read back) or, where no OpenGL context can start, the
numpy reference (``render_chunk_reference``: pyrender code renders shaded by
``_toon.shade``), which the tests compare the fast one against. The camera is the
project's one pinhole ``Camera``.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.limits import check_memory
from hairgraph.types import Animation, Camera, HeadMesh
from hairgraph.types.animation import CameraError
from hairgraph.types.render import Frames, ThicknessMeshes

from ..common.digest import digest
from ._toon import (
    FIRST_LOCK_ID,
    HEAD_ID,
    SCALP_ID,
    CodeRenderer,
    HeadPaint,
    ToonStyle,
    code_colours,
    line_radii,
    lock_tangents,
    palette,
    scalp_faces,
    shade,
    window,
)
from ._toon_gl import GLUnavailable, ToonGL, drop_kept_renderer, kept_renderer, render_threads, unavailable


def _colour(doc: str, default: list) -> Param:
    return Param(default, kind="color", size=3, min=0.0, max=1.0, doc=doc)


def _head_normals(head: HeadMesh) -> np.ndarray:
    """(V, 3) float64 unit area-weighted vertex normals of the head."""
    v, f = np.asarray(head.vertices, dtype=np.float64), np.asarray(head.faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = twice the area
    n = np.zeros_like(v)
    for c in range(3):
        np.add.at(n, f[:, c], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)


_GROUP_FIELDS = ("hair_color", "hair_shadow", "hair_highlight")


def _group_colours(entries, groups: tuple, style_hair: tuple) -> np.ndarray | None:
    """The ``group_colors`` param -> (K, 3, 3) float64 lit / shadow / highlight RGB per
    lock (the node-wide colours where no entry names the lock's group, or an entry
    leaves a field out), or None when there are no entries.

    entries: list of {"group": str, and any of "hair_color", "hair_shadow",
        "hair_highlight": [r, g, b] in [0, 1]}; groups: the Animation's K group names;
    style_hair: the node-wide (hair, hair_shadow, hair_highlight) colours
    """
    if not entries:
        return None
    known = sorted(set(groups))
    base = np.asarray(style_hair, dtype=np.float64)  # (3, 3)
    by_group: dict[str, np.ndarray] = {}
    for i, e in enumerate(entries):
        where = f"group_colors[{i}]"
        if not isinstance(e, dict):
            raise NodeInputError(
                f"{where}: expected an object {{'group': ..., 'hair_color': [r, g, b], ...}}, got {e!r}"
            )
        g = e.get("group")
        if not isinstance(g, str) or not g:
            raise NodeInputError(f"{where}: 'group' must be a group name (one of {known}), got {g!r}")
        where = f"group_colors[{i}] ({g!r})"
        extra = sorted(set(e) - {"group", *_GROUP_FIELDS})
        if extra:
            raise NodeInputError(f"{where}: unknown field(s) {extra}; expected 'group' and {list(_GROUP_FIELDS)}")
        if g in by_group:
            raise NodeInputError(f"{where}: the group {g!r} is given twice")
        if g not in known:
            raise NodeInputError(f"{where}: the animation has no lock in group {g!r} (its groups: {known})")
        colours = base.copy()
        for j, field in enumerate(_GROUP_FIELDS):
            if field not in e:
                continue
            c = e[field]
            ok = (
                isinstance(c, (list, tuple))
                and len(c) == 3
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 <= x <= 1.0 for x in c)
            )
            if not ok:
                raise NodeInputError(f"{where}: '{field}' must be [r, g, b] with each in 0..1, got {c!r}")
            colours[j] = c
        by_group[g] = colours
    return np.stack([by_group.get(g, base) for g in groups])


def _head_paint(head: HeadMesh, faces: np.ndarray) -> dict | None:
    """The head's own colours per face corner, for ``HeadPaint``, or None (flat skin).

    faces: (F, 3) int64; returns {"uv": (3F, 2) float32, "texture": (H, W, 3) uint8}
    when the head has a texture, else {"colours": (3F, 4) float32 RGBA} when it has
    vertex colours
    """
    n_v = len(head.vertices)
    if head.texture is not None:
        tex = np.asarray(head.texture)
        if tex.ndim != 3 or tex.shape[2] not in (3, 4) or tex.dtype != np.uint8 or min(tex.shape[:2]) < 1:
            raise NodeInputError(f"head {head.name!r}: texture must be (H, W, 3) uint8, got {tex.shape} {tex.dtype}")
        if head.uv is None:
            raise NodeInputError(f"head {head.name!r}: has a texture but no uv to map it with")
        uv = np.asarray(head.uv, dtype=np.float32)
        if uv.shape != (n_v, 2) or not np.isfinite(uv).all():
            raise NodeInputError(f"head {head.name!r}: uv must be ({n_v}, 2) finite, got {uv.shape}")
        return {"uv": uv[faces].reshape(-1, 2), "texture": np.ascontiguousarray(tex[..., :3])}
    if head.vertex_colors is not None:
        vc = np.asarray(head.vertex_colors)
        if vc.shape != (n_v, 3) or not np.issubdtype(vc.dtype, np.integer):
            raise NodeInputError(
                f"head {head.name!r}: vertex_colors must be ({n_v}, 3) uint8, got {vc.shape} {vc.dtype}"
            )
        rgba = np.ones((n_v, 4), dtype=np.float32)
        rgba[:, :3] = np.clip(vc, 0, 255) / 255.0
        return {"colours": rgba[faces].reshape(-1, 4)}
    return None


def _load_background(path: str, width: int, height: int, ctx) -> np.ndarray:
    """(height, width, 3) uint8 from an image file, resized to fill the frame."""
    import imageio.v3 as iio
    from PIL import Image

    p = ctx.resolve_input(path)
    try:
        img = np.asarray(iio.imread(p))
    except Exception as e:  # every plugin raises its own kind: all mean "unreadable"
        raise NodeInputError(f"background_image {path!r}: cannot read it ({type(e).__name__}: {e})") from None
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise NodeInputError(f"background_image {path!r}: expected an RGB image, got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(img.astype(np.float64) / max(float(img.max()), 1.0) * 255.0, 0, 255).astype(np.uint8)
    pil = Image.fromarray(np.ascontiguousarray(img[..., :3])).resize((width, height), Image.Resampling.LANCZOS)
    return np.asarray(pil, dtype=np.uint8)


# version 3: the GL renderer (lines differ slightly from version 2's, see _toon_gl); params unchanged
@node("render.toon", version=3, category="Render", frame_aware=True, migrations={2: lambda p: dict(p)})
class Toon:
    """Cel-shade the shot: flat tone bands, a hair highlight band, black outlines.

    OpenGL draws the head (posed per frame) and the lock meshes offscreen (EGL);
    each pixel gets the lit, shadow (and with 3 bands a deep shadow) colour of its
    object by thresholds on N.L from the light, locks an optional crisp highlight
    band, and outlines are drawn on silhouettes, between locks and where a lock folds
    over itself. Rendered at ``supersample`` x the size and box-filtered down
    (anti-aliasing). A head with its own colours (a texture with uv, or vertex
    colours) keeps them: the bands multiply them (lit: the colour; shadow: times
    skin_shadow / skin per channel; deep: that times 0.72) instead of painting flat
    skin. ``group_colors`` gives the locks of a group their own palette. The camera
    is the Animation's per-frame camera (vertical field of view kept; the aspect is
    this node's width / height). Each distinct drawing is rendered once and held
    frames reuse it. An evaluation of some frames only draws the drawings they show;
    every drawing is kept by the digest of what it is made of, so one drawn for any
    earlier request (or left unchanged by an edit) is not drawn again.
    """

    meshes = In(ThicknessMeshes, doc="the lock meshes from render.thickness")
    animation = In(Animation, doc="the shot: camera, head pose and drawings per frame")
    head = In(HeadMesh, optional=True, doc="the head, head space; posed by the Animation's head_pose")
    width = Param(1280, min=16, max=8192, unit="px", doc="image width")
    height = Param(720, min=16, max=8192, unit="px", doc="image height")
    supersample = Param(2, min=1, max=4, doc="render at this many times the size and filter down (anti-aliasing)")
    light = Param([-0.5, 0.8, 0.6], min=-1e3, max=1e3, doc="direction toward the light")
    light_space = Param("camera", choices=("camera", "world"), doc="camera: the light turns with the camera")
    bands = Param(2, choices=(2, 3), doc="tone bands: lit and shadow, or also a deep shadow")
    shadow_threshold = Param(0.1, min=-1.0, max=1.0, doc="N.L below this is shadow")
    deep_threshold = Param(-0.5, min=-1.0, max=1.0, doc="N.L below this is deep shadow (3 bands)")
    specular = Param(True, doc="a crisp highlight band across the hair")
    specular_width = Param(0.07, min=0.0, max=1.0, doc="highlight where |hair direction . half vector| < this")
    hair_color = _colour("hair, lit", [0.55, 0.33, 0.22])
    hair_shadow = _colour("hair, in shadow", [0.35, 0.19, 0.15])
    hair_highlight = _colour("hair highlight band", [0.86, 0.64, 0.47])
    group_colors = Param(
        [],
        kind="list",
        doc='per-group hair palettes: [{"group": "bangs", "hair_color": [r, g, b], "hair_shadow": [...], '
        '"hair_highlight": [...]}, ...]; a field left out keeps the node-wide colour',
    )
    skin_color = _colour("head, lit (a textured or vertex-coloured head: its own colour)", [1.0, 0.88, 0.78])
    skin_shadow = _colour("head, in shadow (a coloured head: its colour times skin_shadow / skin)", [0.92, 0.68, 0.6])
    outline_color = _colour("outlines", [0.0, 0.0, 0.0])
    outline_width = Param(
        2.0, min=0.0, max=20.0, unit="px", doc="lines between locks and on folds (pixels at 720 lines, scaled)"
    )
    silhouette_width = Param(
        3.0, min=0.0, max=20.0, unit="px", doc="lines against the background (pixels at 720 lines, scaled)"
    )
    depth_edge = Param(0.004, min=1e-5, max=1.0, scale="log", doc="fold-line sensitivity (relative inverse-depth kink)")
    background = _colour("background colour", [0.86, 0.92, 0.98])
    background_image = Param("", kind="path", doc="optional image behind everything (resized to fill)")
    scalp_radius = Param(
        0.03, min=0.0, max=1.0, unit="m", doc="paint the head this near the lock roots in the hair's shadow (0: off)"
    )
    chunk_frames = Param(12, min=1, max=100_000, doc="drawings per chunk of work (a task on a cluster)")
    frames = Out(Frames, doc="each distinct drawing once, and the drawing each frame shows")

    def input_frames(self, params: dict, frames: tuple) -> list[int]:
        """The frames asked for and the shot's first: the scalp is painted where the
        roots sit on the head in frame 0, so that every drawing has the same scalp."""
        return sorted({0, *frames})

    def compute(self, meshes, animation, head=None, *, ctx=None, **p) -> dict:
        w, h, s = int(p["width"]), int(p["height"]), int(p["supersample"])
        t_n, k_n = animation.n_frames, meshes.n_locks
        if (meshes.frame_numbers is None and meshes.n_frames != t_n) or len(animation.lock_ids) != k_n:
            raise NodeInputError(
                f"meshes ({meshes.n_frames} frames x {k_n} locks) and animation ({t_n} frames x "
                f"{len(animation.lock_ids)} locks) do not match"
            )
        if k_n + FIRST_LOCK_ID > SCALP_ID:
            raise NodeInputError(f"{k_n} locks: at most {SCALP_ID - FIRST_LOCK_ID} can be rendered")
        cams = animation.camera
        if cams.n_frames != t_n:
            raise NodeInputError(f"the camera track has {cams.n_frames} frames, the animation {t_n}")
        drawing = np.asarray(animation.drawing, dtype=np.int64)
        if drawing.shape != (t_n,) or (t_n and (drawing.min() < 0 or drawing.max() >= t_n)):
            raise NodeInputError(f"animation.drawing must be ({t_n},) frame numbers in 0..{t_n - 1}")
        light = np.asarray(p["light"], dtype=np.float64)
        if not np.linalg.norm(light) > 0:
            raise NodeInputError("light: the direction is zero")
        light /= np.linalg.norm(light)
        style = ToonStyle(
            light=tuple(light),
            light_space=p["light_space"],
            bands=int(p["bands"]),
            shadow_threshold=p["shadow_threshold"],
            deep_threshold=p["deep_threshold"],
            specular=bool(p["specular"]),
            specular_width=p["specular_width"],
            hair=tuple(p["hair_color"]),
            hair_shadow=tuple(p["hair_shadow"]),
            hair_highlight=tuple(p["hair_highlight"]),
            skin=tuple(p["skin_color"]),
            skin_shadow=tuple(p["skin_shadow"]),
            outline=tuple(p["outline_color"]),
            outline_width=p["outline_width"],
            silhouette_width=p["silhouette_width"],
            depth_edge=p["depth_edge"],
        )
        groups = tuple(animation.groups)
        if p["group_colors"] and len(groups) != k_n:
            raise NodeInputError(f"group_colors: animation.groups has {len(groups)} names for {k_n} locks")
        lock_colours = _group_colours(p["group_colors"], groups, (style.hair, style.hair_shadow, style.hair_highlight))
        pal = palette(style, k_n, lock_colours)
        if p["background_image"]:
            bg = _load_background(p["background_image"], w, h, ctx)
        else:
            bg = np.empty((h, w, 3), dtype=np.uint8)
            bg[:] = np.clip(np.round(np.asarray(p["background"]) * 255.0), 0, 255).astype(np.uint8)

        sides = _ring_sides(meshes)
        faces = np.asarray(meshes.faces, dtype=np.int64)
        v_n = meshes.vertices.shape[2]
        lock_faces = (faces[None] + (np.arange(k_n) * v_n)[:, None, None]).reshape(-1, 3)
        lock_ids = np.repeat(FIRST_LOCK_ID + np.arange(k_n), v_n)
        if head is not None:
            hv = np.asarray(head.vertices, dtype=np.float64)
            hn = _head_normals(head)
            hf = np.asarray(head.faces, dtype=np.int64)
            head_ids = np.full(len(hf), HEAD_ID)
            paint = _head_paint(head, hf)
            if p["scalp_radius"] > 0:
                pose0 = np.asarray(animation.head_pose[0], dtype=np.float64)
                roots = (np.asarray(animation.points[0, :, 0], dtype=np.float64) - pose0[:3, 3]) @ pose0[:3, :3]
                head_ids[scalp_faces(hv, hf, roots, p["scalp_radius"])] = SCALP_ID
            # one vertex per face corner: an id is flat across its face, never blended
            hv, hn, head_ids = hv[hf].reshape(-1, 3), hn[hf].reshape(-1, 3), np.repeat(head_ids, 3)
            hf = np.arange(len(hv)).reshape(-1, 3) + k_n * v_n
            all_faces = np.concatenate([lock_faces, hf]).astype(np.int32)
        else:
            all_faces = lock_faces.astype(np.int32)
            paint = None

        # The frames asked for (all, or a frame request's), the drawings they show, and
        # each frame's image among those; a frame not asked for has none (-1).
        wanted = ctx.shot_frames(t_n) if ctx is not None else np.arange(t_n)
        uniq, shown = np.unique(drawing[wanted], return_inverse=True)
        frame_image = np.full(t_n, -1, dtype=np.int64)
        frame_image[wanted] = shown
        try:
            rows = meshes.rows(uniq)
        except ValueError as e:
            raise NodeInputError(str(e)) from None
        for d in uniq:  # refuse a camera looking nowhere here, not inside a worker
            try:
                cams.camera(int(d), w * s, h * s).basis(where=f"the camera at frame {int(d)}")
            except CameraError as e:
                raise NodeInputError(str(e)) from None
        check_memory(  # the frames, one supersampled pass's buffers, the head's texture
            len(uniq) * h * w * 3
            + (w * s) * (h * s) * 64
            + (0 if paint is None or "texture" not in paint else paint["texture"].size * 3),
            f"{len(uniq)} drawings of {w}x{h}",
            "render fewer frames or smaller",
        )
        common = {
            "width": w,
            "height": h,
            "supersample": s,
            "style": style,
            "palette": pal,
            "background": bg,
            "sides": sides,
            "faces": all_faces,
            "lock_ids": lock_ids,
            "head_vertices": hv if head is not None else None,
            "head_normals": hn if head is not None else None,
            "head_ids": head_ids if head is not None else None,
            "head_paint": paint,
        }
        # Each drawing is a piece of its own, found by the digest of everything it is made
        # of: any request that drew it before (another frame range, the shot before a
        # change of c that left this drawing's poses as they were) hands it back.
        # The output array, filled as pieces are found and as chunks finish.
        stacked = np.empty((len(uniq), h, w, 3), dtype=np.uint8)
        found = np.zeros(len(uniq), dtype=bool)
        digests = [None] * len(uniq)
        shot = None
        if ctx is not None:
            shot = _shot_digest(common, head is not None)
            for i, (d, r) in enumerate(zip(uniq.tolist(), rows.tolist())):
                digests[i] = _drawing_digest(shot, meshes, r, cams, animation.head_pose, d)
                piece = ctx.lookup_piece(digests[i])
                if piece is not None:
                    stacked[i], found[i] = piece, True
        todo = np.flatnonzero(~found)
        step = int(p["chunk_frames"])
        chunks = [todo[i : i + step] for i in range(0, len(todo), step)]
        jobs = [
            {
                **common,
                "shot": shot.hex() if shot is not None else None,  # a GL thread's renderer is kept per shot
                "vertices": meshes.vertices[rows[c]],
                "normals": meshes.normals[rows[c]],
                "cam_positions": cams.positions[uniq[c]],
                "cam_targets": cams.targets[uniq[c]],
                "cam_ups": cams.ups[uniq[c]],
                "fov_deg": cams.fov_deg[uniq[c]],
                "head_pose": animation.head_pose[uniq[c]],
            }
            for c in chunks
        ]

        # In this process a chunk draws straight into the output (a cluster's chunks come
        # back as arrays): fresh memory is slow to touch on a virtual machine, and a
        # shot's drawings are hundreds of MB.
        here = ctx is None or ctx.chunks_run_here
        views = [[stacked[i] for i in c] for c in chunks] if here else None

        def keep(j: int, part) -> None:  # as each chunk finishes: a cancel loses only those in flight
            for i, image in zip(chunks[j], part):
                if not here:
                    stacked[i] = image
                if ctx is not None:
                    ctx.store_piece(digests[i], stacked[i])

        if ctx is None:
            for j, job in enumerate(jobs):
                keep(j, render_chunk(job, out=views[j]))
        else:
            why = unavailable(style, s, h, w)
            if why is not None and jobs:
                ctx.warn(
                    f"the GL renderer cannot start here ({why}): drawing with the numpy reference, several times slower"
                )
            message = f"{len(todo)} of {len(uniq)} drawings"
            if here:  # the chunks by number, each with its views of the output
                ctx.map(
                    lambda j: render_chunk(jobs[j], out=views[j]),
                    range(len(jobs)),
                    label="drawings",
                    message=message,
                    on_result=keep,
                    local_pool=render_threads() if why is None else None,
                )
            else:
                ctx.map(render_chunk, jobs, label="drawings", message=message, on_result=keep)
        frames = Frames(
            images=stacked,
            frame_image=frame_image.astype(np.int32),
            fps=float(animation.fps),
            image_keys=tuple(digests) if ctx is not None else None,
        )
        return {"frames": frames}


def _shot_digest(common: dict, with_head: bool) -> bytes:
    """SHA-256 of what every drawing of the shot shares: size, style, palette, background,
    topology, ids, the head and its colours (the ``common`` part of a chunk's job)."""
    return bytes.fromhex(digest(common, prefix=b"toon-shot|" + (b"head" if with_head else b"no head")))


def _drawing_digest(shot: bytes, meshes: ThicknessMeshes, row: int, cams, head_pose, frame: int) -> str:
    """The digest of one drawing: the shot's, its lock meshes, its camera, its head pose."""
    parts = (
        meshes.vertices[row],
        meshes.normals[row],
        cams.positions[frame],
        cams.targets[frame],
        cams.ups[frame],
        np.float64(cams.fov_deg[frame]),
        head_pose[frame],
    )
    return digest(*(np.asarray(a) for a in parts), prefix=shot)


def render_chunk(job: dict, out: list | None = None):
    """Render one chunk of drawings (module-level, so a Dask worker can run it) with the
    GL renderer, or with the numpy reference where it cannot start (same job, same
    output, pixels within the tolerance tests/nodes/render/test_toon_gl.py states; the
    node warns when it cannot start where the node runs, a worker falls back silently).

    job: vertices, normals (N, K, V, 3); cam_positions, cam_targets, cam_ups (N, 3);
        fov_deg (N,); head_pose (N, 4, 4); and the shot's width, height, supersample,
        style, palette, background, sides, faces, lock_ids, head_vertices, head_normals,
        head_ids, head_paint (None, or ``HeadPaint``'s arguments: the head's own colours
        per face corner)
    out: N (height, width, 3) uint8 arrays to draw into (then returned), or None
    returns: (N, height, width, 3) uint8, the same pixels whichever process of one machine renders them
    """
    w, h, s = job["width"], job["height"], job["supersample"]
    hv = job["head_vertices"]

    def make() -> ToonGL:
        return ToonGL(
            w,
            h,
            s,
            job["style"],
            job["palette"],
            job["background"],
            job["faces"],
            job["lock_ids"],
            job["sides"],
            hv,
            job["head_normals"],
            job["head_ids"],
            job.get("head_paint") if hv is not None else None,
        )

    try:
        renderer, kept = kept_renderer(job.get("shot"), make)
    except GLUnavailable:
        return render_chunk_reference(job, out)
    n = len(job["fov_deg"])
    images = np.empty((n, h, w, 3), dtype=np.uint8) if out is None else out
    try:
        for i in range(n):
            fov = float(job["fov_deg"][i])
            camera = frame_camera(job["cam_positions"][i], job["cam_targets"][i], job["cam_ups"][i], fov, w * s, h * s)
            pose = job["head_pose"][i] if hv is not None else None
            renderer.render(job["vertices"][i], job["normals"][i], camera, pose, out=images[i])
    except BaseException:
        if kept:
            drop_kept_renderer()
        raise
    finally:
        if not kept:
            renderer.close()
    return images


def render_chunk_reference(job: dict, out: list | None = None):
    """``render_chunk`` by the numpy reference: pyrender FLAT renders of the code
    colours (and of the head's own colours) shaded by ``_toon.shade``. Same job, same
    ``out``, same output shape; several times slower."""
    w, h, s, style = job["width"], job["height"], job["supersample"], job["style"]
    hv, hn = job["head_vertices"], job["head_normals"]
    paint = HeadPaint(**job["head_paint"]) if job.get("head_paint") and hv is not None else None
    n = len(job["fov_deg"])
    images = np.empty((n, h, w, 3), dtype=np.uint8) if out is None else out
    light = np.asarray(style.light, dtype=np.float64)
    renderer = CodeRenderer(w * s, h * s)
    try:
        for i in range(n):
            fov = float(job["fov_deg"][i])
            camera = frame_camera(job["cam_positions"][i], job["cam_targets"][i], job["cam_ups"][i], fov, w * s, h * s)
            pose = camera.gl_pose()
            to_light = pose[:3, :3] @ light if style.light_space == "camera" else light
            verts = np.asarray(job["vertices"][i], dtype=np.float64)  # (K, V, 3)
            nrm = np.asarray(job["normals"][i], dtype=np.float64)
            tan = lock_tangents(verts, job["sides"])
            view = pose[:3, 3] - verts
            view /= np.maximum(np.linalg.norm(view, axis=-1, keepdims=True), 1e-12)
            half = to_light + view
            half /= np.maximum(np.linalg.norm(half, axis=-1, keepdims=True), 1e-12)
            hl = 1.0 - np.abs((tan * half).sum(-1))
            codes = [code_colours((nrm @ to_light).ravel(), hl.ravel(), job["lock_ids"])]
            positions = [verts.reshape(-1, 3)]
            if hv is not None:
                hp = np.asarray(job["head_pose"][i], dtype=np.float64)
                positions.append(hv @ hp[:3, :3].T + hp[:3, 3])
                normal_m = np.linalg.inv(hp[:3, :3]).T  # normals under a general affine pose
                hnw = hn @ normal_m.T
                hnw /= np.maximum(np.linalg.norm(hnw, axis=1, keepdims=True), 1e-12)
                codes.append(code_colours(hnw @ to_light, np.zeros(len(hv)), job["head_ids"]))
            pos = np.concatenate(positions).astype(np.float32)
            win = window(pos, camera, pad=max(line_radii(style, s, h)) + 4, align=s)
            if win[2] == 0:
                images[i][...] = job["background"]
                continue
            code, depth = renderer.render(pos, np.concatenate(codes), job["faces"], camera, win)
            head_colour = None
            if paint is not None and (code[..., 2] == HEAD_ID).any():
                head_faces = np.arange(len(hv), dtype=np.int32).reshape(-1, 3)  # one vertex per corner
                head_colour = renderer.render_head_colour(pos[-len(hv) :], head_faces, camera, win, paint)
            images[i][...] = shade(code, depth, win[:2], job["palette"], style, job["background"], s, head_colour)
    finally:
        renderer.close()
    return images


def frame_camera(position, target, up, fov_deg: float, width: int, height: int) -> Camera:
    """The ``Camera`` one drawing renders through: the track's pose and vertical fov
    over this node's (supersampled) width x height. position, target, up: (3,) float."""
    return Camera(
        np.asarray(position, dtype=np.float64),
        np.asarray(target, dtype=np.float64),
        np.asarray(up, dtype=np.float64),
        float(fov_deg),
        int(width),
        int(height),
    )


def _ring_sides(meshes: ThicknessMeshes) -> int:
    """Vertices per ring, read back from the shared topology (the root fan's size)."""
    v_n = meshes.vertices.shape[2]
    root = v_n - 2
    sides = int(np.count_nonzero((np.asarray(meshes.faces) == root).any(axis=1)))
    if sides < 3 or (v_n - 2) % sides:
        raise NodeInputError(f"meshes: {v_n} vertices per lock do not look like render.thickness rings")
    return sides
