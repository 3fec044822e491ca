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


@wire
class HeadMesh:
    """A head as a triangle mesh, head space.

    vertices: (V, 3) float64, metres, head space
    faces: (T, 3) int64, indices into vertices, counter-clockwise seen from outside
    name: where it came from ("builtin:head" or the file name)
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""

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
