"""The ``hair.build_strands`` node: the paper's sparse hair model from a lock layout.

This module owns turning the animator's layout (control points per lock: an hglayout
JSON file, see ``common.layouts``, or hair curves from another tool, USD ``BasisCurves`` or OBJ
polylines, see ``_layout_usd`` and ``_layout_obj``; a layout made for another head is
retargeted by ``fit_to_head``, see ``_retarget``) into the ``HairModel`` every later
stage reads: each centerline is a centripetal Catmull-Rom spline cut into L rigid
links of exactly equal length, the root projected onto the head; the two boundary
lines are sampled at the same normalised arc-length positions and stored as offsets in
their link's frame; each link gets a parallel-transported frame (no flips), a mass, an
inertia and a joint spring from the parameters. The model also carries the solids its locks stay outside
of (the head's signed distance grid and the user's sphere and capsule colliders, see
``nodes/common/colliders``) and each point's clearance, so the simulation, the deform
and the transition all keep hair out of the same head. A layout whose locks cannot be
placed is refused with one message listing every such lock and what to change.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import Colliders, HairModel, HeadMesh

from ..common.colliders import DEFAULT_CELL, build_colliders, clearance
from ..common.layouts import BUILTIN_LAYOUTS, LAYOUTS, LockSpec, head_note, locks_from_curves, parse_layout
from ..common.surface_queries import closest_points, smooth_normals_at
from ._catmull_rom import arc_length_table, catmull_rom_dense, sample_at_fraction
from ._layout_obj import read_obj_curves
from ._layout_usd import USD_EXTENSIONS, USD_MODULES, read_usd_curves
from ._retarget import retarget


def _read_layout(path: str, ctx) -> tuple[bytes, str, Path]:
    """(content, label, file) of the layout named by ``path``."""
    if path.startswith("builtin:"):
        if path not in BUILTIN_LAYOUTS:
            raise NodeInputError(f"{path}: no such built-in layout, expected one of {', '.join(BUILTIN_LAYOUTS)}")
        file, label = LAYOUTS / BUILTIN_LAYOUTS[path], path
    else:
        file, label = ctx.resolve_input(path), path
    try:
        return file.read_bytes(), label, file
    except OSError as e:
        raise NodeInputError(f"{label}: cannot read the layout ({e.strerror or e})") from None


def load_layout(path: str, ctx, vertices: np.ndarray, faces: np.ndarray) -> tuple[list[LockSpec], str, str | None]:
    """The locks of the layout named by ``path``, its label and its ``head`` note.

    ``.usd`` / ``.usda`` / ``.usdc``: USD BasisCurves (``_layout_usd``); ``.obj``: OBJ
    polylines (``_layout_obj``); anything else: hglayout JSON (``common.layouts``). Imported
    curves get their boundary lines on this head (vertices (V, 3) float64, faces (T, 3)
    int64), see ``locks_from_curves``.
    """
    data, label, file = _read_layout(path, ctx)
    ext = file.suffix.lower()
    if ext in USD_EXTENSIONS:
        return locks_from_curves(read_usd_curves(file, label), vertices, faces, label), label, None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise NodeInputError(f"{label}: not a UTF-8 text file") from None
    if ext == ".obj":
        return locks_from_curves(read_obj_curves(text, label), vertices, faces, label), label, None
    return parse_layout(text, label), label, head_note(text)


def _placement_error(label: str, head: str, bad: list[tuple[str, str]], advice: str) -> NodeInputError:
    """One error listing every lock that cannot be placed: (lock id, what is wrong)."""
    what = "; ".join(f"lock {lid!r}: {why}" for lid, why in bad)
    n = f"{len(bad)} locks cannot" if len(bad) > 1 else "a lock cannot"
    return NodeInputError(f"{label}: {n} be placed on {head!r}: {what}; {advice}")


def equal_chord_walk(dense: np.ndarray, n_valid: np.ndarray, links: int) -> tuple[np.ndarray, np.ndarray]:
    """Cut dense polylines into ``links`` chords of one equal length per polyline.

    Starting at the first point, each next point is where the polyline first leaves
    the sphere of radius l around the current one; l is solved (Illinois regula falsi)
    so the last point lands on the polyline's end. Chords, not arc lengths, are equal:
    the links are rigid rods, so their straight lengths are what must match.

    dense: (K, M, 3) float64, polylines padded after their last valid point (any values)
    n_valid: (K,) int64, valid points per polyline, >= 2
    returns: points (K, links+1, 3) float64 and their arc-length positions (K, links+1)
        float64 along the polyline
    """
    k_n, m_n, _ = dense.shape
    rows = np.arange(k_n)
    last = n_valid - 1
    seg_len = np.linalg.norm(np.diff(dense, axis=1), axis=2)
    seg_len[np.arange(m_n - 1)[None, :] >= last[:, None]] = 0.0
    arc = np.concatenate([np.zeros((k_n, 1)), np.cumsum(seg_len, axis=1)], axis=1)
    total = arc[rows, last]
    # Past its end each polyline continues straight along its last chord, so the walk
    # is defined (and monotone in l) for every trial length.
    tail = dense[rows, last] - dense[rows, last - 1]
    tail /= np.linalg.norm(tail, axis=1, keepdims=True)
    ext = dense.copy()
    idx = np.arange(m_n)[None, :]
    beyond = idx > last[:, None]
    far = dense[rows, last][:, None, :] + tail[:, None, :] * (2.0 * total)[:, None, None]
    ext = np.where(beyond[:, :, None], far, ext)
    arc_ext = np.where(beyond, (total * 3.0)[:, None], arc)
    if (n_valid >= m_n).any():
        # No room for the extension point: append one.
        ext = np.concatenate([ext, (dense[rows, last] + tail * 2.0 * total[:, None])[:, None]], axis=1)
        arc_ext = np.concatenate([arc_ext, (3.0 * total)[:, None]], axis=1)
        idx = np.arange(ext.shape[1])[None, :]

    m_last = ext.shape[1] - 1
    window = min(m_last, 4 * (m_n // links) + 16)

    def walk(step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = np.empty((k_n, links + 1, 3))
        s = np.empty((k_n, links + 1))
        pts[:, 0], s[:, 0] = ext[:, 0], 0.0
        seg = np.zeros(k_n, dtype=np.int64)
        p = ext[:, 0]
        for j in range(1, links + 1):
            # Search a window of samples past the current segment first (a link spans
            # about M / L samples); the rare lock whose crossing lies beyond it, the whole row.
            win = np.minimum(seg[:, None] + 1 + np.arange(window), m_last)
            ok = np.linalg.norm(ext[rows[:, None], win] - p[:, None, :], axis=2) >= step[:, None]
            m = win[rows, np.argmax(ok, axis=1)]
            miss = ~ok.any(axis=1)
            if miss.any():
                dist = np.linalg.norm(ext[miss] - p[miss, None, :], axis=2)
                ok_full = (dist >= step[miss, None]) & (idx[0] > seg[miss, None])
                m[miss] = np.where(ok_full.any(axis=1), np.argmax(ok_full, axis=1), m_last)
            a, b = ext[rows, m - 1], ext[rows, m]
            e, g = a - p, b - a
            qa = (g * g).sum(1)
            qb = 2.0 * (e * g).sum(1)
            qc = (e * e).sum(1) - step**2
            t = (-qb + np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * np.where(qa > 0, qa, 1.0))
            t = np.clip(t, 0.0, 1.0)
            p = a + t[:, None] * g
            seg = m - 1
            pts[:, j] = p
            s[:, j] = arc_ext[rows, m - 1] + t * (arc_ext[rows, m] - arc_ext[rows, m - 1])
        return pts, s

    # Illinois regula falsi on f(l) = (arc position of the last point) - (length),
    # bracketed by l = 0 (f = -length) and l = length / L (chords <= arcs, so f >= 0).
    lo, f_lo = np.zeros(k_n), -total
    hi = total / links
    pts, s = walk(hi)
    f_hi = s[:, -1] - total
    for _ in range(100):
        # Done when the tip lands on the end, or (a walk that jumps where the curve
        # folds back near itself) when the bracket on l cannot shrink any more.
        if ((np.abs(f_hi) <= 1e-13 * total) | (np.abs(hi - lo) <= 1e-15 * total)).all():
            break
        denom = f_hi - f_lo
        trial = np.where(denom != 0, hi - f_hi * (hi - lo) / np.where(denom != 0, denom, 1.0), hi)
        tp, ts = walk(trial)
        ft = ts[:, -1] - total
        same = np.sign(ft) == np.sign(f_hi)
        # Root between hi and trial: hi becomes the other end; else halve the stale end.
        lo, f_lo = np.where(same, lo, hi), np.where(same, 0.5 * f_lo, f_hi)
        hi, f_hi, pts, s = trial, ft, tp, ts
    return pts, s


def link_frames(points: np.ndarray, normals: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """Parallel-transported link frames, as rotation matrices.

    Link j's local -y is its direction; link 0's local +z is the root normal made
    perpendicular to the link (out of the scalp), its local x across the lock; every
    next frame is the previous one turned by the smallest rotation between the two
    link directions, so the twist about the axis is continuous and frames never flip.

    points: (K, L+1, 3) float64 centerline; normals: (K, 3) float64 root normals
    hint: (K, 3) float64, a fallback "out" direction where a link leaves along the normal
    returns: (K, L, 3, 3) float64, columns x, y, z of each link frame in head space
    """
    d = np.diff(points, axis=1)
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    k_n, l_n, _ = d.shape
    y = -d[:, 0]
    z = np.zeros((k_n, 3))
    done = np.zeros(k_n, dtype=bool)
    for cand in (normals, hint, np.broadcast_to([0.0, 0.0, 1.0], (k_n, 3)), np.broadcast_to([1.0, 0.0, 0.0], (k_n, 3))):
        c = cand - (cand * y).sum(1, keepdims=True) * y
        n = np.linalg.norm(c, axis=1)
        take = ~done & (n > 0.1)
        z[take] = c[take] / n[take, None]
        done |= take
    x = np.cross(y, z)
    frames = np.empty((k_n, l_n, 3, 3))
    frames[:, 0] = np.stack([x, y, np.cross(x, y)], axis=2)
    for j in range(1, l_n):
        a, b = d[:, j - 1], d[:, j]
        axis = np.cross(a, b)
        sin = np.linalg.norm(axis, axis=1)
        cos = (a * b).sum(1)
        # Antiparallel links have no unique smallest rotation: turn about x, leaving it.
        axis = np.where(sin[:, None] > 1e-12, axis / np.where(sin > 1e-12, sin, 1.0)[:, None], x)
        ang = np.arctan2(sin, cos)[:, None]
        x = (
            x * np.cos(ang)
            + np.cross(axis, x) * np.sin(ang)
            + axis * (axis * x).sum(1, keepdims=True) * (1 - np.cos(ang))
        )
        y = -b
        x = x - (x * y).sum(1, keepdims=True) * y
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        frames[:, j] = np.stack([x, y, np.cross(x, y)], axis=2)
    return frames


# pxr (for a USD layout) is imported before the evaluation starts any compute (see NodeType.imports)
@node("hair.build_strands", version=3, category="Hair", imports=USD_MODULES)
class BuildStrands:
    """Build the sparse hair model: locks of L equal rigid links from a lock layout.

    Each lock's centerline (a centripetal Catmull-Rom spline through the layout's
    control points, the root projected onto the head) becomes a chain of ``links``
    equal links with ball joints; its two boundary lines follow the links as offsets
    in the link frames. Masses, inertias, joint springs and damping come from the
    parameters, the springs softening from root to tip. ``layout`` also reads hair
    curves from USD (BasisCurves, as Blender and Houdini export hair) and OBJ polylines;
    ``fit_to_head`` scales and moves a layout styled on another head onto this one.
    """

    head = In(HeadMesh, doc="the head the roots are projected onto")
    layout = Param(
        "builtin:default",
        kind="path",
        doc="lock layout: hglayout JSON, USD BasisCurves (.usd/.usda/.usdc), OBJ polylines, "
        "or builtin:default / builtin:second",
    )
    links = Param(16, min=2, max=64, doc="rigid links per lock (L)")
    density = Param(0.02, min=1e-5, max=10.0, unit="kg/m", scale="log", doc="linear density of a lock")
    lock_radius = Param(0.003, min=1e-4, max=0.05, unit="m", doc="radius of a lock's cross-section, for its inertia")
    stiffness = Param(0.02, min=1e-6, max=100.0, unit="N m/rad", scale="log", doc="joint spring at the root")
    stiffness_tip_ratio = Param(0.3, min=0.01, max=10.0, scale="log", doc="tip joint's spring / root joint's spring")
    damping = Param(1e-4, min=0.0, max=1.0, unit="N m s/rad", doc="joint damping at the root, same root-to-tip profile")
    boundary_stiffness = Param(400.0, min=0.0, max=1e6, unit="1/s^2", doc="boundary springs, per unit mass")
    boundary_damping = Param(10.0, min=0.0, max=1e4, unit="1/s", doc="boundary spring damping, per unit mass")
    thickness_scale = Param(1.0, min=0.0, max=10.0, doc="multiplies every lock's thickness")
    root_tolerance = Param(0.02, min=0.0, max=0.5, unit="m", doc="how far a layout root may lie from the head surface")
    fit_to_head = Param(
        False, doc="retarget a layout made for another head: scale it to this head, roots onto the surface"
    )
    collide_head = Param(True, doc="the locks stay outside the head mesh (a signed distance grid of it)")
    collider_cell = Param(
        DEFAULT_CELL, min=0.001, max=0.05, unit="m", scale="log", doc="grid spacing of the head collider"
    )
    colliders = Param(
        [],
        kind="list",
        doc='extra solids, head space: {"kind": "sphere", "center": [x,y,z], "radius": r} or '
        '{"kind": "capsule", "a": [..], "b": [..], "radius": r}',
    )
    model = Out(HairModel, doc="the hair model, head space")

    def fingerprint(self, params: dict, ctx) -> dict:
        path = params.get("layout", "builtin:default")
        if path in BUILTIN_LAYOUTS:
            f = LAYOUTS / BUILTIN_LAYOUTS[path]
            return {"builtin": path, "size": f.stat().st_size if f.is_file() else None}
        return ctx.file_fingerprint(path)

    def compute(
        self,
        head: HeadMesh,
        *,
        layout: str,
        links: int,
        density: float,
        lock_radius: float,
        stiffness: float,
        stiffness_tip_ratio: float,
        damping: float,
        boundary_stiffness: float,
        boundary_damping: float,
        thickness_scale: float,
        root_tolerance: float,
        collide_head: bool = True,
        collider_cell: float = DEFAULT_CELL,
        colliders: list | None = None,
        fit_to_head: bool = False,
        ctx=None,
    ) -> dict:
        if ctx is None:
            from hairgraph import EvalContext

            ctx = EvalContext("hair.build_strands")
        n_links = int(links)
        verts = np.asarray(head.vertices, dtype=np.float64)
        faces = np.asarray(head.faces, dtype=np.int64)
        if len(verts) == 0 or len(faces) == 0:
            raise NodeInputError(f"head {head.name!r}: the mesh is empty")
        specs, label, note = load_layout(layout, ctx, verts, faces)
        k_n = len(specs)

        ctx.progress(0.1, "head collider")
        # The head's grid is built when the locks collide with it, or to push a
        # retargeted layout out of it (then dropped again if collide_head is off).
        solids = build_colliders(
            verts, faces, colliders or [], head=bool(collide_head or fit_to_head), cell=float(collider_cell)
        )
        if fit_to_head:
            head_only = Colliders(solids.sdf, solids.sdf_origin, solids.sdf_cell, np.zeros((0, 7)), ())
            specs, inside, _ = retarget(specs, verts, faces, head_only, note)
            if not collide_head:
                solids = Colliders(np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0, solids.capsules, solids.names)
            if inside:
                raise _placement_error(
                    label,
                    head.name,
                    [(lid, f"{d * 1000:.1f} mm inside the head after fit_to_head") for lid, d in inside],
                    "move those locks' control points out of the head (or style the layout on a head "
                    "closer to this one)",
                )
        roots_in = np.stack([s.root for s in specs])
        roots, dist, face, bary = closest_points(verts, faces, roots_in)
        far = np.flatnonzero(dist > root_tolerance)
        if not fit_to_head and len(far):
            far = far[np.argsort(-dist[far])]
            need = math.ceil(float(dist[far[0]]) * 1000 + 0.05)
            raise _placement_error(
                label,
                head.name,
                [(specs[i].id, f"'root' is {dist[i] * 1000:.1f} mm from the head surface") for i in far],
                f"at most {root_tolerance * 1000:.1f} mm is allowed: set fit_to_head, or root_tolerance >= {need} mm",
            )
        normals = smooth_normals_at(verts, faces, face, bary)

        # Dense centerlines (the projected root replaces the first control point),
        # padded to one length so the walk runs over every lock at once.
        per_lock = max(64 * n_links, 512)
        dense_c, n_valid = [], []
        on_root = [s.id for s, r in zip(specs, roots) if np.linalg.norm(s.centerline[1] - r) < 1e-6]
        if on_root:
            raise _placement_error(
                label,
                head.name,
                [(lid, "the second centerline point is on the root") for lid in on_root],
                "move the second 'centerline' point off the root",
            )
        for s, r in zip(specs, roots):
            ctrl = np.concatenate([r[None], s.centerline[1:]], axis=0)
            per_seg = -(-per_lock // (len(ctrl) - 1))
            dense_c.append(catmull_rom_dense(ctrl, per_seg))
            n_valid.append(len(dense_c[-1]))
        m_n = max(n_valid) + 1
        padded = np.zeros((k_n, m_n, 3))
        for i, dc in enumerate(dense_c):
            padded[i, : len(dc)] = dc
        n_valid = np.asarray(n_valid, dtype=np.int64)
        ctx.progress(0.3, "resampling centerlines")
        points, s_arc = equal_chord_walk(padded, n_valid, n_links)
        lengths = np.linalg.norm(np.diff(points, axis=1), axis=2)
        totals = np.array([arc_length_table(dc)[-1] for dc in dense_c])
        miss = np.linalg.norm(points[:, -1] - np.stack([dc[-1] for dc in dense_c]), axis=1)
        for i in np.flatnonzero(miss > 1e-6 * totals):
            # Only a centerline that folds back close to itself can do this (the walk
            # jumps across the fold): the lock is kept, a little short or long.
            ctx.warn(f"{label}: lock {specs[i].id!r}: the tip misses the spline end by {miss[i] * 1000:.2f} mm")
        frac = np.clip(s_arc / totals[:, None], 0.0, 1.0)

        # Boundary lines at the same normalised arc-length positions as the centerline.
        bounds = np.empty((k_n, n_links + 1, 2, 3))
        for i, s in enumerate(specs):
            for side, ctrl in enumerate((s.left, s.right)):
                per_seg = -(-per_lock // (len(ctrl) - 1))
                bounds[i, :, side] = sample_at_fraction(catmull_rom_dense(ctrl, per_seg), frac[i])

        ctx.progress(0.7, "link frames")
        hint = points[:, -1] - points[:, 0]
        frames = link_frames(points, normals, hint)
        quats = Rotation.from_matrix(frames.reshape(-1, 3, 3)).as_quat().reshape(k_n, n_links, 4)
        fidx = np.minimum(np.arange(n_links + 1), n_links - 1)
        rel = bounds - points[:, :, None, :]  # (K, L+1, 2, 3) head space
        # Local coordinates: R^T v, with R's columns the frame axes.
        offsets = np.einsum("kjab,kjsa->kjsb", frames[:, fidx], rel)

        masses = density * lengths
        ixx = masses * (3.0 * lock_radius**2 + lengths**2) / 12.0  # solid cylinder about its COM
        iyy = 0.5 * masses * lock_radius**2  # twist about the link axis
        inertias = np.stack([ixx, iyy, ixx], axis=2)
        profile = stiffness_tip_ratio ** (np.arange(n_links) / max(n_links - 1, 1))
        k_joint = np.broadcast_to(stiffness * profile, (k_n, n_links)).copy()
        c_joint = np.broadcast_to(damping * profile, (k_n, n_links)).copy()
        thickness = np.array([s.thickness for s in specs]) * thickness_scale

        if not (np.isfinite(points).all() and np.isfinite(quats).all() and np.isfinite(offsets).all()):
            raise NodeInputError(f"{label}: the layout gives a degenerate lock (non-finite geometry)")
        clear = clearance(solids, points, thickness)
        ctx.progress(1.0)
        return {
            "model": HairModel(
                lock_ids=tuple(s.id for s in specs),
                groups=tuple(s.group for s in specs),
                rest_points=points,
                link_rotations=quats,
                link_lengths=lengths,
                masses=masses,
                inertias=inertias,
                stiffness=k_joint,
                damping=c_joint,
                boundary_offsets=offsets,
                boundary_stiffness=float(boundary_stiffness),
                boundary_damping=float(boundary_damping),
                root_normals=normals,
                thickness=thickness,
                colliders=solids,
                clearance=clear,
            )
        }
