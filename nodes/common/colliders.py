"""The solids hair stays outside of: building them, and keeping a polyline out of them.

This module owns the geometry of contact that is not the dynamics: the head collider
built from a head mesh (its signed distance sampled on a grid, by libigl's fast winding
number, so meshes that are not watertight still have an inside), the user colliders
(spheres and capsules with a radius, as VRM spring bones declare them) parsed from node
parameters, each lock point's clearance (the lock's thickness, less where the styled
shape itself rests closer), and ``keep_outside``: the length-preserving projection that
moves a centerline's points out of the colliders, root to tip, used where poses are made
without the simulation (the deform, the transition's blends and in-betweens). The
simulation's own contact forces live with the integrators in ``nodes/sim``.

Why a grid and not fitted spheres: a grid follows any head (ears, a chin, a bun) to a
fraction of its cell, its cost per query is eight reads whatever the mesh, and the same
trilinear formula runs in numpy and in the OpenCL kernel. Measured on the built-in head
(4 mm cells), over the band a lock can reach: a median error of 0.02 mm against the exact
mesh distance, about a millimetre at worst at sharp features (``tests/nodes/common/test_colliders.py``).
"""

from __future__ import annotations

import math

import numpy as np

from hairgraph.errors import NodeInputError
from hairgraph.types import Colliders

MAX_GRID_NODES = 128**3
STRIDE = 4  # coarse grid of the head's distance, every STRIDE-th node
NEAR = 0.02  # m from the surface: exact distances there (contact reaches a few mm)
DEFAULT_CELL = 0.004  # m
DEFAULT_PAD = 0.03  # m past the mesh's box: more than any lock's clearance
# Poses made without the simulation (the deform's key poses, blends, in-betweens) keep a
# centerline at least this far outside (or as far as the style itself rests, if closer),
# not the lock's whole thickness: drawn hair lies on the skin, its ribbon partly over it,
# and a full-thickness gap would pull key poses off strokes drawn along the scalp.
POSE_CLEARANCE = 0.001  # m


def no_colliders() -> Colliders:
    return Colliders(np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0, np.zeros((0, 7)), ())


