"""Retargeting a lock layout made for another head onto this one (``fit_to_head``).

This module owns moving a layout's locks onto a head they were not styled on, in four
steps, each kept simple:

1. **Scale and place.** The layout is scaled uniformly by s and moved by t. When its
   ``head`` note names a built-in head, that head is the layout's own: s is the ratio of
   the two heads' bounding-box heights (y extent) and t puts the boxes' centres on each
   other (exact for a scaled, moved copy of that head). Otherwise (another tool's
   curves, a layout without a note) the roots are fitted to the surface: starting from
   the roots' box with its top on the head box's top and its width at 90 % of the
   head's (the roots of a hairstyle span about the scalp's width), s and t are solved
   by least squares against the roots' closest head points and normals, until they
   settle (a point-to-plane ICP for a similarity without rotation, at most 30 rounds).
   Fewer than 4 roots, or roots all in one vertical line, keep the layout's size and
   place (nothing to fit a size to).
2. **Roots onto the surface.** Each placed root moves to its nearest head point; the
   lock (centerline and boundary lines) is translated with it.
3. **Keep the angle at the root.** Where the layout's own head is known, the lock is
   turned about its root by the smallest rotation taking the old head's normal at the
   root to the new head's: the first segment then leaves the scalp at the angle it was
   styled at, and the whole lock keeps its shape (a rigid turn, not a re-bend). Without
   the old head there is no old normal to compare with, and the lock is only moved.
4. **Out of the head.** The centerline is resampled at about 4 mm (the boundary lines
   at the same arc-length fractions) and ``keep_outside`` pushes points that would
   enter the head out along its signed distance gradient, every segment's length kept,
   to the clearance poses made without the simulation keep (``pose_clearance``: 1 mm,
   the thickness where less); a boundary point moves with its centerline point.

Lock thickness scales with the layout (s). A lock still more than 1 mm inside after
the push is returned as a problem, by id with its depth.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hairgraph.types import Colliders

from ..common.colliders import keep_outside, pose_clearance
from ..common.layouts import LockSpec
from ..common.surface_queries import closest_points, smooth_normals_at
from ._catmull_rom import arc_length_table, catmull_rom_dense, sample_at_fraction

RESAMPLE_STEP = 0.004  # m between resampled centerline points
ICP_ROUNDS = 30
INSIDE_LIMIT = 0.001  # m: deeper than this after the push, the lock cannot be placed


def builtin_head_vertices(note: str | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(V, 3) float64 vertices and (T, 3) int64 faces of the built-in head ``note`` names.

    The head part only: a built-in's neck is left out, so the note rule compares the
    heads' own heights (a neck would make the built-in head look twice as tall).
    """
    from ..mesh.load_head import BUILTIN_HEADS, builtin_head_part

    if note not in BUILTIN_HEADS:
        return None
    return builtin_head_part(note)


def _top_part(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) bool: the vertices of the connected part holding the topmost vertex."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(vertices)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    _, labels = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    return labels == labels[int(np.argmax(vertices[:, 1]))]


def fit_similarity(roots: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray]:
    """Scale s and translation t (3,) putting s * roots + t onto the head surface.

    roots: (K, 3) float64; vertices: (V, 3) float64; faces: (T, 3) int64
    """
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    r_lo, r_hi = roots.min(axis=0), roots.max(axis=0)
    width = float(max(r_hi[0] - r_lo[0], r_hi[2] - r_lo[2]))
    if len(roots) < 4 or width < 0.01 * float(np.ptp(vertices, axis=0).max()):
        # Too few roots, or all in a line front to back and side to side: nothing to
        # fit a size to; the layout keeps its size and place (roots are snapped only).
        return 1.0, np.zeros(3)
    s = 0.9 * float(hi[0] - lo[0]) / width
    top_r = np.array([0.5 * (r_lo[0] + r_hi[0]), r_hi[1], 0.5 * (r_lo[2] + r_hi[2])])
    top_h = np.array([0.5 * (lo[0] + hi[0]), hi[1], 0.5 * (lo[2] + hi[2])])
    t = top_h - s * top_r
    if len(roots) < 2:
        return s, t
    for _ in range(ICP_ROUNDS):
        # Point-to-plane: each root may slide along the surface, only its distance along
        # the normal counts, so (s, t) is one linear least-squares solve per round and
        # converges in a few rounds (point-to-point creeps along a round scalp).
        q, _, face, bary = closest_points(vertices, faces, s * roots + t)
        n = smooth_normals_at(vertices, faces, face, bary)
        a = np.column_stack([(n * roots).sum(axis=1), n])
        b = (n * q).sum(axis=1)
        x, _, rank, _ = np.linalg.lstsq(a, b, rcond=None)
        if rank < 4 or not (np.isfinite(x).all() and x[0] > 0):
            break
        done = abs(x[0] - s) < 1e-9 * s and np.linalg.norm(x[1:] - t) < 1e-10
        s, t = float(x[0]), x[1:]
        if done:
            break
    return s, t


