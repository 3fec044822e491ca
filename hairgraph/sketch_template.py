"""Sketch templates and lock listings: what an animator needs before drawing a key sketch.

This module owns ``hairgraph locks`` (a graph's lock ids and groups, from its
``hair.build_strands`` nodes) and ``hairgraph sketch-template`` (one frame of a graph as
an SVG to draw over in Inkscape or Krita): the rendered frame as an embedded PNG
background, each lock's centerline at that frame as a ``<path>`` whose id is the lock id,
and the camera and frame in a ``<metadata id="hgsketch">`` element, the form
``sketch.load`` reads, so the edited file loads back as it is. The editor's File >
Sketch Template action calls the same ``write_sketch_template``. No Qt here; the node
library (``hairgraph_nodes``) is only reached through the graph's registry.
"""

from __future__ import annotations

import base64
import io
import json
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from .errors import InputError, NodeFailed, NodeInputError

#: stroke colours by lock group (others cycle through ``_EXTRA``), so groups read apart
_GROUP_COLOURS = {"bangs": "#e6194b", "side": "#3cb44b", "back": "#4363d8"}
_EXTRA = ("#f58231", "#911eb4", "#42d4f4", "#f032e6", "#9a6324")


@dataclass
class Template:
    """One frame of a graph, ready to draw over.

    frame: the shot frame
    width, height: image size, pixels
    camera: the Camera of the frame (the camera track's, over width x height)
    lock_ids, groups: K lock ids and their groups (the hair model's order)
    strokes: (K, L+1, 2) float64, pixels (u right, v down), each lock's centerline at
        the frame, root first, projected through ``camera``
    background: (height, width, 3) uint8 rendered frame, or None (no render.toon node)
    graph: the graph file's name (for the metadata)
    """

    frame: int
    width: int
    height: int
    camera: object
    lock_ids: tuple
    groups: tuple
    strokes: np.ndarray
    background: np.ndarray | None
    graph: str = ""


# evaluation -----------------------------------------------------------------------------
def _evaluator(graph, evaluator=None, *, memory=None, disk=None):
    if evaluator is not None:
        return evaluator
    from .evaluate import Evaluator

    return Evaluator(graph, memory=memory, disk=disk)


def _pull(ev, refs: list[str]) -> list:
    """Values of ``refs`` ("node.port"); a node refusing its input is an InputError (exit
    2), any other failure NodeFailed (exit 1), both one line naming the node."""
    res = ev.evaluate(list(refs))
    out = []
    for r in refs:
        nid, port = r.split(".", 1)
        if (nid, port) not in res.values:
            roots = res.failed_roots() or [nid]
            failed = roots[0]
            reason = res.errors.get(failed, "not computed")
            st = res.stats.get(failed)
            if st is not None and st.bad_input:
                raise InputError(reason, node=failed)
            raise NodeFailed(failed, reason)
        out.append(res.values[(nid, port)])
    return out


def _nodes_of(graph, type_id: str) -> list[str]:
    return [nid for nid in graph.topological_order() if graph.nodes[nid].type_id == type_id]


def _upstream(graph, nid: str) -> set[str]:
    seen, stack = set(), [nid]
    while stack:
        for e in graph.input_edges(stack.pop()):
            if e.src not in seen:
                seen.add(e.src)
                stack.append(e.src)
    return seen


def graph_locks(graph, *, evaluator=None, memory=None, disk=None) -> list[dict]:
    """``[{"node", "id", "group"}]``: the lock ids and groups of every ``hair.build_strands``
    node of ``graph``, in the hair models' order. InputError when there is none."""
    ids = _nodes_of(graph, "hair.build_strands")
    if not ids:
        raise InputError("the graph has no hair.build_strands node (nothing defines locks)", file=graph.path)
    ev = _evaluator(graph, evaluator, memory=memory, disk=disk)
    models = _pull(ev, [f"{nid}.model" for nid in ids])
    rows = []
    for nid, model in zip(ids, models, strict=True):
        rows.extend({"node": nid, "id": lock, "group": grp} for lock, grp in zip(model.lock_ids, model.groups))
    return rows