def closed_parts(vertices: np.ndarray, faces: np.ndarray) -> list[np.ndarray]:
    """The mesh's faces by connected part when every part is closed (each edge shared
    by exactly two of its faces), else all the faces as one part.

    vertices: (V, 3) float64; faces: (T, 3) int64; returns a list of (T_i, 3) int64
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(faces))
    if labels.max(initial=0) == 0:
        return [faces]
    parts = [faces[labels == k] for k in range(int(labels.max()) + 1)]
    for pf in parts:
        edges = np.sort(np.concatenate([pf[:, [0, 1]], pf[:, [1, 2]], pf[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        if not np.all(counts == 2):
            return [faces]
    return parts


def head_sdf(vertices: np.ndarray, faces: np.ndarray, *, cell: float = DEFAULT_CELL, pad: float = DEFAULT_PAD):
    """The head mesh's signed distance on a grid.

    vertices: (V, 3) float64, head space; faces: (T, 3) int64
    returns: grid (NX, NY, NZ) float32 (negative inside), origin (3,) float64, cell float
    """
    import igl

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    lo, hi = v.min(axis=0) - pad, v.max(axis=0) + pad
    n = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64) + 1, 2)
    if int(np.prod(n)) > MAX_GRID_NODES:  # a huge head: coarser cells, same box
        cell = float(cell * (np.prod(n) / MAX_GRID_NODES) ** (1.0 / 3.0)) * 1.01
        n = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64) + 1, 2)
    from scipy.ndimage import map_coordinates

    parts = closed_parts(v, f)

    def exact(points):
        # A union of closed parts (the built-in heads' neck, a user's separate ears): the
        # least of the parts' own signed distances, exact outside the solid, where the
        # hair is; one winding number over all the faces would instead measure inside
        # points to the surfaces hidden where the parts overlap. Open pieces keep the
        # whole mesh's winding number, which gives an open mesh an inside.
        return np.min(
            [
                igl.signed_distance(points, v, pf, sign_type=igl.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER)[0]
                for pf in parts
            ],
            axis=0,
        )

    shape = tuple(int(x) for x in n)
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    # Exact distances are needed only near the surface, where contact and the trilinear
    # neighbours of a contact reach: every STRIDE-th node first, interpolated (a distance
    # is 1-Lipschitz, so the estimate is off by at most half a coarse cell's diagonal),
    # then the exact distance wherever the estimate could be within NEAR of the surface.
    coarse_idx = [np.unique(np.append(np.arange(0, k, STRIDE), k - 1)) for k in shape]
    cg = np.stack(np.meshgrid(*coarse_idx, indexing="ij"), axis=-1).reshape(-1, 3)
    coarse = exact(lo + cell * cg).reshape(tuple(len(c) for c in coarse_idx))
    frac = [np.interp(np.arange(k), c, np.arange(len(c))) for k, c in zip(shape, coarse_idx)]
    est = map_coordinates(coarse, [frac[i][idx[:, i]] for i in range(3)], order=1)
    near = np.abs(est) < NEAR + 0.5 * np.sqrt(3.0) * STRIDE * cell
    dist = est
    dist[near] = exact(lo + cell * idx[near])
    return np.asarray(dist, np.float32).reshape(shape), lo, float(cell)


def _vec3(value, where: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64) if isinstance(value, (list, tuple)) else None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise NodeInputError(f"{where}: expected 3 finite numbers, got {value!r}")
    return a


def parse_user_colliders(spec, where: str = "colliders") -> tuple[np.ndarray, tuple]:
    """User colliders from a node parameter.

    spec: a list of {"kind": "sphere", "center": [x, y, z], "radius": r} or
        {"kind": "capsule", "a": [x, y, z], "b": [x, y, z], "radius": r}, head space,
        metres, each with an optional "name"
    returns: capsules (C, 7) float64 and C names; NodeInputError naming the entry otherwise
    """
    if not isinstance(spec, list):
        raise NodeInputError(f"{where}: expected a list of sphere/capsule colliders, got {type(spec).__name__}")
    rows, names = [], []
    for i, c in enumerate(spec):
        at = f"{where}[{i}]"
        if not isinstance(c, dict):
            raise NodeInputError(f"{at}: expected an object with kind, radius and centre or ends")
        kind = c.get("kind")
        if kind == "sphere":
            a = b = _vec3(c.get("center"), f"{at}.center")
        elif kind == "capsule":
            a, b = _vec3(c.get("a"), f"{at}.a"), _vec3(c.get("b"), f"{at}.b")
        else:
            raise NodeInputError(f"{at}.kind: expected 'sphere' or 'capsule', got {kind!r}")
        r = c.get("radius")
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0:
            raise NodeInputError(f"{at}.radius: expected a positive number of metres, got {r!r}")
        rows.append(np.concatenate([a, b, [float(r)]]))
        names.append(str(c.get("name", f"{kind}_{i}")))
    return (np.stack(rows) if rows else np.zeros((0, 7))), tuple(names)


def build_colliders(vertices, faces, user_spec, *, head: bool, cell: float = DEFAULT_CELL) -> Colliders:
    """The head collider (``head``: from the mesh) and the user colliders together."""
    caps, names = parse_user_colliders(user_spec)
    if head:
        grid, origin, cell = head_sdf(vertices, faces, cell=cell)
    else:
        grid, origin = np.zeros((0, 0, 0), np.float32), np.zeros(3)
    return Colliders(grid, np.asarray(origin, np.float64), float(cell), caps, names)


def clearance(colliders: Colliders, rest_points: np.ndarray, thickness: np.ndarray) -> np.ndarray:
    """How far outside the colliders each point must stay.

    rest_points: (K, P, 3) float64, head space; thickness: (K,) float64
    returns: (K, P) float64, min(thickness, the rest pose's own distance)
    """
    d = colliders.distance(rest_points)
    return np.minimum(np.asarray(thickness, np.float64)[:, None], d)


ROOT_LINK_DIP = -0.001  # m: the first link's end may dip this far into the scalp


def pose_clearance(clear: np.ndarray) -> np.ndarray:
    """The clearance poses made without the simulation keep (see POSE_CLEARANCE).

    clear: (..., P) float64 -> (..., P) float64. The first link grows out of the skin: its
    end (point 1) may dip up to a millimetre into the scalp, so a stroke leaving the root
    along the scalp is still followed (the root itself never moves).
    """
    out = np.minimum(np.asarray(clear, np.float64), POSE_CLEARANCE)
    out[..., 1] = np.minimum(out[..., 1], ROOT_LINK_DIP)
    return out


def push_onto_sphere(
    p: np.ndarray, parent: np.ndarray, length: np.ndarray, colliders: Colliders, clear: np.ndarray, *, iterations=12
) -> np.ndarray:
    """Points kept on their spheres |x - parent| = length, moved out of the colliders.

    p, parent: (B, 3) float64, head space; length, clear: (B,) float64 -> (B, 3) float64.
    Each round pushes a point that is closer than its clearance out along the normal and
    along the surface (a segment aimed straight into the head would otherwise be pushed
    back along itself, then put back on its sphere where it was), then back onto its
    sphere; the rounds converge as long as the segment is longer than the clearance it
    must gain. A point is done, and left as it is, from the first round it needs no
    more than 0.1 um: each point's rounds are its own, so it moves the same bits
    whatever other points are pushed with it (a shot in two halves, key frames fitted
    together).
    """
    p = np.array(p, dtype=np.float64)
    parent = np.asarray(parent, np.float64)
    length = np.broadcast_to(np.asarray(length, np.float64), p.shape[:1])
    clear = np.broadcast_to(np.asarray(clear, np.float64), p.shape[:1])
    act = np.arange(len(p))  # the points still being pushed
    for _ in range(iterations):
        dd, nn = colliders.signed_distance(p[act])
        need = np.maximum(clear[act] - dd, 0.0)
        go = need > 1e-7
        if not go.any():
            break
        act, need, nn = act[go], need[go], nn[go]
        q, base, ln = p[act], parent[act], length[act]
        v = q - base
        tang = v - (v * nn).sum(-1, keepdims=True) * nn
        tn = np.linalg.norm(tang, axis=-1, keepdims=True)
        side = np.cross(nn, np.where(np.abs(nn[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]]))
        tang = np.where(
            tn > 0.05 * ln[:, None],
            tang / np.maximum(tn, 1e-300),
            side / np.linalg.norm(side, axis=-1, keepdims=True),
        )
        q = q + need[:, None] * (nn + tang)
        v = q - base
        p[act] = base + v * (ln / np.maximum(np.linalg.norm(v, axis=-1), 1e-300))[:, None]
    return p


def keep_outside(
    points: np.ndarray, colliders: Colliders, clear: np.ndarray, *, iterations: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """Move centerline points out of the colliders, every segment's length kept exactly.

    points: (..., P, 3) float64, head space, root first (the root never moves)
    clear: (..., P) float64 (broadcast), metres each point must stay outside
    returns: points (..., P, 3) float64, and moved (..., P) bool

    Root to tip: each point is placed at its parent plus the segment's own direction
    (so the rest of the lock follows a pushed point rigidly, its shape kept); a point
    closer than its clearance goes through ``push_onto_sphere``. Points that need no push
    are returned bit for bit.
    """
    pts = np.asarray(points, dtype=np.float64)
    shape = pts.shape
    flat = pts.reshape(-1, shape[-2], 3)
    cl = np.broadcast_to(np.asarray(clear, np.float64), shape[:-1]).reshape(-1, shape[-2])
    out = flat.copy()
    moved = np.zeros(flat.shape[:2], bool)
    seg = np.diff(flat, axis=1)
    length = np.linalg.norm(seg, axis=-1)
    shift = np.zeros((flat.shape[0], 3))  # how far the parent moved: the rest rides along
    for j in range(1, shape[-2]):
        cand = flat[:, j] + shift
        d = colliders.distance(cand)
        bad = d < cl[:, j] - 1e-9
        if np.any(bad):
            idx = np.flatnonzero(bad)
            cand[idx] = push_onto_sphere(
                cand[idx], out[idx, j - 1], length[idx, j - 1], colliders, cl[idx, j], iterations=iterations
            )
            moved[idx, j] = True
        out[:, j] = cand
        shift = cand - flat[:, j]
    return out.reshape(shape), moved.reshape(shape[:-1])


def keep_poses_outside(pts, bnd, head, colliders, clear):
    """``keep_outside`` for world-space poses.

    pts: (..., P, 3) float64 world; bnd: (..., P, 2, 3) float64; head: (..., 4, 4) float64
    head poses (head space -> world); clear: (..., P) float64 (broadcast)
    returns: points, boundary; each boundary point moves with its centerline point
    """
    R, t = head[..., None, :3, :3], head[..., None, :3, 3]
    local = np.einsum("...pji,...pj->...pi", R, pts - t)
    pushed, moved = keep_outside(local, colliders, clear)
    if not np.any(moved):
        return pts, bnd
    world = np.einsum("...pij,...pj->...pi", R, pushed) + t
    return world, bnd + (world - pts)[..., None, :]


def inside_fraction(points: np.ndarray, colliders: Colliders, depth: float = 1e-3, skip: int = 2) -> float:
    """The fraction of centerline points (past the first ``skip``) more than ``depth``
    inside the colliders. points: (..., P, 3) float64, head space."""
    d = colliders.distance(np.asarray(points, np.float64)[..., skip:, :])
    return float(np.mean(d < -depth)) if d.size else 0.0
