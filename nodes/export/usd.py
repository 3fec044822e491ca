"""The ``export.usd`` node: the animated locks as USD BasisCurves (usd-core), time-sampled.

One ``BasisCurves`` prim holds every lock as a cubic Catmull-Rom curve through the
lock's centre line (the centre of its two boundary points), with a phantom point
reflected past each end so the curve passes through the root and the tip (plain
``nonperiodic`` wrap, which Blender, Houdini and Maya all read). Per frame it carries
points, widths (the boundary-to-boundary width, ``varying``: one per centre point) and
normals (the lock's thickness direction, so renderers draw ribbons facing it), and a
``lockId`` primvar names the curves. The optional head is a ``Mesh`` under a
time-sampled transform. Y up, metres, the shot's frame rate.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Animation, HeadMesh

from ..common.lock_frames import lock_frames
from ._atomic import atomic_path

USD_MODULES = ("pxr.Gf", "pxr.Sdf", "pxr.Usd", "pxr.UsdGeom", "pxr.Vt")  # what write_stage imports

USD_SUFFIXES = (".usd", ".usda", ".usdc")


def curve_samples(animation: Animation, drawings=None):
    """points (D, K, N+2, 3) float32 (phantom ends included), widths (D, K, N) float32
    metres, normals (D, K, N, 3) float32 unit, from the boundaries (T, K, N, 2, 3) of the
    frames ``drawings`` ((D,) int; None: all T, D = T)."""
    pick = slice(None) if drawings is None else np.asarray(drawings, dtype=np.int64)
    b = np.asarray(animation.boundary[pick], dtype=np.float64)
    centre, _, half_width, _, depth = lock_frames(b, np.asarray(animation.points[pick], dtype=np.float64))
    first = 2.0 * centre[:, :, :1] - centre[:, :, 1:2]
    last = 2.0 * centre[:, :, -1:] - centre[:, :, -2:-1]
    pts = np.concatenate([first, centre, last], axis=2)
    return pts.astype(np.float32), (2.0 * half_width).astype(np.float32), depth.astype(np.float32)


def write_stage(path, animation: Animation, head: HeadMesh | None, first_frame: int, color, shot_frames=None) -> None:
    """The stage of the shot frames ``shot_frames`` ((N,) int, ascending; None: all)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    t_n, k_n = animation.n_frames, len(animation.lock_ids)
    times = list(range(t_n)) if shot_frames is None else [int(t) for t in shot_frames]
    # only the drawings those frames show (a frame request leaves the others unmade)
    drawings = sorted({int(animation.drawing[t]) for t in times})
    row = {d: i for i, d in enumerate(drawings)}
    pts, widths, normals = curve_samples(animation, drawings)
    n_cv = pts.shape[2]
    stage = Usd.Stage.CreateNew(str(path))
    try:
        fps = float(animation.fps) or 24.0
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        stage.SetStartTimeCode(first_frame + times[0])
        stage.SetEndTimeCode(first_frame + times[-1])
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        root = UsdGeom.Xform.Define(stage, "/Root")
        stage.SetDefaultPrim(root.GetPrim())

        curves = UsdGeom.BasisCurves.Define(stage, "/Root/Hair")
        curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
        curves.CreateBasisAttr(UsdGeom.Tokens.catmullRom)
        curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
        curves.CreateCurveVertexCountsAttr(Vt.IntArray([n_cv] * k_n))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.varying)
        curves.SetNormalsInterpolation(UsdGeom.Tokens.varying)
        pv = UsdGeom.PrimvarsAPI(curves.GetPrim())
        pv.CreatePrimvar("lockId", Sdf.ValueTypeNames.StringArray, UsdGeom.Tokens.uniform).Set(
            Vt.StringArray([str(i) for i in animation.lock_ids])
        )
        curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, color))]))
        p_attr, w_attr, n_attr = curves.CreatePointsAttr(), curves.CreateWidthsAttr(), curves.CreateNormalsAttr()
        ext_attr = curves.CreateExtentAttr()
        for t in times:
            d = row[int(animation.drawing[t])]
            tc = Usd.TimeCode(first_frame + t)
            p = pts[d].reshape(-1, 3)
            p_attr.Set(Vt.Vec3fArray.FromNumpy(p), tc)
            w_attr.Set(Vt.FloatArray.FromNumpy(widths[d].ravel()), tc)
            n_attr.Set(Vt.Vec3fArray.FromNumpy(normals[d].reshape(-1, 3)), tc)
            pad = float(widths[d].max()) * 0.5
            lo, hi = p.min(axis=0) - pad, p.max(axis=0) + pad
            ext_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]), tc)

        if head is not None:
            xf = UsdGeom.Xform.Define(stage, "/Root/HeadXform")
            op = xf.AddTransformOp()
            for t in times:
                pose = np.asarray(animation.head_pose[int(animation.drawing[t])], dtype=np.float64)
                op.Set(Gf.Matrix4d(pose.T.tolist()), Usd.TimeCode(first_frame + t))  # USD: row vectors
            mesh = UsdGeom.Mesh.Define(stage, "/Root/HeadXform/Head")
            v = np.asarray(head.vertices, dtype=np.float32)
            f = np.asarray(head.faces, dtype=np.int32)
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(f)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.ravel()))
            mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, v.min(0))), Gf.Vec3f(*map(float, v.max(0)))]))
        stage.GetRootLayer().Save()
    finally:
        del stage


# pxr is imported before the evaluation starts any compute (see NodeType.imports)
@node("export.usd", version=1, category="Export", side_effect=True, frame_aware=True, imports=USD_MODULES)
class ExportUsd:
    """Write the animated locks (and the head) as a USD file of time-sampled BasisCurves.

    Catmull-Rom curves through each lock's centre line with widths and ribbon normals
    per frame, loadable in Blender, Houdini and Maya; ``.usda`` writes text, ``.usd``
    and ``.usdc`` the binary crate format. Written to a temporary name, then renamed.
    An evaluation of some frames only (``run --frames``) writes time samples of just those.
    """

    animation = In(Animation, doc="the shot")
    head = In(HeadMesh, optional=True, doc="the head, head space; posed by the Animation's head_pose")
    path = Param("hair.usd", kind="outpath", doc="USD file (.usd, .usda or .usdc), relative to --out")
    first_frame = Param(1, min=-1_000_000, max=1_000_000, doc="the time code of the shot's first frame")
    color = Param([0.55, 0.33, 0.22], kind="color", size=3, min=0.0, max=1.0, doc="the curves' display colour")
    files = Out(list, doc="the files written, relative to --out")

    def compute(self, animation: Animation, head: HeadMesh | None = None, *, path, first_frame, color, ctx) -> dict:
        if not path.lower().endswith(USD_SUFFIXES):
            raise NodeInputError(f"path {path!r}: expected a name ending in {', '.join(USD_SUFFIXES)}")
        if animation.n_frames == 0:
            raise NodeInputError("animation: the shot has no frames")
        wanted = ctx.shot_frames(animation.n_frames)
        ctx.progress(0.0, path)
        with atomic_path(ctx.output_path(path)) as tmp:
            write_stage(tmp, animation, head, int(first_frame), color, None if ctx.frames is None else wanted)
        ctx.progress(1.0)
        return {"files": [path]}
