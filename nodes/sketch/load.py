"""The ``sketch.load`` node: the animator's key-frame sketches, read and checked.

Reads ``*.sketch.json`` files (docs/CONTRACTS.md's ``hgsketch`` format: image size, key frame,
key camera, one root-to-tip pixel polyline per lock) and SVG files (one path per lock,
the path's id naming the lock; frame and camera from a ``NAME.svg.json`` sidecar or a
``<metadata id="hgsketch">`` element). Every stroke is resampled by arc length to the
hair model's L segments. A camera may instead come from ``camera.key`` nodes wired to
``cameras``: one key camera serves every sketch, several are looked up by frame, and
they override the files' cameras (with a warning naming the file when its own camera
differs). A stroke that starts more than ``root_warn_px`` from its lock's rest root,
projected through the sketch's camera, is warned about too (drawn from the wrong end,
or for another lock). Errors name the file and the field: a lock id the
hair model does not have, a stroke of fewer than 2 points, a frame outside the shot, a
camera looking nowhere, two sketches of one frame.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import HairModel
from hairgraph.types.sketch import KeyCameras, Sketch, Sketches

from ..common.arc_length import resample_polyline
from ..common.cameras import CameraError, make_camera
from ._svg import SvgError, read_svg

MAX_FILE_BYTES = 32 * 1024 * 1024


def _read_text(path: Path, label: str) -> str:
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise NodeInputError(f"{label}: larger than {MAX_FILE_BYTES >> 20} MiB, not a sketch")
        data = path.read_bytes()
    except OSError as e:
        raise NodeInputError(f"{label}: cannot read ({e.strerror or e})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise NodeInputError(f"{label}: not UTF-8 text") from None


def _json(text: str, label: str) -> dict:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise NodeInputError(f"{label}: not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict):
        raise NodeInputError(f"{label}: expected a JSON object")
    return doc


def _header(doc: dict, label: str, *, need_camera: bool) -> dict:
    """Checked common fields: width, height, frame, camera (dict or None), image."""
    if doc.get("format", "hgsketch") != "hgsketch":
        raise NodeInputError(f"{label}: field 'format' is {doc.get('format')!r}, expected 'hgsketch'")
    if doc.get("version", 1) != 1:
        raise NodeInputError(f"{label}: field 'version' is {doc.get('version')!r}; this hairgraph reads version 1")
    out = {}
    for name in ("width", "height", "frame"):
        v = doc.get(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v != int(v):
            raise NodeInputError(f"{label}: field {name!r} must be a whole number, got {v!r}")
        out[name] = int(v)
    if out["width"] < 1 or out["height"] < 1:
        raise NodeInputError(f"{label}: fields 'width'/'height' must be positive, got {out['width']}x{out['height']}")
    cam = doc.get("camera")
    if cam is not None and not isinstance(cam, dict):
        raise NodeInputError(f"{label}: field 'camera' must be an object")
    if cam is None and need_camera:
        raise NodeInputError(f"{label}: field 'camera' is missing (or wire a camera.key into 'cameras')")
    out["camera"] = cam
    img = doc.get("image")
    out["image"] = img if isinstance(img, str) else ""
    return out


def _camera_from(d: dict, width: int, height: int, label: str):
    missing = [k for k in ("position", "target", "fov_deg") if k not in d]
    if missing:
        raise NodeInputError(f"{label}: field 'camera.{missing[0]}' is missing")
    try:
        return make_camera(
            d["position"],
            d["target"],
            d.get("up", [0.0, 1.0, 0.0]),
            d["fov_deg"],
            width,
            height,
            where=f"{label}: camera",
        )
    except CameraError as e:
        raise NodeInputError(str(e)) from None


def read_sketch_file(path: Path, label: str, *, have_cameras: bool) -> tuple[dict, dict]:
    """(header, strands {lock: (P, 2) float64}) of one sketch.json or SVG file."""
    text = _read_text(path, label)
    if path.suffix.lower() == ".svg":
        try:
            strands, meta = read_svg(text)
        except SvgError as e:
            raise NodeInputError(f"{label}: {e}") from None
        side = path.with_name(path.name + ".json")
        if meta is None and side.is_file():
            meta = _json(_read_text(side, str(side.name)), side.name)
        if meta is None:
            raise NodeInputError(
                f"{label}: no frame/camera: add a {side.name} sidecar or a <metadata id='hgsketch'> element"
            )
        return _header(meta, label, need_camera=not have_cameras), strands
    doc = _json(text, label)
    hdr = _header(doc, label, need_camera=not have_cameras)
    raw = doc.get("strands")
    if not isinstance(raw, dict) or not raw:
        raise NodeInputError(f"{label}: field 'strands' must be a non-empty object {{lock_id: [[u, v], ...]}}")
    strands = {}
    for lock, pts in raw.items():
        try:
            a = np.asarray(pts, dtype=np.float64)
        except (TypeError, ValueError):
            a = None
        if a is None or a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
            raise NodeInputError(f"{label}: field 'strands.{lock}' must be a list of [u, v] pixel pairs")
        strands[lock] = a
    return hdr, strands


def _projected_roots(model, cam) -> np.ndarray | None:
    """(K, 2) float64 pixels: each lock's rest root (head space = world space at rest)
    projected through ``cam``; None when the model has no rest shape or a root lies
    behind the camera (no meaningful distance to warn about)."""
    rest = getattr(model, "rest_points", None)
    if rest is None:
        return None
    try:
        uv, depth = cam.project(np.asarray(rest, np.float64)[:, 0])
    except (CameraError, ValueError):
        return None
    return None if np.any(depth <= 0) else uv


def _warn_far_root(poly: np.ndarray, root: np.ndarray, limit: float, lock: str, label: str, ctx) -> None:
    """ctx.warn when the stroke's first point ((P, 2) float64 ``poly``) lies more than
    ``limit`` pixels from the lock's projected root ((2,) float64)."""
    d = float(np.linalg.norm(poly[0] - root))
    if not d > limit:
        return
    hint = ""
    if float(np.linalg.norm(poly[-1] - root)) <= limit:
        hint = "; its last point is near the root: is it drawn tip to root?"
    ctx.warn(
        f"{label}: lock {lock!r}: the stroke starts {d:.1f} px from the lock's root at "
        f"({root[0]:.1f}, {root[1]:.1f}) in the sketch's camera (root_warn_px {limit:g}){hint}"
    )


