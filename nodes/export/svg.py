"""The ``export.svg`` node: per frame, the cel line art of the locks as SVG paths.

Each lock is one closed path, its id the lock id: the left boundary root to tip, the
right boundary back from the tip, both as Catmull-Rom curves turned into cubic
Beziers (the tip stays a point), projected through the shot's camera, filled with the
hair colour and stroked black. Locks are painted far to near, so overlaps read as in
the render; with the head given, its silhouette (a path with id ``head``) is painted
at its depth and hides the locks behind it. For 2D compositing over or under the frames.
The projection is the project's one pinhole model, ``hairgraph.types.Camera``, over
the page's width x height: the paths lie on the pixels render.toon draws.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Animation, Camera, HeadMesh
from hairgraph.types.animation import CameraError

from ..common.clip_planes import Z_NEAR
from ..common.digest import digest
from ._atomic import numbered, write_bytes


def _hex(rgb) -> str:
    c = np.clip(np.round(np.asarray(rgb, dtype=np.float64) * 255.0), 0, 255).astype(int)
    return "#{:02x}{:02x}{:02x}".format(*c)


def _bezier_rows(uv: np.ndarray) -> np.ndarray:
    """(..., N, 2) points -> (..., N - 1, 6): per segment of the uniform Catmull-Rom curve
    through them, its cubic Bezier's two control points and its end point (end tangents
    by reflection)."""
    p = np.concatenate([2 * uv[..., :1, :] - uv[..., 1:2, :], uv, 2 * uv[..., -1:, :] - uv[..., -2:-1, :]], axis=-2)
    c1 = p[..., 1:-2, :] + (p[..., 2:-1, :] - p[..., :-3, :]) / 6.0
    c2 = p[..., 2:-1, :] - (p[..., 3:, :] - p[..., 1:-2, :]) / 6.0
    return np.concatenate([c1, c2, p[..., 2:-1, :]], axis=-1)


def _outline_template(n: int) -> str:
    """The ``d`` of a lock whose boundaries have ``n`` points each, as a %-template: the
    left boundary from its root, the right one back from the tip, each as cubic segments.
    One % over a path's floats writes the same text as formatting them one by one, in a
    fraction of the time (a shot's SVGs are hundreds of thousands of numbers)."""
    curve = " ".join(["C%.2f,%.2f %.2f,%.2f %.2f,%.2f"] * (n - 1))
    return f"M%.2f,%.2f {curve} L%.2f,%.2f {curve} Z"


def head_outline(head_world: np.ndarray, camera: Camera):
    """(V, 3) posed head vertices -> (depth, d): the head's projected silhouette (its
    convex hull, a close fit for a head) as path data, and its centre's depth; None when
    part of it is behind the camera."""
    from scipy.spatial import ConvexHull

    uv, depth = camera.project(head_world)
    if depth.min() <= Z_NEAR:
        return None
    hull = uv[ConvexHull(uv).vertices]
    d = "M" + " L".join(f"{u:.2f},{v:.2f}" for u, v in hull.tolist()) + " Z"
    return float(camera.project(head_world.mean(axis=0))[1]), d


_UNKNOWN = object()


def lock_paths(boundary: np.ndarray, camera: Camera, head=None, outline=_UNKNOWN):
    """One frame's lock outlines as SVG path data, far to near.

    boundary: (K, N, 2, 3) float world; camera: the page's; head: (V, 3) float posed
        head vertices or None; outline: ``head_outline(head, camera)`` where the caller
        has it already (a head and camera that stay: one hull for the shot)
    returns [(k, d)] for the locks wholly in front of the camera, k the lock index (-1:
    the head's silhouette, painted at its centre's depth), d the path's ``d`` (pixels, v down)
    """
    uv, depth = camera.project(boundary)  # (K, N, 2, 2), (K, N, 2)
    sides = np.stack([uv[:, :, 0], uv[:, ::-1, 1]], axis=1)  # (K, 2, N, 2): left root to tip, right back
    rows = _bezier_rows(sides).reshape(len(uv), 2, -1)
    numbers = np.concatenate([sides[:, :, 0], rows], axis=2).reshape(len(uv), -1)  # per side: start, segments
    template = _outline_template(uv.shape[1])
    keys = list(depth.mean(axis=(1, 2)))
    if outline is _UNKNOWN:
        outline = head_outline(head, camera) if head is not None else None
    if outline is not None:
        keys.append(outline[0])
    order = np.argsort(-np.asarray(keys), kind="stable")
    out = []
    for k in order:
        if k == len(depth):
            out.append((-1, outline[1]))
            continue
        if depth[k].min() <= Z_NEAR:
            continue
        out.append((int(k), template % tuple(numbers[k].tolist())))
    return out


def svg_document(
    paths, lock_ids, width: int, height: int, fill: str, stroke: str, stroke_width: float, head_fill: str = "#ffe0c7"
) -> bytes:
    from xml.sax.saxutils import quoteattr

    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}">',
        f'<g id="hair" fill="{fill}" stroke="{stroke}" stroke-width="{stroke_width:g}" stroke-linejoin="round">',
    ]
    for k, d in paths:
        if k < 0:
            lines.append(f'<path id="head" fill="{head_fill}" d={quoteattr(d)}/>')
        else:
            lines.append(f"<path id={quoteattr(str(lock_ids[k]))} d={quoteattr(d)}/>")
    lines += ["</g>", "</svg>", ""]
    return "\n".join(lines).encode("utf-8")


