"""Reading and checking lock layout files (``*.json``, format ``hglayout`` version 1).

This module owns the layout format, the animator's hairstyle as control points, for
hair.build_strands (which builds the hair model from a layout) and the editor's lock
editor (which draws and edits one)::

    {"format": "hglayout", "version": 1, "head": "builtin:head", "thickness": 0.004,
     "locks": [{"id": "bang_l1", "group": "bangs", "root": [x, y, z],
                "centerline": [[x, y, z], ...], "left": [[...], ...], "right": [[...], ...],
                "thickness": 0.005}, ...]}

Head space, metres. ``centerline`` runs root first (its first point is replaced by
``root`` projected onto the head, ``root`` defaults to the first centerline point);
``left`` and ``right`` are the boundary lines, any count >= 2, root first. ``head`` is a
note (which head the layout was styled on), not checked; ``fit_to_head`` uses it to
size the layout when it names a built-in head (see ``hair._retarget``). Every problem is
reported as ``NodeInputError`` naming the file, the lock and the field.

Hair curves from other tools come in through ``hair._layout_usd`` (USD ``BasisCurves``)
and ``hair._layout_obj`` (OBJ polylines) as ``CurveSpec``: a centerline and its half width per
point, already in head space. ``locks_from_curves`` turns them into ``LockSpec`` like
any layout's: the boundary lines lie on the hair sheet, offset by the half width
perpendicular to the curve and to the head normal (``left`` along tangent x normal,
the side the built-in layouts put it), and the lock's thickness is the half width at
the root (a lock is widest where it leaves the scalp).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairgraph import NodeInputError

# The built-in layouts are data of the hair family (a package there, so installs ship them).
LAYOUTS = Path(__file__).resolve().parent.parent / "hair" / "layouts"
BUILTIN_LAYOUTS = {"builtin:default": "default.json", "builtin:second": "second.json"}
DEFAULT_THICKNESS = 0.004  # metres, half the depth of a lock's sheet
MAX_POLYLINE_SEGMENT = 0.005  # m, imported polylines are split this fine


@dataclass(frozen=True)
class LockSpec:
    """One lock as written in the layout.

    root: (3,) float64; centerline: (N, 3) float64, N >= 2; left, right: (N_l, 3) and
    (N_r, 3) float64, each >= 2 points; thickness: metres
    """

    id: str
    group: str
    root: np.ndarray
    centerline: np.ndarray
    left: np.ndarray
    right: np.ndarray
    thickness: float


@dataclass(frozen=True)
class CurveSpec:
    """One hair curve read from another tool's file, head space, metres.

    points: (N, 3) float64, N >= 2, root first, no two consecutive points coincide;
    half_width: (N,) float64 >= 0, half the curve's width at each point
    """

    id: str
    group: str
    points: np.ndarray
    half_width: np.ndarray


def unique_id(name: str, seen: set[str]) -> str:
    """``name``, or ``name_2``, ``name_3``, ... the first not in ``seen`` (which it joins)."""
    out, n = name, 1
    while out in seen:
        n += 1
        out = f"{name}_{n}"
    seen.add(out)
    return out


def drop_repeats(points: np.ndarray, *others: np.ndarray, tol: float = 1e-7):
    """Drop points that coincide with the one before (within ``tol`` metres).

    points: (N, 3) float64; others: (N, ...) arrays filtered alike
    returns: (points, *others) with M <= N rows, the first point always kept
    """
    keep = np.ones(len(points), dtype=bool)
    last = points[0]
    for i in range(1, len(points)):
        if np.linalg.norm(points[i] - last) <= tol:
            keep[i] = False
        else:
            last = points[i]
    return (points[keep],) + tuple(o[keep] for o in others)


def subdivide_polyline(ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A polyline with every segment split to at most 5 mm (positions: first 3 columns).

    Collinear Catmull-Rom control points give a straight spline, so the lock's spline
    through the result stays on the polyline (but for rounding its corners).

    ctrl: (N, D) float64 -> (samples (S, D) float64, segment parameter (S,) float64)
    """
    rows, params = [ctrl[:1]], [np.zeros(1)]
    for i in range(len(ctrl) - 1):
        length = np.linalg.norm(ctrl[i + 1, :3] - ctrl[i, :3])
        k = max(1, int(np.ceil(length / MAX_POLYLINE_SEGMENT)))
        f = np.arange(1, k + 1) / k
        rows.append(ctrl[i] + f[:, None] * (ctrl[i + 1] - ctrl[i]))
        params.append(i + f)
    return np.concatenate(rows), np.concatenate(params)


