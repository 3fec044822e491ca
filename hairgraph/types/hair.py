"""The head mesh and the sparse hair model (paper section 3) as wire types.

Conventions used across hairgraph: head space is metres, right-handed, +y up, +z out
of the face (the character looks along +z), origin at the centre of the head.
Quaternions are scalar-last ``(x, y, z, w)`` as in ``scipy.spatial.transform.Rotation``.
A link's local frame has the link along local -y: its proximal joint at the origin,
its distal joint at ``(0, -length, 0)``, its centre of mass at ``(0, -length/2, 0)``.
"""

from __future__ import annotations

import numpy as np

from ..data import wire

COLLIDER_KINDS = ("sphere", "capsule")


@wire
class Colliders:
    """The solids hair may not enter, head space (they move with the head).

    sdf: (NX, NY, NZ) float32, metres, the head mesh's signed distance (negative inside)
        sampled at the nodes ``sdf_origin + sdf_cell * (i, j, k)``; shape (0, 0, 0): no head
        collider. Between nodes it is trilinear; outside the grid's box the distance at the
        nearest box point plus the distance to the box (a lower bound, always positive there,
        since the box is padded past any contact margin)
    sdf_origin: (3,) float64, metres, head space position of node (0, 0, 0)
    sdf_cell: float, metres between nodes
    capsules: (C, 7) float64, user colliders: end a (3), end b (3), radius (1), head space,
        metres; a sphere has a == b (VRM spring-bone colliders are spheres and capsules)
    names: C names of the user colliders, for messages
    """

    sdf: np.ndarray
    sdf_origin: np.ndarray
    sdf_cell: float
    capsules: np.ndarray
    names: tuple = ()

    @property
    def has_sdf(self) -> bool:
        return self.sdf.size > 0

    @property
    def n_capsules(self) -> int:
        return int(self.capsules.shape[0])

    def _grid_cell(self, points: np.ndarray):
        """Where (..., 3) head-space points fall in the grid: its shape (3,) int, the
        distance to its box (...,) float64 (0 inside), the cell's first node (..., 3)
        int64 and the position in the cell (..., 3) float64 in [0, 1]."""
        p = np.asarray(points, dtype=np.float64)
        n = np.array(self.sdf.shape)
        g = (p - self.sdf_origin) / self.sdf_cell
        gc = np.clip(g, 0.0, n - 1.0)
        outside = np.linalg.norm(g - gc, axis=-1) * self.sdf_cell
        i0 = np.minimum(np.floor(gc).astype(np.int64), n - 2)
        return n, outside, i0, gc - i0

    def sdf_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The head grid's distance and its unit gradient (outward normal).

        points: (..., 3) float64, head space -> distance (...,) float64, metres, and
        normal (..., 3) float64 (the normalised trilinear gradient). The OpenCL contact
        kernel evaluates exactly this formula.
        """
        n, outside, i0, t = self._grid_cell(points)
        c = {}  # the eight corners, gathered from the float32 grid, then in float64
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    c[dx, dy, dz] = self.sdf[i0[..., 0] + dx, i0[..., 1] + dy, i0[..., 2] + dz].astype(np.float64)
        tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]
        # along z, then y, then x; the gradient from the same eight values
        c00 = c[0, 0, 0] + tz * (c[0, 0, 1] - c[0, 0, 0])
        c01 = c[0, 1, 0] + tz * (c[0, 1, 1] - c[0, 1, 0])
        c10 = c[1, 0, 0] + tz * (c[1, 0, 1] - c[1, 0, 0])
        c11 = c[1, 1, 0] + tz * (c[1, 1, 1] - c[1, 1, 0])
        c0 = c00 + ty * (c01 - c00)
        c1 = c10 + ty * (c11 - c10)
        d = c0 + tx * (c1 - c0)
        gx = c1 - c0
        gy = (c01 - c00) + tx * ((c11 - c10) - (c01 - c00))
        dz0 = (c[0, 0, 1] - c[0, 0, 0]) + ty * ((c[0, 1, 1] - c[0, 1, 0]) - (c[0, 0, 1] - c[0, 0, 0]))
        dz1 = (c[1, 0, 1] - c[1, 0, 0]) + ty * ((c[1, 1, 1] - c[1, 1, 0]) - (c[1, 0, 1] - c[1, 0, 0]))
        gz = dz0 + tx * (dz1 - dz0)
        grad = np.stack([gx, gy, gz], axis=-1)
        norm = np.linalg.norm(grad, axis=-1, keepdims=True)
        normal = grad / np.maximum(norm, 1e-30)
        return d + outside, normal

    def sdf_distance_only(self, points: np.ndarray) -> np.ndarray:
        """``sdf_distance``'s distance without the normal: (..., 3) float64 head space ->
        (...,) float64 metres, the same arithmetic, so the same bits. The fits ask for
        the distance of thousands of trial poses and never for the normal; the eight
        corners are gathered through one flat index."""
        n, outside, i0, t = self._grid_cell(points)
        flat = self.sdf.reshape(-1)
        sy, sx = n[2], n[1] * n[2]
        base = i0[..., 0] * sx + i0[..., 1] * sy + i0[..., 2]

        def corner(dx, dy, dz):
            return flat.take(base + (dx * sx + dy * sy + dz)).astype(np.float64)

        tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]
        c000, c001 = corner(0, 0, 0), corner(0, 0, 1)
        c00 = c000 + tz * (c001 - c000)
        c010, c011 = corner(0, 1, 0), corner(0, 1, 1)
        c01 = c010 + tz * (c011 - c010)
        c100, c101 = corner(1, 0, 0), corner(1, 0, 1)
        c10 = c100 + tz * (c101 - c100)
        c110, c111 = corner(1, 1, 0), corner(1, 1, 1)
        c11 = c110 + tz * (c111 - c110)
        c0 = c00 + ty * (c01 - c00)
        c1 = c10 + ty * (c11 - c10)
        return c0 + tx * (c1 - c0) + outside

    def distance(self, points: np.ndarray) -> np.ndarray:
        """``signed_distance`` without the normal: (..., 3) float64 head space -> (...,)
        float64 (+inf with no collider at all), the same values."""
        p = np.asarray(points, dtype=np.float64)
        best = np.full(p.shape[:-1], np.inf)
        parts = ([self.sdf_distance_only(p)] if self.has_sdf else []) + [
            self.capsule_distance(p, i)[0] for i in range(self.n_capsules)
        ]
        for d in parts:  # as signed_distance picks the nearest
            best = np.where(d < best, d, best)
        return best

    def capsule_distance(self, points: np.ndarray, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance to user collider ``index`` and its outward normal.

        points: (..., 3) float64, head space -> (...,) float64, (..., 3) float64
        """
        cap = self.capsules[index]
        a, b, r = cap[:3], cap[3:6], cap[6]
        p = np.asarray(points, dtype=np.float64)
        ab = b - a
        den = float(ab @ ab)
        t = np.zeros(p.shape[:-1]) if den <= 0.0 else np.clip(((p - a) @ ab) / den, 0.0, 1.0)
        rel = p - (a + t[..., None] * ab)
        dist = np.linalg.norm(rel, axis=-1)
        normal = rel / np.maximum(dist, 1e-30)[..., None]
        return dist - r, normal

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest solid's signed distance (negative inside) and outward normal.

        points: (..., 3) float64, head space -> distance (...,) float64 (+inf with no
        collider at all), normal (..., 3) float64
        """
        p = np.asarray(points, dtype=np.float64)
        best = np.full(p.shape[:-1], np.inf)
        normal = np.zeros(p.shape)
        parts = ([self.sdf_distance(p)] if self.has_sdf else []) + [
            self.capsule_distance(p, i) for i in range(self.n_capsules)
        ]
        for d, n in parts:
            closer = d < best
            best = np.where(closer, d, best)
            normal = np.where(closer[..., None], n, normal)
        return best, normal


@wire
class HeadMesh:
    """A head as a triangle mesh, head space.

    vertices: (V, 3) float64, metres, head space
    faces: (T, 3) int64, indices into vertices, counter-clockwise seen from outside
    name: where it came from ("builtin:head" or the file name)
    uv: (V, 2) float32 or None, texture coordinates per vertex (u right, v up, OpenGL's
        convention, as trimesh gives them)
    texture: (H, W, 3) uint8 or None, sRGB base-colour image the uv index into (row 0 at
        the top of the image)
    vertex_colors: (V, 3) uint8 or None, sRGB colour per vertex (used when there is no
        texture)
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    vertex_colors: np.ndarray | None = None

    def to_trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


