"""Point queries against a head mesh, in plain numpy: closest points, normals, inside.

This module owns the geometric questions the hair model asks of a head: where is the
closest surface point to a lock root (and the smooth normal there), and is a point
inside the head. trimesh answers both only with the optional ``rtree`` package, which
hairgraph does not depend on; heads are small (a few thousand triangles) and the
queries few (one per lock root, or a test's few hundred points), so a vectorised
brute force over every triangle is fast enough and has no dependency.
"""

from __future__ import annotations

import numpy as np

__all__ = ["closest_points", "face_normals", "vertex_normals", "winding_numbers", "smooth_normals_at"]

_CHUNK = 1_000_000  # points x triangles per block: bounds the temporaries to ~10 x 8 MB


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals and face areas.

    vertices: (V, 3) float64; faces: (T, 3) int64, counter-clockwise seen from outside
    returns: normals (T, 3) float64 (zero for degenerate faces), areas (T,) float64
    """
    tri = vertices[faces]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cr, axis=1)
    safe = np.where(norm > 0, norm, 1.0)
    return cr / safe[:, None] * (norm > 0)[:, None], 0.5 * norm


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    returns: (V, 3) float64 (zero for a vertex used by no face)
    """
    fn, area = face_normals(vertices, faces)
    acc = np.zeros_like(vertices, dtype=np.float64)
    w = fn * area[:, None]
    for k in range(3):
        np.add.at(acc, faces[:, k], w)
    n = np.linalg.norm(acc, axis=1)
    return acc / np.where(n > 0, n, 1.0)[:, None]


def closest_points(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The closest point on a triangle mesh to each query point (Ericson's regions).

    vertices: (V, 3) float64; faces: (T, 3) int64; points: (P, 3) float64
    returns: closest (P, 3) float64, distance (P,) float64, face (P,) int64 (the
        triangle holding the closest point), barycentric (P, 3) float64 in that triangle
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(vertices, dtype=np.float64)[faces]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n_p, n_t = len(points), len(tri)
    out_pt = np.empty((n_p, 3))
    out_d = np.empty(n_p)
    out_f = np.empty(n_p, dtype=np.int64)
    out_bc = np.empty((n_p, 3))
    step = max(1, _CHUNK // max(n_t, 1))
    ab, ac = b - a, c - a
    for lo in range(0, n_p, step):
        p = points[lo : lo + step, None, :]  # (p, 1, 3) against (T, 3)
        ap, bp, cp = p - a, p - b, p - c
        d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
        d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
        d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        with np.errstate(divide="ignore", invalid="ignore"):
            denom = va + vb + vc
            v = np.where(denom != 0, vb / denom, 0.0)
            w = np.where(denom != 0, vc / denom, 0.0)
            # Overwrite the interior answer region by region, in the reverse order of
            # Ericson's tests, so the first test that holds wins.
            m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)  # edge BC
            t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            v, w = np.where(m, 1 - t, v), np.where(m, t, w)
            m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge AC
            t = d2 / (d2 - d6)
            v, w = np.where(m, 0.0, v), np.where(m, t, w)
            m = (d6 >= 0) & (d5 <= d6)  # vertex C
            v, w = np.where(m, 0.0, v), np.where(m, 1.0, w)
            m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge AB
            t = d1 / (d1 - d3)
            v, w = np.where(m, t, v), np.where(m, 0.0, w)
            m = (d3 >= 0) & (d4 <= d3)  # vertex B
            v, w = np.where(m, 1.0, v), np.where(m, 0.0, w)
            m = (d1 <= 0) & (d2 <= 0)  # vertex A
            v, w = np.where(m, 0.0, v), np.where(m, 0.0, w)
        v, w = np.nan_to_num(v), np.nan_to_num(w)
        q = a + v[..., None] * ab + w[..., None] * ac  # (p, T, 3)
        d2sum = ((q - p) ** 2).sum(-1)
        best = np.argmin(d2sum, axis=1)
        rows = np.arange(len(best))
        out_pt[lo : lo + step] = q[rows, best]
        out_d[lo : lo + step] = np.sqrt(d2sum[rows, best])
        out_f[lo : lo + step] = best
        vv, ww = v[rows, best], w[rows, best]
        out_bc[lo : lo + step] = np.stack([1 - vv - ww, vv, ww], axis=1)
    return out_pt, out_d, out_f, out_bc


def smooth_normals_at(vertices: np.ndarray, faces: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Interpolated vertex normals at surface points given by face and barycentrics.

    face: (P,) int64; bary: (P, 3) float64
    returns: (P, 3) float64 unit normals (the face normal where vertex normals cancel)
    """
    vn = vertex_normals(vertices, faces)
    n = (vn[faces[face]] * bary[:, :, None]).sum(axis=1)
    length = np.linalg.norm(n, axis=1)
    fn, _ = face_normals(vertices, faces[face])
    n = np.where(length[:, None] > 1e-9, n / np.where(length > 1e-9, length, 1.0)[:, None], fn)
    return n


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
