"""SVG sketches: one ``<path>`` (or ``<polyline>``/``<line>``) per lock, its ``id`` naming the lock, root to tip.

This module owns the SVG side of sketch.load: the document walk (ids, the ``<metadata
id="hgsketch">`` JSON, a root ``viewBox`` scaled to the width/height in px, or pt/pc/in/cm/mm
at 96 px per inch as Krita and Inkscape may write them, and the refusal of a DTD or entity
declarations before parsing) and the clear one-line errors naming the element; the path data
(every command M/L/H/V/C/S/Q/T/A/Z, absolute and relative, curves and arcs sampled finely)
and the ``transform`` attributes (matrix, translate, scale, rotate, skewX, skewY) on the
element and its ancestor groups are parsed by svgelements. The key frame and camera come
from a JSON sidecar (``NAME.svg.json``) or from the metadata element.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import svgelements as se

SVG_NS = "{http://www.w3.org/2000/svg}"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
CURVE_SAMPLES = 12  # points per curve or arc segment
# the transform functions svgelements parses (SVG's six and CSS's one-axis forms), lower case;
# it skips any other name silently, so those are refused here
_TRANSFORMS = frozenset(
    ("matrix", "translate", "translatex", "translatey", "scale", "scalex", "scaley", "rotate", "skew", "skewx", "skewy")
)


class SvgError(ValueError):
    pass


def _tag(el) -> str:
    return el.tag.split("}", 1)[-1]


def _matrix(transform: str, where: str = "") -> np.ndarray:
    """A ``transform`` attribute -> (3, 3) float64 affine matrix acting on column vectors (x, y, 1).

    Raises SvgError (naming where) for a function svgelements would silently skip or arguments it cannot read.
    """
    if not transform or not transform.strip():
        return np.eye(3)
    for name in re.findall(r"([A-Za-z]+)\s*\(", transform):
        if name.lower() not in _TRANSFORMS:
            raise SvgError(f"{where}unsupported transform {name}(...)")
    try:
        m = se.Matrix(transform)
    except (ValueError, IndexError, TypeError) as e:
        raise SvgError(f"{where}malformed transform {transform[:40]!r} ({type(e).__name__})") from None
    return np.array([[m.a, m.c, m.e], [m.b, m.d, m.f], [0.0, 0.0, 1.0]])


#: CSS pixels per unit (96 per inch): what the root's width/height may be given in
_UNIT_PX = {"": 1.0, "px": 1.0, "pt": 96.0 / 72.0, "pc": 16.0, "in": 96.0, "cm": 96.0 / 2.54, "mm": 96.0 / 25.4}


def _length_px(value: str) -> float | None:
    """A root ``width``/``height`` ("1280", "960pt", "338.7mm") in pixels; None for a
    percentage or a unit it does not know (then the viewBox is taken as pixels)."""
    m = re.match(rf"\s*({_NUM})\s*([a-zA-Z%]*)\s*$", value or "")
    if not m or m.group(2).lower() not in _UNIT_PX:
        return None
    return float(m.group(1)) * _UNIT_PX[m.group(2).lower()]


def parse_path(d: str, where: str = "") -> np.ndarray:
    """An SVG path ``d`` string -> (P, 2) float64 points, in the path's own coordinates.

    Moves and straight segments (L, H, V, Z) add their end point, curves (C, S, Q, T) and
    elliptical arcs (A) CURVE_SAMPLES points along them (their start excluded: it is the last
    point already); subpaths are joined in order. An arc with a zero radius is the straight
    line the SVG spec makes of it, and one that ends where it starts is dropped (both as the
    spec says). Raises SvgError (naming where) for data svgelements cannot read or that does
    not start with a command.
    """
    if re.match(r"\s*[-+.\d]", d):
        raise SvgError(f"{where}path data must start with a command")
    try:
        segments = list(se.Path(d))
    except (ValueError, IndexError, TypeError) as e:
        raise SvgError(f"{where}malformed path data {d[:40]!r} ({type(e).__name__})") from None
    ts = np.linspace(0.0, 1.0, CURVE_SAMPLES + 1)[1:]
    pts: list = []
    for seg in segments:
        end = None if seg.end is None else (seg.end.x, seg.end.y)
        if end is None:
            continue
        if isinstance(seg, se.Arc) and (seg.start == seg.end or seg.rx == 0 or seg.ry == 0):
            if seg.start != seg.end:
                pts.append(end)
        elif isinstance(seg, se.CubicBezier | se.QuadraticBezier | se.Arc):
            pts.extend(np.asarray(seg.npoint(ts), dtype=np.float64))
        else:  # Move, Line, Close
            pts.append(end)
    return np.array(pts, dtype=np.float64).reshape(-1, 2)


def read_svg(text: str) -> tuple[dict, dict | None]:
    """(strands {lock_id: (P, 2) float64 pixels}, metadata dict or None) of an SVG document.

    Every malformed number, attribute or command is an SvgError naming it, never a
    stray IndexError or ZeroDivisionError: the parser's own checks catch the common
    cases with a precise message and this boundary turns whatever else a hostile file
    finds into one clear error."""
    try:
        strands, meta = _read_svg(text)
    except SvgError:
        raise
    except (ValueError, IndexError, ArithmeticError, TypeError, AttributeError, KeyError, RecursionError) as e:
        raise SvgError(f"malformed SVG ({type(e).__name__}: {e})") from None
    for lock, pts in strands.items():
        if len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise SvgError(f"path {lock!r} has no points or non-finite coordinates")
    return strands, meta


def _read_svg(text: str) -> tuple[dict, dict | None]:
    head = text[:4096].upper()
    if "<!DOCTYPE" in head or "<!ENTITY" in text.upper():
        raise SvgError("SVG with a DOCTYPE or entity declarations is refused")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise SvgError(f"not well-formed XML ({e})") from None
    if _tag(root) != "svg":
        raise SvgError(f"root element is <{_tag(root)}>, expected <svg>")
    top = np.eye(3)
    vb = root.get("viewBox")
    w, h = root.get("width"), root.get("height")
    if vb:
        nums = [float(v) for v in re.findall(_NUM, vb)]
        if len(nums) < 4 or not nums[2] > 0 or not nums[3] > 0:
            raise SvgError(f"viewBox {vb[:40]!r} needs four numbers with a positive width and height")
        x0, y0, vw, vh = nums[:4]
        sw = _length_px(w) / vw if w and _length_px(w) else 1.0
        sh = _length_px(h) / vh if h and _length_px(h) else 1.0
        top = np.array([[sw, 0, -x0 * sw], [0, sh, -y0 * sh], [0, 0, 1]])
    meta = None
    strands: dict[str, np.ndarray] = {}

    def visit(el, m):
        nonlocal meta
        tag = _tag(el)
        if tag == "metadata" and el.get("id") == "hgsketch":
            try:
                meta = json.loads((el.text or "").strip())
            except json.JSONDecodeError as e:
                raise SvgError(f"<metadata id='hgsketch'> is not JSON ({e})") from None
            return
        where = f"<{tag} id={el.get('id')!r}>: " if el.get("id") else f"<{tag}>: "
        m = m @ _matrix(el.get("transform", ""), where)
        pts = None
        if tag == "path" and el.get("d"):
            pts = parse_path(el.get("d"), where)
        elif tag == "polyline" and el.get("points"):
            pts = np.array([float(v) for v in re.findall(_NUM, el.get("points"))]).reshape(-1, 2)
        elif tag == "line":
            pts = np.array([[float(el.get(k, 0)) for k in ("x1", "y1")], [float(el.get(k, 0)) for k in ("x2", "y2")]])
        if pts is not None:
            lock = el.get("id")
            if not lock:
                raise SvgError(f"a <{tag}> without an id: every stroke's id names its lock")
            if lock in strands:
                raise SvgError(f"lock {lock!r} is drawn twice")
            hp = np.c_[pts, np.ones(len(pts))] @ m.T
            strands[lock] = hp[:, :2]
        for ch in el:
            visit(ch, m)

    visit(root, top)
    return strands, meta