@wire
class HairModel:
    """K locks, each a centerline of L rigid links plus two boundary lines.

    lock_ids: K readable ids ("bang_l1", "side_r", "back_03", ...)
    groups: K group names ("bangs", "side", "back") for colours and presets
    rest_points: (K, L+1, 3) float64, the styled centerline, head space, root first:
        the shape the animator modelled, which is also the static equilibrium under
        gravity that every simulation starts from
    link_rotations: (K, L, 4) float64, each link's orientation in head space at rest
        (scalar-last quaternion), mapping link-local -y onto the link's direction
    link_lengths: (K, L) float64, metres, > 0
    masses: (K, L) float64, kg per link
    inertias: (K, L, 3) float64, principal moments about each link's centre of mass in
        its local frame (Ixx, Iyy, Izz), kg m^2; Iyy is the small twist moment
    stiffness: (K, L) float64, joint spring k, N m / rad (joint j joins link j-1, or the
        root frame, to link j)
    damping: (K, L) float64, joint damping c, N m s / rad
    boundary_offsets: (K, L+1, 2, 3) float64, the left [.., 0, :] and right [.., 1, :]
        boundary points relative to the centerline point, in the local frame of link
        min(j, L-1) for point j; the boundary lines follow their link through weak springs
    boundary_stiffness: float, 1/s^2 (spring per unit mass) of the boundary springs
    boundary_damping: float, 1/s, damping per unit mass of the boundary springs
    root_normals: (K, 3) float64, unit head-surface normal at each root
    thickness: (K,) float64, metres, the lock's half width used by render.thickness
    colliders: Colliders or None, the head (and user colliders) the locks stay outside
    clearance: (K, L+1) float64 or None, metres, how far outside the colliders each
        centerline point must stay: the lock's thickness, or less where the styled rest
        shape itself lies closer (so the style is never pushed; negative where the style
        already enters a collider, which is then not made worse)
    """

    lock_ids: tuple
    groups: tuple
    rest_points: np.ndarray
    link_rotations: np.ndarray
    link_lengths: np.ndarray
    masses: np.ndarray
    inertias: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    boundary_offsets: np.ndarray
    boundary_stiffness: float
    boundary_damping: float
    root_normals: np.ndarray
    thickness: np.ndarray
    colliders: Colliders | None = None
    clearance: np.ndarray | None = None

    @property
    def n_locks(self) -> int:
        return int(self.rest_points.shape[0])

    @property
    def n_links(self) -> int:
        return int(self.rest_points.shape[1] - 1)

    def lock_index(self, lock_id: str) -> int:
        try:
            return self.lock_ids.index(lock_id)
        except ValueError:
            raise KeyError(f"no lock {lock_id!r} in the hair model") from None