def format_locks(rows: list[dict]) -> str:
    """``group: id id id`` lines (groups in order of first appearance); a ``NODE:`` heading
    above each node's lines when the graph has several hair models."""
    nodes = list(dict.fromkeys(r["node"] for r in rows))
    lines = []
    for nid in nodes:
        groups: dict[str, list[str]] = {}
        for r in rows:
            if r["node"] == nid:
                groups.setdefault(r["group"], []).append(r["id"])
        if len(nodes) > 1:
            lines.append(f"{nid}:")
        pad = "  " if len(nodes) > 1 else ""
        lines.extend(f"{pad}{g}: {' '.join(locks)}" for g, locks in groups.items())
    return "\n".join(lines)


def _render_frame(graph, ev, toon: str, frame: int, width: int, height: int) -> np.ndarray:
    """(height, width, 3) uint8: the toon node's drawing at ``frame``, rendered alone (its
    inputs evaluated through the graph, then the node asked for that frame only, as a
    frame-aware evaluation asks, at width x height)."""
    from .context import EvalContext

    n = graph.nodes[toon]
    refs = {}
    for port in n.type.inputs:
        e = graph.input_edge(toon, port)
        if e is not None:
            refs[port] = f"{e.src}.{e.src_port}"
    if "meshes" not in refs or "animation" not in refs:
        raise InputError("inputs 'meshes' and 'animation' must be connected to render the frame", node=toon)
    values = dict(zip(refs, _pull(ev, list(refs.values())), strict=True))
    anim = values["animation"]
    if not 0 <= frame < anim.n_frames:
        raise InputError(f"--frame {frame} is outside the rendered shot's frames 0..{anim.n_frames - 1}", node=toon)
    params = {**n.params, "width": int(width), "height": int(height)}
    ctx = EvalContext(toon, base_dir=ev.base_dir, frames=(int(frame),))
    try:
        frames = n.type.instantiate().compute(**values, ctx=ctx, **params)["frames"]
    except NodeInputError as e:
        raise InputError(str(e), node=toon) from None
    except Exception as e:  # the renderer's own failure: exit 1, naming the node
        raise NodeFailed(toon, f"{type(e).__name__}: {e}") from None
    return np.asarray(frames.frame(frame), dtype=np.uint8)


def build_template(
    graph,
    frame: int,
    *,
    width: int | None = None,
    height: int | None = None,
    evaluator=None,
    memory=None,
    disk=None,
    render: bool = True,
) -> Template:
    """The Template of ``frame``: the ``timeline.transition`` node's centerlines at that
    frame, projected through the ``camera.track`` node's camera at that frame (over
    ``width`` x ``height``, default the track's size: the size a wired ``camera.key``
    expects), and the ``render.toon`` node's drawing of it (None without one or with
    ``render=False``). InputError (one line) for a graph without those nodes or a frame
    outside the shot."""
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
        raise InputError(f"--frame must be a whole number, got {frame!r}")
    frame = int(frame)
    for name, v in (("--width", width), ("--height", height)):
        if v is not None and not 16 <= int(v) <= 8192:
            raise InputError(f"{name} {v} must lie in 16..8192 pixels")
    transitions = _nodes_of(graph, "timeline.transition")
    if not transitions:
        raise InputError("the graph has no timeline.transition node (no animation to draw over)", file=graph.path)
    toons = _nodes_of(graph, "render.toon")
    # the transition the (first) renderer draws, else the first one
    tr = next((t for t in transitions if toons and t in _upstream(graph, toons[0])), transitions[0])
    ev = _evaluator(graph, evaluator, memory=memory, disk=disk)
    e = graph.input_edge(tr, "camera")
    track_node = e.src if e is not None and graph.nodes[e.src].type_id == "camera.track" else None
    if track_node is None:
        tracks = _nodes_of(graph, "camera.track")
        track_node = tracks[0] if tracks else None
    refs = [f"{tr}.animation"] + ([f"{track_node}.track"] if track_node else [])
    got = _pull(ev, refs)
    anim = got[0]
    track = got[1] if track_node else anim.camera
    t_n = anim.n_frames
    if not 0 <= frame < t_n:
        raise InputError(f"--frame {frame} is outside the shot's frames 0..{t_n - 1}", node=tr)
    if frame >= track.n_frames:
        raise InputError(f"--frame {frame}: the camera track has {track.n_frames} frames", node=track_node)
    w = int(width) if width is not None else int(track.width)
    h = int(height) if height is not None else int(track.height)
    cam = track.camera(frame, w, h)
    from .types.animation import CameraError

    try:
        uv, depth = cam.project(np.asarray(anim.points[frame], np.float64))
    except CameraError as err:
        raise InputError(str(err), node=track_node or tr) from None
    if np.any(depth <= 0):
        raise InputError(f"--frame {frame}: some locks lie behind the camera", node=track_node or tr)
    bg = _render_frame(graph, ev, toons[0], frame, w, h) if toons and render else None
    return Template(
        frame=frame,
        width=w,
        height=h,
        camera=cam,
        lock_ids=tuple(anim.lock_ids),
        groups=tuple(anim.groups),
        strokes=uv,
        background=bg,
        graph=Path(graph.path).name if graph.path else "",
    )