def locks_from_curves(curves: list[CurveSpec], vertices: np.ndarray, faces: np.ndarray, label: str) -> list[LockSpec]:
    """Locks from imported curves: boundary lines on the hair sheet, on this head.

    The head normal along a curve is the smooth normal at the closest head point of up
    to 16 of its points, interpolated between them; where the curve runs along that
    normal (no sheet direction) the previous point's side direction is carried on.

    vertices: (V, 3) float64; faces: (T, 3) int64, the head the curves are styled on
    """
    from .surface_queries import closest_points, smooth_normals_at

    if not curves:
        raise NodeInputError(f"{label}: holds no hair curves")
    picks = [
        np.unique(np.linspace(0, len(c.points) - 1, min(len(c.points), 16)).round().astype(np.int64)) for c in curves
    ]
    query = np.concatenate([c.points[p] for c, p in zip(curves, picks)])
    _, _, face, bary = closest_points(vertices, faces, query)
    normals_all = smooth_normals_at(vertices, faces, face, bary)
    out, at = [], 0
    for c, pick in zip(curves, picks):
        nq = normals_all[at : at + len(pick)]
        at += len(pick)
        idx = np.arange(len(c.points))
        n = np.stack([np.interp(idx, pick, nq[:, k]) for k in range(3)], axis=1)
        t = np.gradient(c.points, axis=0)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        side = np.cross(t, n)
        prev = None
        for i in range(len(side)):
            length = np.linalg.norm(side[i])
            if length < 0.2 and prev is not None:
                side[i] = prev - (prev @ t[i]) * t[i]
                length = np.linalg.norm(side[i])
            if length < 1e-9:  # the root runs straight out along the normal
                side[i] = np.cross(t[i], [1.0, 0.0, 0.0] if abs(t[i][0]) < 0.9 else [0.0, 0.0, 1.0])
                length = np.linalg.norm(side[i])
            side[i] /= length
            prev = side[i]
        hw = c.half_width[:, None]
        out.append(
            LockSpec(
                c.id,
                c.group,
                c.points[0].copy(),
                c.points,
                c.points + hw * side,
                c.points - hw * side,
                float(c.half_width[0]),
            )
        )
    return out


def head_note(text: str) -> str | None:
    """The ``head`` note of a layout JSON file's text (which head it was styled on), if any."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except (ValueError, RecursionError):
        return None
    note = doc.get("head") if isinstance(doc, dict) else None
    return note if isinstance(note, str) else None


def _reject_constant(name: str):
    raise ValueError(f"non-finite number {name} (NaN and Infinity are not allowed)")


def _points(value, label: str, where: str, field: str, min_count: int = 2) -> np.ndarray:
    if not isinstance(value, list) or not all(isinstance(p, list) and len(p) == 3 for p in value):
        raise NodeInputError(f"{label}: {where}: {field!r} must be a list of [x, y, z] points")
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) for p in value for c in p):
        raise NodeInputError(f"{label}: {where}: {field!r} holds a value that is not a number")
    arr = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(arr).all():
        raise NodeInputError(f"{label}: {where}: {field!r} holds a non-finite number")
    if len(arr) < min_count:
        raise NodeInputError(f"{label}: {where}: {field!r} needs at least {min_count} control points, got {len(arr)}")
    return arr


def _positive(value, label: str, where: str, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise NodeInputError(f"{label}: {where}: {field!r} must be a finite number >= 0, got {value!r}")
    return float(value)


def parse_layout(text: str, label: str) -> list[LockSpec]:
    """The locks of a layout file's text; ``label`` names the file in messages."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except (ValueError, RecursionError) as e:
        raise NodeInputError(f"{label}: not a valid layout JSON file ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != "hglayout":
        raise NodeInputError(f'{label}: not a lock layout (expected an object with "format": "hglayout")')
    if doc.get("version") != 1:
        raise NodeInputError(f"{label}: layout version {doc.get('version')!r} is not supported (expected 1)")
    locks = doc.get("locks")
    if not isinstance(locks, list) or not locks:
        raise NodeInputError(f"{label}: 'locks' must be a non-empty list")
    default_thickness = _positive(doc.get("thickness", DEFAULT_THICKNESS), label, "layout", "thickness")

    out: list[LockSpec] = []
    seen: set[str] = set()
    for i, lk in enumerate(locks):
        if not isinstance(lk, dict):
            raise NodeInputError(f"{label}: lock {i} must be an object")
        lid = lk.get("id")
        if not isinstance(lid, str) or not lid:
            raise NodeInputError(f"{label}: lock {i}: 'id' must be a non-empty string")
        where = f"lock {lid!r}"
        if lid in seen:
            raise NodeInputError(f"{label}: {where}: duplicate lock id")
        seen.add(lid)
        group = lk.get("group", "")
        if not isinstance(group, str):
            raise NodeInputError(f"{label}: {where}: 'group' must be a string")
        centre = _points(lk.get("centerline"), label, where, "centerline")
        root = lk.get("root", centre[0].tolist())
        root = _points([root] if isinstance(root, list) and len(root) == 3 else root, label, where, "root", 1)[0]
        left = _points(lk.get("left"), label, where, "left")
        right = _points(lk.get("right"), label, where, "right")
        for field, arr in (("centerline", centre[1:]), ("left", left), ("right", right)):
            chord = np.linalg.norm(np.diff(arr, axis=0), axis=1) if len(arr) > 1 else np.ones(1)
            if (chord < 1e-6).any():
                k = int(np.argmax(chord < 1e-6))
                raise NodeInputError(f"{label}: {where}: {field!r} control points {k} and {k + 1} coincide")
        thickness = _positive(lk.get("thickness", default_thickness), label, where, "thickness")
        out.append(LockSpec(lid, group, root, centre, left, right, thickness))
    return out
