"""Point queries against a head mesh: closest points and normals by trimesh, inside by winding numbers.

This module owns the geometric questions the hair model asks of a head: where is the closest
surface point to a lock root (trimesh's rtree of triangles and its closest point on a
triangle) and the smooth normal there (trimesh's vertex normals, interpolated by the
point's barycentric coordinates), and is a point inside the head (generalised winding numbers, a
vectorised brute force: heads are a few thousand triangles and the queries a test's few
hundred points). Callers pass plain (vertices, faces) arrays; the trimesh object, its face
normals, vertex normals and triangle tree are built once per distinct mesh and reused by
the queries that follow (a retarget asks the same head a dozen times).
"""

from __future__ import annotations

import hashlib

import numpy as np
import trimesh

__all__ = ["closest_points", "face_normals", "vertex_normals", "winding_numbers", "smooth_normals_at"]

_CHUNK = 1_000_000  # points x triangles per block: bounds the temporaries to ~10 x 8 MB
_MESHES: dict = {}  # content digest -> trimesh.Trimesh, the few heads of a session
_MAX_MESHES = 8


def _mesh(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    """The trimesh of (V, 3) float64 vertices and (T, 3) int64 faces, cached by content (a copy:
    the caller's arrays may change afterwards)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = hashlib.blake2b(v.tobytes() + b"|" + f.tobytes() + repr((v.shape, f.shape)).encode(), digest_size=16).digest()
    mesh = _MESHES.get(key)
    if mesh is None:
        if len(_MESHES) >= _MAX_MESHES:
            _MESHES.pop(next(iter(_MESHES)))
        mesh = _MESHES[key] = trimesh.Trimesh(vertices=v.copy(), faces=f.copy(), process=False, validate=False)
    return mesh


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals and face areas (trimesh's ``face_normals`` and ``area_faces``).

    vertices: (V, 3) float64; faces: (T, 3) int64, counter-clockwise seen from outside
    returns: normals (T, 3) float64 (zero for degenerate faces), areas (T,) float64
    """
    mesh = _mesh(vertices, faces)
    return np.array(mesh.face_normals, dtype=np.float64), np.array(mesh.area_faces, dtype=np.float64)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals, each face's normal weighted by its angle at the vertex (trimesh's).

    vertices: (V, 3) float64; faces: (T, 3) int64
    returns: (V, 3) float64 (zero for a vertex used by no face)
    """
    return np.array(_mesh(vertices, faces).vertex_normals, dtype=np.float64)


def closest_points(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The closest point on a triangle mesh to each query point.

    trimesh finds each point's candidate triangles (``proximity.nearby_faces``: the rtree of
    triangle boxes within the nearest vertex's distance) and the closest point on each
    (``triangles.closest_point``); the nearest candidate is picked here. (trimesh's own
    ``proximity.closest_point`` treats candidates whose squared distances differ by less than
    its absolute ``tol.merge``, 1e-8 m^2, as ties and picks the one facing the point: at head
    scale, where distances are millimetres, that can be a triangle micrometres farther.)

    vertices: (V, 3) float64; faces: (T, 3) int64; points: (P, 3) float64
    returns: closest (P, 3) float64, distance (P,) float64, face (P,) int64 (the
        triangle holding the closest point; of exact ties the lowest index), barycentric
        (P, 3) float64 in that triangle
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3))
    mesh = _mesh(vertices, faces)
    cands = trimesh.proximity.nearby_faces(mesh, points)
    counts = np.array([len(c) for c in cands])
    tri_id = np.concatenate(cands).astype(np.int64)
    owner = np.repeat(np.arange(len(points)), counts)
    triangles = mesh.triangles.view(np.ndarray)
    on_tri = trimesh.triangles.closest_point(triangles[tri_id], points[owner])
    d2 = ((on_tri - points[owner]) ** 2).sum(axis=1)
    # per query point, the nearest candidate (then the lowest triangle index)
    order = np.lexsort((tri_id, d2, owner))
    best = order[np.concatenate([[0], np.cumsum(counts)[:-1]])]
    face = tri_id[best]
    closest = on_tri[best]
    bary = trimesh.triangles.points_to_barycentric(triangles[face], closest)
    return closest, np.sqrt(d2[best]), face, np.asarray(bary, np.float64)


def smooth_normals_at(vertices: np.ndarray, faces: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Interpolated vertex normals at surface points given by face and barycentrics.

    face: (P,) int64; bary: (P, 3) float64
    returns: (P, 3) float64 unit normals (the face normal where vertex normals cancel)
    """
    mesh = _mesh(vertices, faces)
    vn = np.asarray(mesh.vertex_normals, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = (vn[faces[face]] * bary[:, :, None]).sum(axis=1)
    length = np.linalg.norm(n, axis=1)
    fn = np.asarray(mesh.face_normals, dtype=np.float64)[face]
    return np.where(length[:, None] > 1e-9, n / np.where(length > 1e-9, length, 1.0)[:, None], fn)


def winding_numbers(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Generalised winding number of a closed mesh at each point (Jacobson et al. 2013).

    About 1 inside a watertight, outward-wound mesh, about 0 outside; robust to small
    holes. Solid angles by Van Oosterom and Strackee's formula.

    points: (P, 3) float64
    returns: (P,) float64
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(vertices, dtype=np.float64)[faces]
    out = np.empty(len(points))
    step = max(1, _CHUNK // max(len(tri), 1))
    for lo in range(0, len(points), step):
        p = points[lo : lo + step, None, :]
        a, b, c = tri[:, 0] - p, tri[:, 1] - p, tri[:, 2] - p
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = (a * np.cross(b, c)).sum(-1)
        den = la * lb * lc + (a * b).sum(-1) * lc + (a * c).sum(-1) * lb + (b * c).sum(-1) * la
        out[lo : lo + step] = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
    return out