# SVG ------------------------------------------------------------------------------------
def _png_data_uri(rgb: np.ndarray) -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb[..., :3])).save(buf, format="PNG", optimize=False)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def template_metadata(t: Template) -> dict:
    """The ``hgsketch`` header sketch.load reads (width, height, frame, camera)."""
    c = t.camera
    return {
        "format": "hgsketch",
        "version": 1,
        "width": t.width,
        "height": t.height,
        "frame": t.frame,
        "camera": {
            "position": [float(x) for x in np.asarray(c.position)],
            "target": [float(x) for x in np.asarray(c.target)],
            "up": [float(x) for x in np.asarray(c.up)],
            "fov_deg": float(c.fov_deg),
        },
        "generator": "hairgraph sketch-template" + (f" {t.graph}" if t.graph else ""),
    }


def template_svg(t: Template) -> str:
    """The template as SVG text: a locked background layer (the embedded PNG) and a layer
    of one unfilled ``<path>`` per lock (``M u,v L u,v ...``, 3 decimals), ids = lock ids."""
    w, h = t.width, t.height
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"'
        ' xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape"'
        ' xmlns:sodipodi="http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd"'
        f' width="{w}" height="{h}" viewBox="0 0 {w} {h}">',
        f"<title>{escape(f'hairgraph sketch template, frame {t.frame}')}</title>",
        f'<metadata id="hgsketch">{escape(json.dumps(template_metadata(t)))}</metadata>',
    ]
    if t.background is not None:
        uri = _png_data_uri(t.background)
        out += [
            '<g id="background" inkscape:groupmode="layer" inkscape:label="frame" sodipodi:insensitive="true">',
            f'<image x="0" y="0" width="{w}" height="{h}" preserveAspectRatio="none" xlink:href="{uri}" href="{uri}"/>',
            "</g>",
        ]
    out.append('<g id="locks" inkscape:groupmode="layer" inkscape:label="locks">')
    extra: dict[str, str] = {}
    for lock, grp, pts in zip(t.lock_ids, t.groups, t.strokes, strict=True):
        colour = _GROUP_COLOURS.get(grp) or extra.setdefault(grp, _EXTRA[len(extra) % len(_EXTRA)])
        d = "M " + " L ".join(f"{u:.3f},{v:.3f}" for u, v in np.asarray(pts, np.float64))
        out.append(
            f"<path id={quoteattr(lock)} inkscape:label={quoteattr(lock)} class={quoteattr('group-' + grp)}"
            f' d="{d}" fill="none" stroke="{colour}" stroke-width="2" stroke-linecap="round"/>'
        )
    out += ["</g>", "</svg>", ""]
    return "\n".join(out)


def write_sketch_template(
    graph,
    frame: int,
    out: str | Path,
    *,
    width: int | None = None,
    height: int | None = None,
    evaluator=None,
    memory=None,
    disk=None,
    render: bool = True,
) -> Template:
    """Build the template of ``frame`` (see ``build_template``) and write it to ``out``
    (a ``.svg`` file, written atomically, its folder created). Returns the Template."""
    from .cache import atomic_write_bytes

    p = Path(out)
    if p.suffix.lower() != ".svg":
        raise InputError("--out must name a .svg file (sketch.load reads SVGs by their suffix)", file=str(p))
    if p.is_dir():
        raise InputError("--out names a folder, not a file", file=str(p))
    t = build_template(
        graph, frame, width=width, height=height, evaluator=evaluator, memory=memory, disk=disk, render=render
    )
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(p, template_svg(t).encode("utf-8"))
    except OSError as e:
        raise InputError(f"cannot write the template: {e.strerror or e}", file=str(p)) from None
    return t