@node("export.svg", version=1, category="Export", side_effect=True, frame_aware=True)
class ExportSvg:
    """Write each frame's cel line art of the locks as an SVG file (one path per lock).

    The camera is the Animation's per-frame camera over a ``width`` x ``height`` page
    (vertical field of view kept, as render.toon does); a held frame repeats its drawing.
    A file that already holds the frame's document is left as it is, so a re-run after
    an edit rewrites only the frames that changed. An evaluation of some frames only
    (``run --frames``) writes just those files.
    """

    animation = In(Animation, doc="the shot")
    head = In(HeadMesh, optional=True, doc="the head: its silhouette hides the locks behind it")
    pattern = Param("svg/frame_%04d.svg", kind="outpath", doc="file name per frame, relative to --out")
    first_number = Param(1, min=0, max=10_000_000, doc="the number in the first file's name")
    width = Param(1280, min=16, max=8192, unit="px", doc="page width")
    height = Param(720, min=16, max=8192, unit="px", doc="page height")
    fill = Param([0.55, 0.33, 0.22], kind="color", size=3, min=0.0, max=1.0, doc="lock fill")
    stroke = Param([0.0, 0.0, 0.0], kind="color", size=3, min=0.0, max=1.0, doc="line colour")
    stroke_width = Param(2.0, min=0.0, max=50.0, unit="px", doc="line width")
    head_fill = Param([1.0, 0.88, 0.78], kind="color", size=3, min=0.0, max=1.0, doc="the head silhouette's fill")
    files = Out(list, doc="the files written, relative to --out")

    def compute(
        self,
        animation: Animation,
        head: HeadMesh | None = None,
        *,
        pattern,
        first_number,
        width,
        height,
        fill,
        stroke,
        stroke_width,
        head_fill,
        ctx,
    ):
        t_n = animation.n_frames
        cams = animation.camera
        if cams.n_frames != t_n:
            raise NodeInputError(f"the camera track has {cams.n_frames} frames, the animation {t_n}")
        b = np.asarray(animation.boundary, dtype=np.float64)
        wanted = ctx.shot_frames(t_n).tolist()
        names = [numbered(pattern, first_number + t) for t in wanted]
        targets = [ctx.output_path(name) for name in names]  # a bad pattern fails before any file
        colours = {"fill": _hex(fill), "stroke": _hex(stroke), "head_fill": _hex(head_fill)}
        page = {"width": width, "height": height, "stroke_width": stroke_width, **colours}
        silhouette: dict = {}  # the head's outline for the last pose and camera: one hull while they stay
        # Each drawing's document is kept in the cache under the digest of what it is made
        # of, so a drawing an edit left as it was is not made again.
        shared = digest(page, tuple(animation.lock_ids), None if head is None else head.vertices, prefix=b"svg-doc|")
        doc, last = b"", None
        # The files are written (and synced) on two threads while the next documents are
        # made: a sync waits on the disk, not on the CPU.
        pool = ThreadPoolExecutor(max_workers=2)
        try:
            writes = []
            for j, (t, target) in enumerate(zip(wanted, targets)):
                ctx.progress(j / max(len(wanted), 1), names[j])
                d = int(animation.drawing[t])
                if d != last:
                    doc, last = _kept_document(ctx, shared, animation, head, b, d, silhouette, page), d
                writes.append(pool.submit(write_bytes, target, doc))
            for w in writes:
                w.result()  # a failed write raises here
        finally:
            pool.shutdown(wait=True, cancel_futures=True)  # the writes not yet started are dropped
        ctx.progress(1.0)
        return {"files": names}


def _kept_document(ctx, shared: str, animation: Animation, head, boundary, d: int, silhouette: dict, page) -> bytes:
    """Drawing ``d``'s SVG (``_drawing_document``), from the cache when an earlier run
    made it from the same boundary, camera and head pose (``shared``: the page, the
    lock ids and the head), else made now and kept."""
    camera = animation.camera.camera(d, page["width"], page["height"])
    pose = None if head is None else np.asarray(animation.head_pose[d], dtype=np.float64)
    key = digest(shared, np.asarray(boundary[d]), camera, pose, prefix=b"svg-drawing|")
    kept = ctx.lookup_piece(key)
    if kept is not None:
        return kept.tobytes()
    doc = _drawing_document(animation, head, boundary, d, camera, pose, silhouette, page)
    ctx.store_piece(key, np.frombuffer(doc, np.uint8))
    return doc


def _drawing_document(
    animation: Animation, head, boundary: np.ndarray, d: int, camera: Camera, pose, silhouette: dict, page: dict
) -> bytes:
    """The SVG of drawing ``d``. boundary: (T, K, N, 2, 3) float64 world; camera: the
    drawing's over the page; pose: (4, 4) float64, its head pose (None without a head);
    silhouette: the head's last outline, {"seen_as": (pose, camera), "outline": ...},
    reused while they stay and replaced when they change; page: width, height,
    stroke_width and the colours."""
    try:
        camera.basis(where=f"the camera at frame {d}")
    except CameraError as e:
        raise NodeInputError(str(e)) from None
    outline = None
    if head is not None:
        seen_as = (pose.tobytes(), camera.gl_pose().tobytes(), camera.focal_pixels())
        if silhouette.get("seen_as") != seen_as:
            posed = np.asarray(head.vertices, dtype=np.float64) @ pose[:3, :3].T + pose[:3, 3]
            silhouette.update(seen_as=seen_as, outline=head_outline(posed, camera))
        outline = silhouette["outline"]
    paths = lock_paths(boundary[d], camera, outline=outline)
    return svg_document(paths, animation.lock_ids, **page)
