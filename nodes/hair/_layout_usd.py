"""Hair curves from USD: every ``BasisCurves`` prim of a stage (``.usd``, ``.usda``, ``.usdc``).

This module owns reading the curves Blender's and Houdini's USD exporters write for hair
into head space ``CurveSpec`` (see ``common.layouts``): every curve of every ``BasisCurves``
prim is one lock, its id the prim's name (suffixed ``_<index>`` when the prim holds
several curves, ``_2``, ``_3``... when a name repeats), its group the parent prim's name
("hair" at the stage's top). Points are moved by the prim's world transform, then to
metres (``metersPerUnit``; where it is not authored, USD's fallback 0.01, centimetres) and to +y up (a z-up stage is turned as ``mesh.load_head``
turns a z-up mesh: (x, y, z) -> (x, z, -y)). Values are read at the earliest time
sample (the default value where there are none): the rest pose.

Curve types: ``linear`` curves are their polylines, each segment split to at most
5 mm so the Catmull-Rom spline ``build_strands`` runs through them stays on the
polyline (collinear control points give a straight spline). ``cubic`` curves
(``bezier``, ``bspline``, ``catmullRom`` basis; ``nonperiodic`` or ``pinned`` wrap) are
*evaluated* with their own basis, 8 samples per segment, and those samples become the
Catmull-Rom control points: the lock follows the curve the exporter meant, not its
control hull. Periodic (closed) curves cannot be locks and are refused.

``widths`` (constant, uniform: one per curve, vertex: one per control point,
interpolated with the curve's basis, varying / faceVarying: one per segment end) are
scaled like the points; half the width is the half width of the lock's sheet. A prim
without widths gets the layout default thickness as its half width.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hairgraph import NodeInputError

from ..common.layouts import DEFAULT_THICKNESS, CurveSpec, drop_repeats, subdivide_polyline, unique_id
from ..mesh.load_head import UP_ROTATIONS

USD_EXTENSIONS = (".usd", ".usda", ".usdc")
USD_MODULES = ("pxr.Usd", "pxr.UsdGeom")  # what read_usd_curves imports
SAMPLES_PER_SEGMENT = 8

# Cubic bases as 4x4 matrices M: a segment's point at t is [t^3, t^2, t, 1] M [P0..P3],
# with the step between segments' first control points ("vstep" in the USD schema).
_BASES = {
    "bezier": (np.array([[-1.0, 3, -3, 1], [3, -6, 3, 0], [-3, 3, 0, 0], [1, 0, 0, 0]]), 3),
    "bspline": (np.array([[-1.0, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]]) / 6.0, 1),
    "catmullRom": (np.array([[-1.0, 3, -3, 1], [2, -5, 4, -1], [-1, 0, 1, 0], [0, 2, 0, 0]]) / 2.0, 1),
}


def _n_segments(kind: str, basis: str, wrap: str, n: int) -> int:
    """Segments of one curve of ``n`` control points (0: too few points)."""
    if kind == "linear":
        return n - 1
    if basis == "bezier":
        return (n - 1) // 3 if n >= 4 and (n - 1) % 3 == 0 else 0
    return n - 1 if wrap == "pinned" else n - 3


def _evaluate_cubic(ctrl: np.ndarray, basis: str, wrap: str) -> tuple[np.ndarray, np.ndarray]:
    """Dense samples of one cubic curve.

    ctrl: (N, D) float64 control points (any D: positions with the width as a last column)
    returns: samples (S, D) float64 and their segment parameter (S,) float64 (segment
        index + t), S = 8 * segments + 1
    """
    m, step = _BASES[basis]
    if wrap == "pinned" and basis != "bezier":
        # Phantom points reflected at each end: the curve starts at the first control
        # point and ends at the last (the USD schema's pinned wrap).
        ctrl = np.concatenate([2 * ctrl[:1] - ctrl[1:2], ctrl, 2 * ctrl[-1:] - ctrl[-2:-1]])
    n_seg = (len(ctrl) - 1) // 3 if basis == "bezier" else len(ctrl) - 3
    u = np.linspace(0.0, float(n_seg), n_seg * SAMPLES_PER_SEGMENT + 1)
    seg = np.minimum(np.floor(u).astype(np.int64), n_seg - 1)
    t = u - seg
    powers = np.stack([t**3, t**2, t, np.ones_like(t)], axis=1)  # (S, 4)
    weights = powers @ m  # (S, 4)
    first = seg * step
    pts = sum(weights[:, k, None] * ctrl[first + k] for k in range(4))
    return pts, u


def read_usd_curves(path: Path, label: str, default_thickness: float = DEFAULT_THICKNESS) -> list[CurveSpec]:
    """The hair curves of a USD stage, head space. ``label`` names the file in messages."""
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        raise NodeInputError(f"{label}: reading USD needs usd-core (pip install usd-core)") from None
    if not path.is_file():
        raise NodeInputError(f"{label}: cannot read the layout (no such file)")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as e:  # pxr raises Tf.ErrorException for any unreadable layer
        why = (str(e).strip().splitlines() or [type(e).__name__])[-1]
        raise NodeInputError(f"{label}: not a readable USD stage ({why})") from None
    if stage is None:
        raise NodeInputError(f"{label}: not a readable USD stage")
    rot = UP_ROTATIONS["z"] if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else UP_ROTATIONS["y"]
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    time = Usd.TimeCode.EarliestTime()
    xforms = UsdGeom.XformCache(time)

    out: list[CurveSpec] = []
    seen: set[str] = set()
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        where = f"prim {str(prim.GetPath())!r}"
        curves = UsdGeom.BasisCurves(prim)
        pts = curves.GetPointsAttr().Get(time)
        counts = curves.GetCurveVertexCountsAttr().Get(time)
        if pts is None or counts is None or len(pts) == 0 or len(counts) == 0:
            raise NodeInputError(f"{label}: {where}: 'points' and 'curveVertexCounts' must be authored")
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        counts = np.asarray(counts, dtype=np.int64)
        if (counts < 0).any() or counts.sum() != len(pts):
            raise NodeInputError(
                f"{label}: {where}: 'curveVertexCounts' add up to {int(counts.sum())}, but there are {len(pts)} points"
            )
        if not np.isfinite(pts).all():
            raise NodeInputError(f"{label}: {where}: 'points' holds a non-finite number")
        kind = str(curves.GetTypeAttr().Get() or "cubic")
        basis = str(curves.GetBasisAttr().Get() or "bezier")
        wrap = str(curves.GetWrapAttr().Get() or "nonperiodic")
        if kind not in ("linear", "cubic"):
            raise NodeInputError(f"{label}: {where}: 'type' {kind!r} is not linear or cubic")
        if kind == "cubic" and basis not in _BASES:
            raise NodeInputError(f"{label}: {where}: 'basis' {basis!r} is not one of {', '.join(_BASES)}")
        if wrap == "periodic":
            raise NodeInputError(f"{label}: {where}: 'wrap' is periodic: closed curves cannot be hair locks")
        n_seg = np.array([_n_segments(kind, basis, wrap, int(c)) for c in counts])
        if (n_seg < 1).any():
            i = int(np.argmax(n_seg < 1))
            raise NodeInputError(
                f"{label}: {where}: curve {i}: 'curveVertexCounts' {int(counts[i])} is too few "
                f"(or not 3k+1 for bezier) for a {kind} {basis if kind == 'cubic' else ''} curve".replace("  ", " ")
            )

        m = np.asarray(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)  # row vectors
        head_pts = ((pts @ m[:3, :3] + m[3, :3]) * mpu) @ rot.T
        width_scale = abs(np.linalg.det(m[:3, :3])) ** (1.0 / 3.0) * mpu

        widths = curves.GetWidthsAttr().Get(time)
        interp = str(curves.GetWidthsInterpolation())
        starts = np.concatenate([[0], np.cumsum(counts)])
        if widths is None or len(widths) == 0:
            per_vertex = None
        else:
            widths = np.asarray(widths, dtype=np.float64).reshape(-1) * width_scale
            if not np.isfinite(widths).all() or (widths < 0).any():
                raise NodeInputError(f"{label}: {where}: 'widths' must be finite numbers >= 0")
            need = {
                "constant": 1,
                "uniform": len(counts),
                "vertex": len(pts),
                "varying": int((n_seg + 1).sum()),
                "faceVarying": int((n_seg + 1).sum()),
            }.get(interp)
            if need is None:
                raise NodeInputError(f"{label}: {where}: 'widths' interpolation {interp!r} is not supported")
            if len(widths) != need:
                raise NodeInputError(
                    f"{label}: {where}: 'widths' has {len(widths)} values, {interp} interpolation needs {need}"
                )
            per_vertex = widths
        vary_starts = np.concatenate([[0], np.cumsum(n_seg + 1)])

        parent = prim.GetParent()
        group = parent.GetName() if parent and not parent.IsPseudoRoot() else "hair"
        for i in range(len(counts)):
            ctrl = head_pts[starts[i] : starts[i + 1]]
            w_col = None
            if per_vertex is not None and interp == "vertex":
                w_col = per_vertex[starts[i] : starts[i + 1]]
            full = np.column_stack([ctrl, w_col if w_col is not None else np.zeros(len(ctrl))])
            if kind == "linear":
                samples, u = subdivide_polyline(full)
            else:
                samples, u = _evaluate_cubic(full, basis, wrap)
            points = samples[:, :3]
            if per_vertex is None:
                half = np.full(len(points), default_thickness)
            elif interp == "vertex":
                half = 0.5 * np.maximum(samples[:, 3], 0.0)
            elif interp == "constant":
                half = np.full(len(points), 0.5 * per_vertex[0])
            elif interp == "uniform":
                half = np.full(len(points), 0.5 * per_vertex[i])
            else:
                ends = per_vertex[vary_starts[i] : vary_starts[i + 1]]
                half = 0.5 * np.interp(u, np.arange(len(ends)), ends)
            points, half = drop_repeats(points, half)
            lock = unique_id(prim.GetName() + (f"_{i}" if len(counts) > 1 else ""), seen)
            if len(points) < 2:
                raise NodeInputError(f"{label}: {where}: lock {lock!r}: 'points' of curve {i} all coincide")
            out.append(CurveSpec(lock, group, points, half))
    if not out:
        raise NodeInputError(f"{label}: the USD stage holds no BasisCurves prim (no hair curves)")
    return out
