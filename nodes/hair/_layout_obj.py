"""Hair curves from OBJ polylines (``l`` elements).

This module owns reading the polylines of a Wavefront OBJ file into ``CurveSpec`` (see
``common.layouts``). The file is taken as head space already: metres, +y up (what Blender's
and Houdini's OBJ exporters write by default). Each ``l`` element is one curve; as
Blender writes a curve's polyline as one two-vertex ``l`` per edge, an ``l`` that starts
at the vertex the previous one (in the same object) ended on continues that curve.
A curve's lock id is the current ``o`` / ``g`` name (suffixed ``_<index>`` when that
name holds several curves, ``_2``, ``_3``... when a name repeats), else ``curve_<index>``;
each polyline split to at most 5 mm segments (as
USD linear curves are); its group is "hair", its half width the layout default thickness (OBJ has no widths).
Faces, normals and texture coordinates are ignored.
"""

from __future__ import annotations

import numpy as np

from hairgraph import NodeInputError

from ..common.layouts import DEFAULT_THICKNESS, CurveSpec, drop_repeats, subdivide_polyline, unique_id


def read_obj_curves(text: str, label: str, default_thickness: float = DEFAULT_THICKNESS) -> list[CurveSpec]:
    """The polylines of an OBJ file's text, head space. ``label`` names the file in messages."""
    verts: list[list[float]] = []
    curves: list[tuple[str | None, list[int], int]] = []  # (name, vertex indices, line)
    name: str | None = None
    lines = text.replace("\\\n", " ").splitlines()
    for lineno, raw in enumerate(lines, 1):
        tok = raw.split("#", 1)[0].split()
        if not tok:
            continue
        if tok[0] == "v":
            try:
                xyz = [float(x) for x in tok[1:4]]
            except ValueError:
                raise NodeInputError(f"{label}: line {lineno}: 'v' holds a value that is not a number") from None
            if len(xyz) != 3 or not np.isfinite(xyz).all():
                raise NodeInputError(f"{label}: line {lineno}: 'v' needs 3 finite numbers")
            verts.append(xyz)
        elif tok[0] in ("o", "g"):
            name = " ".join(tok[1:]) or None
        elif tok[0] == "l":
            idx = []
            for t in tok[1:]:
                try:
                    i = int(t.split("/")[0])
                except ValueError:
                    raise NodeInputError(f"{label}: line {lineno}: 'l' index {t!r} is not an integer") from None
                j = len(verts) + i if i < 0 else i - 1
                if i == 0 or not 0 <= j < len(verts):
                    raise NodeInputError(f"{label}: line {lineno}: 'l' index {i} names no vertex")
                idx.append(j)
            if len(idx) < 2:
                raise NodeInputError(f"{label}: line {lineno}: 'l' needs at least 2 vertices")
            if curves and curves[-1][0] == name and curves[-1][1][-1] == idx[0]:
                curves[-1][1].extend(idx[1:])
            else:
                curves.append((name, idx, lineno))
    if not curves:
        raise NodeInputError(f"{label}: holds no polylines ('l' elements): no hair curves")
    v = np.asarray(verts, dtype=np.float64)
    per_name: dict[str | None, int] = {}
    for nm, _, _ in curves:
        per_name[nm] = per_name.get(nm, 0) + 1
    out: list[CurveSpec] = []
    seen: set[str] = set()
    index: dict[str | None, int] = {}
    for k, (nm, idx, lineno) in enumerate(curves):
        if nm is None:
            base = f"curve_{k}"
        else:
            base = nm if per_name[nm] == 1 else f"{nm}_{index.get(nm, 0)}"
            index[nm] = index.get(nm, 0) + 1
        lock = unique_id(base, seen)
        (points,) = drop_repeats(subdivide_polyline(v[idx])[0])
        if len(points) < 2:
            raise NodeInputError(f"{label}: line {lineno}: lock {lock!r}: the polyline's points all coincide")
        out.append(CurveSpec(lock, "hair", points, np.full(len(points), default_thickness)))
    return out