def _same_camera(a, b) -> bool:
    try:
        ba, bb = a.basis(), b.basis()
    except CameraError:
        return False
    return bool(
        np.allclose(np.asarray(a.position, np.float64), np.asarray(b.position, np.float64), atol=1e-6)
        and np.allclose(ba, bb, atol=1e-6)
        and abs(float(a.fov_deg) - float(b.fov_deg)) < 1e-6
        and (a.width, a.height) == (b.width, b.height)
    )


def _warn_camera_override(hdr: dict, wired, label: str, ctx) -> None:
    """ctx.warn when the file's own camera differs from the wired key camera that wins."""
    try:
        own = _camera_from(hdr["camera"], hdr["width"], hdr["height"], label)
    except NodeInputError:
        own = None
    if own is not None and _same_camera(own, wired):
        return
    what = "its own camera" if own is not None else "its own (unusable) camera"
    ctx.warn(
        f"{label}: the wired camera.key camera (at {np.asarray(wired.position).round(4).tolist()}, "
        f"fov {float(wired.fov_deg):g}) overrides {what} (field 'camera'): the wired one wins; "
        "disconnect 'cameras' to use the file's"
    )


@node("sketch.load", version=1, category="Sketch")
class SketchLoad:
    """Key-frame sketches (sketch.json / SVG), checked and resampled to the model's segments.

    Output: Sketches, one Sketch per file sorted by frame; each Sketch's ``points`` is
    (J, L+1, 2) float64 pixels for its J drawn locks. ``keys``: the sketches' cameras at
    their frames (KeyCameras), for ``camera.track``.
    """

    model = In(HairModel, doc="the hair model: lock ids and segment count L")
    cameras = In(KeyCameras, optional=True, doc="key cameras overriding the files' (one: for every sketch)")
    paths = Param([], kind="paths", doc="sketch files (.sketch.json or .svg), relative to the graph file")
    frames = Param(120, min=1, max=100_000, doc="length of the shot: key frames must lie in 0..frames-1")
    root_warn_px = Param(
        25.0,
        min=0.0,
        max=100_000.0,
        unit="px",
        doc="warn when a stroke starts farther than this from its lock's projected rest root (0: never)",
    )
    sketches = Out(Sketches, doc="M sketches sorted by key frame")
    keys = Out(KeyCameras, doc="the sketches' key cameras at their key frames")

    def fingerprint(self, params, ctx):
        fp = []
        for p in params.get("paths", []):
            files = [p] + ([p + ".json"] if isinstance(p, str) and p.lower().endswith(".svg") else [])
            for f in files:
                try:
                    data = ctx.resolve_input(f).read_bytes()[: MAX_FILE_BYTES + 1]
                    fp.append(hashlib.sha256(data).hexdigest())
                except (OSError, NodeInputError, TypeError):
                    fp.append(None)
        return fp

    def compute(self, model, cameras, *, paths, frames, ctx, root_warn_px=25.0):
        if not paths:
            raise NodeInputError("paths: no sketch files given")
        if not all(isinstance(p, str) and p for p in paths):
            raise NodeInputError("paths: expected a list of file names")
        if cameras is not None and cameras.n_keys == 0:
            cameras = None
        L = model.n_links
        out: list[Sketch] = []
        seen: dict[int, str] = {}
        for i, p in enumerate(paths):
            ctx.progress(i / len(paths), p)
            hdr, strands = read_sketch_file(ctx.resolve_input(p), p, have_cameras=cameras is not None)
            frame = hdr["frame"]
            if not 0 <= frame < frames:
                raise NodeInputError(f"{p}: field 'frame' is {frame}, outside the shot's frames 0..{frames - 1}")
            if frame in seen:
                raise NodeInputError(f"{p}: frame {frame} is also sketched in {seen[frame]}")
            seen[frame] = p
            cam = self._camera(hdr, cameras, frame, p)
            if cameras is not None and hdr["camera"] is not None:
                _warn_camera_override(hdr, cam, p, ctx)
            if not strands:
                raise NodeInputError(f"{p}: no strokes")
            roots = _projected_roots(model, cam)
            ids, idx, pts, raw = [], [], [], []
            for lock, poly in strands.items():
                if lock not in model.lock_ids:
                    near = ", ".join(model.lock_ids[:6])
                    raise NodeInputError(
                        f"{p}: lock {lock!r} is not in the hair model (its {model.n_locks} locks: {near}, ...)"
                    )
                if len(poly) < 2:
                    raise NodeInputError(f"{p}: lock {lock!r} has {len(poly)} point(s), a stroke needs at least 2")
                try:
                    pts.append(resample_polyline(poly, L))
                except ValueError:
                    raise NodeInputError(f"{p}: lock {lock!r}: fewer than 2 distinct points (zero length)") from None
                if roots is not None and root_warn_px > 0:
                    _warn_far_root(poly, roots[model.lock_index(lock)], root_warn_px, lock, p, ctx)
                ids.append(lock)
                idx.append(model.lock_index(lock))
                raw.append(np.asarray(poly, np.float64))
            out.append(
                Sketch(
                    frame=frame,
                    camera=cam,
                    lock_ids=tuple(ids),
                    lock_index=np.asarray(idx, np.int64),
                    points=np.stack(pts),
                    raw=tuple(raw),
                    source=p,
                    image=hdr["image"],
                )
            )
        ctx.progress(1.0)
        out.sort(key=lambda s: s.frame)
        keys = KeyCameras(np.array([s.frame for s in out], np.int64), tuple(s.camera for s in out))
        return {"sketches": Sketches(tuple(out), tuple(model.lock_ids), L), "keys": keys}

    @staticmethod
    def _camera(hdr, cameras, frame, label):
        if cameras is None:
            return _camera_from(hdr["camera"], hdr["width"], hdr["height"], label)
        if cameras.n_keys == 1:
            cam = cameras.cameras[0]
        else:
            hit = np.flatnonzero(cameras.frames == frame)
            if not len(hit):
                raise NodeInputError(
                    f"{label}: cameras: no key camera at frame {frame} (keys at {cameras.frames.tolist()})"
                )
            cam = cameras.cameras[int(hit[0])]
        if (cam.width, cam.height) != (hdr["width"], hdr["height"]):
            raise NodeInputError(
                f"{label}: fields 'width'/'height' {hdr['width']}x{hdr['height']} differ from the key camera's "
                f"{cam.width}x{cam.height}"
            )
        return cam
