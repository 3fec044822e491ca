"""Reading locks from SVG: one ``<path>`` (or ``<polyline>``/``<line>``) per lock, its
``id`` naming the lock, drawn root to tip. Supports the path commands M/L/H/V/C/S/Q/T/Z
(absolute and relative; curves sampled finely, arcs refused), a root ``viewBox`` scaled
to the width/height (in px, or pt/pc/in/cm/mm at 96 px per inch, as Krita and Inkscape
may write them), and translate/scale/matrix ``transform`` attributes on the element
and its ancestor groups. The key frame and camera come from a JSON sidecar
(``NAME.svg.json``) or from a ``<metadata id="hgsketch">`` element holding the same JSON.
Documents with a DTD or entity declarations are refused before parsing.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import numpy as np

SVG_NS = "{http://www.w3.org/2000/svg}"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TOKEN = re.compile(rf"([MmLlHhVvCcSsQqTtZzAa])|({_NUM})")
CURVE_SAMPLES = 12


class SvgError(ValueError):
    pass


def _tag(el) -> str:
    return el.tag.split("}", 1)[-1]


def _matrix(transform: str) -> np.ndarray:
    m = np.eye(3)
    for name, args in re.findall(r"(\w+)\s*\(([^)]*)\)", transform or ""):
        v = [float(x) for x in re.findall(_NUM, args)]
        if name == "translate":
            t = np.array([[1, 0, v[0]], [0, 1, v[1] if len(v) > 1 else 0.0], [0, 0, 1]])
        elif name == "scale":
            sy = v[1] if len(v) > 1 else v[0]
            t = np.diag([v[0], sy, 1.0])
        elif name == "matrix" and len(v) == 6:
            t = np.array([[v[0], v[2], v[4]], [v[1], v[3], v[5]], [0, 0, 1]])
        elif name == "rotate":
            a = np.radians(v[0])
            r = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            if len(v) == 3:
                c = np.array([[1, 0, v[1]], [0, 1, v[2]], [0, 0, 1]])
                r = c @ r @ np.linalg.inv(c)
            t = r
        else:
            raise SvgError(f"unsupported transform {name}({args})")
        m = m @ t
    return m


#: CSS pixels per unit (96 per inch): what the root's width/height may be given in
_UNIT_PX = {"": 1.0, "px": 1.0, "pt": 96.0 / 72.0, "pc": 16.0, "in": 96.0, "cm": 96.0 / 2.54, "mm": 96.0 / 25.4}


def _length_px(value: str) -> float | None:
    """A root ``width``/``height`` ("1280", "960pt", "338.7mm") in pixels; None for a
    percentage or a unit it does not know (then the viewBox is taken as pixels)."""
    m = re.match(rf"\s*({_NUM})\s*([a-zA-Z%]*)\s*$", value or "")
    if not m or m.group(2).lower() not in _UNIT_PX:
        return None
    return float(m.group(1)) * _UNIT_PX[m.group(2).lower()]


def parse_path(d: str) -> np.ndarray:
    """An SVG path ``d`` string -> (P, 2) float64 points (curves sampled)."""
    toks = [(c, float(n)) if not c else (c, None) for c, n in ((m[0], m[1] or "nan") for m in _TOKEN.findall(d))]
    pts: list[np.ndarray] = []
    cur = np.zeros(2)
    start = np.zeros(2)
    last_ctrl = None
    cmd = None
    i = 0
    ts = np.linspace(0, 1, CURVE_SAMPLES + 1)[1:, None]

    def nums(k):
        nonlocal i
        out = []
        for _ in range(k):
            if i >= len(toks) or toks[i][0]:
                raise SvgError(f"path data ends early near command {cmd!r}")
            out.append(toks[i][1])
            i += 1
        return np.array(out)

    while i < len(toks):
        if toks[i][0]:
            cmd = toks[i][0]
            i += 1
            if cmd in "Zz":
                pts.append(start.copy())
                cur = start.copy()
                continue
        elif cmd is None:
            raise SvgError("path data must start with a command")
        rel = cmd.islower()
        c = cmd.upper()
        base = cur if rel else np.zeros(2)
        if c == "A":
            raise SvgError("arc commands (A) are not supported; convert arcs to curves")
        if c in "ML":
            p = nums(2) + base
            if c == "M":
                start = p.copy()
            pts.append(p)
            cur = p
            if c == "M":
                cmd = "l" if rel else "L"
            last_ctrl = None
        elif c == "H":
            x = nums(1)[0] + (cur[0] if rel else 0.0)
            cur = np.array([x, cur[1]])
            pts.append(cur.copy())
            last_ctrl = None
        elif c == "V":
            y = nums(1)[0] + (cur[1] if rel else 0.0)
            cur = np.array([cur[0], y])
            pts.append(cur.copy())
            last_ctrl = None
        elif c in "CS":
            if c == "C":
                c1 = nums(2) + base
            else:
                c1 = 2 * cur - last_ctrl if last_ctrl is not None else cur.copy()
            c2, p = nums(2) + base, nums(2) + base
            b = (1 - ts) ** 3 * cur + 3 * (1 - ts) ** 2 * ts * c1 + 3 * (1 - ts) * ts**2 * c2 + ts**3 * p
            pts.extend(b)
            cur, last_ctrl = p, c2
        elif c in "QT":
            if c == "Q":
                c1 = nums(2) + base
            else:
                c1 = 2 * cur - last_ctrl if last_ctrl is not None else cur.copy()
            p = nums(2) + base
            b = (1 - ts) ** 2 * cur + 2 * (1 - ts) * ts * c1 + ts**2 * p
            pts.extend(b)
            cur, last_ctrl = p, c1
        else:  # pragma: no cover - the tokenizer only yields known letters
            raise SvgError(f"unknown path command {cmd!r}")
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
    except (ValueError, IndexError, ZeroDivisionError, OverflowError, TypeError, RecursionError) as e:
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
        m = m @ _matrix(el.get("transform", ""))
        pts = None
        if tag == "path" and el.get("d"):
            pts = parse_path(el.get("d"))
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
