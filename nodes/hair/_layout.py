"""Reading and checking lock layout files (``*.json``, format ``hglayout`` version 1).

This module owns the layout format, the animator's hairstyle as control points::

    {"format": "hglayout", "version": 1, "head": "builtin:head", "thickness": 0.004,
     "locks": [{"id": "bang_l1", "group": "bangs", "root": [x, y, z],
                "centerline": [[x, y, z], ...], "left": [[...], ...], "right": [[...], ...],
                "thickness": 0.005}, ...]}

Head space, metres. ``centerline`` runs root first (its first point is replaced by
``root`` projected onto the head, ``root`` defaults to the first centerline point);
``left`` and ``right`` are the boundary lines, any count >= 2, root first. ``head`` is a
note for people (which head the layout was styled on), not checked. Every problem is
reported as ``NodeInputError`` naming the file, the lock and the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hairgraph import NodeInputError

LAYOUTS = Path(__file__).resolve().parent / "layouts"
BUILTIN_LAYOUTS = {"builtin:default": "default.json", "builtin:second": "second.json"}
DEFAULT_THICKNESS = 0.004  # metres, half the depth of a lock's sheet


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