def _rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 3, 3) float64 smallest rotations taking unit vectors a (K, 3) to b (K, 3)."""
    v = np.cross(a, b)
    c = (a * b).sum(axis=1)
    vx = np.zeros((len(a), 3, 3))
    vx[:, 0, 1], vx[:, 0, 2], vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    vx[:, 1, 0], vx[:, 2, 0], vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    # Rodrigues with 1 / (1 + c); opposite normals (c = -1) cannot happen on a head
    # fitted this way, and are left unturned.
    k = np.where(c > -0.999, 1.0 / np.maximum(1.0 + c, 1e-3), 0.0)
    r = np.eye(3)[None] + vx + (vx @ vx) * k[:, None, None]
    r[c <= -0.999] = np.eye(3)
    return r


def retarget(
    specs: list[LockSpec], vertices: np.ndarray, faces: np.ndarray, head_solid: Colliders, note: str | None
) -> tuple[list[LockSpec], list[tuple[str, float]], dict]:
    """The layout's locks moved onto this head (the module docstring's four steps).

    vertices: (V, 3) float64; faces: (T, 3) int64, the target head; head_solid: its
    signed distance collider; note: the layout's ``head`` note (or None)
    returns: the moved locks, the problems [(lock id, metres inside the head)], and
        {"scale": s, "offset": t (3,), "rule": "note" | "fit"}
    """
    roots = np.stack([s.root for s in specs])
    ref = builtin_head_vertices(note)
    if ref is not None:
        rv, rf = ref
        # Measured on the part the hair grows on (the connected part holding the topmost
        # vertex), as the built-in's is without its neck: a neck or shoulders modelled as
        # parts of their own (the built-ins', or a user's) do not count.
        hv = vertices[_top_part(vertices, faces)]
        scale = float(np.ptp(hv[:, 1]) / max(np.ptp(rv[:, 1]), 1e-12))
        centre = 0.5 * (hv.min(axis=0) + hv.max(axis=0))
        offset = centre - scale * 0.5 * (rv.min(axis=0) + rv.max(axis=0))
        rule = "note"
    else:
        scale, offset = fit_similarity(roots, vertices, faces)
        rule = "fit"
    placed = scale * roots + offset
    new_roots, _, face, bary = closest_points(vertices, faces, placed)
    n_new = smooth_normals_at(vertices, faces, face, bary)
    if ref is not None:
        _, _, rface, rbary = closest_points(rv, rf, roots)
        turn = _rotation(smooth_normals_at(rv, rf, rface, rbary), n_new)
    else:
        turn = np.broadcast_to(np.eye(3), (len(specs), 3, 3))

    out: list[LockSpec] = []
    cents, sides, counts = [], [], []
    for i, s in enumerate(specs):

        def move(p: np.ndarray, i: int = i) -> np.ndarray:
            return new_roots[i] + (scale * p + offset - placed[i]) @ turn[i].T

        centre_ctrl = np.concatenate([roots[i][None], s.centerline[1:]], axis=0)
        dense = catmull_rom_dense(move(centre_ctrl), 64)
        length = arc_length_table(dense)[-1]
        n = int(np.clip(np.ceil(length / RESAMPLE_STEP), 8, 128)) + 1
        frac = np.linspace(0.0, 1.0, n)
        cents.append(sample_at_fraction(dense, frac))
        sides.append([sample_at_fraction(catmull_rom_dense(move(b), 64), frac) for b in (s.left, s.right)])
        counts.append(n)
    thickness = np.array([s.thickness for s in specs]) * scale
    problems: list[tuple[str, float]] = []
    for i, s in enumerate(specs):
        c = cents[i]
        clear = pose_clearance(np.full((1, len(c)), thickness[i]))
        pushed, _ = keep_outside(c[None], head_solid, clear)
        pushed = pushed[0]
        shift = pushed - c
        depth = head_solid.distance(pushed[2:])
        worst = float(-depth.min()) if len(depth) else 0.0
        if worst > INSIDE_LIMIT:
            problems.append((s.id, worst))
        left, right = (b + shift for b in sides[i])
        out.append(
            replace(
                s, root=new_roots[i].copy(), centerline=pushed, left=left, right=right, thickness=float(thickness[i])
            )
        )
    return out, problems, {"scale": scale, "offset": offset, "rule": rule}
