"""The ``mesh.load_head`` node: a head mesh from a file or a built-in asset, in head space.

This module owns reading a head (OBJ, PLY, GLB/glTF, STL, OFF through trimesh; a scene
is concatenated into one mesh), converting it to head space (metres, +y up, +z out of
the face, optionally centred) and refusing data the hair model cannot work on, with a
message that names the file. Built-in heads live in ``assets/`` beside this module and
are named ``builtin:NAME``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hairgraph import NodeInputError, Out, Param, node
from hairgraph.types import HeadMesh

ASSETS = Path(__file__).resolve().parent / "assets"
BUILTIN_HEADS = {"builtin:head": "head.ply", "builtin:head2": "head2.ply"}
EXTENSIONS = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}

# Rotations taking the file's up axis to +y. "z" is the Blender / 3ds Max convention
# (x right, y into the screen, z up), mapped as glTF exporters do: (x, y, z) -> (x, z, -y),
# so a character facing -y in the file faces +z here. "-y" turns 180 degrees about z so
# the face keeps looking along +z.
UP_ROTATIONS = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
    "-y": np.array([[-1.0, 0, 0], [0, -1, 0], [0, 0, 1]]),
}
# Rotations about +y (applied after the up conversion) taking the facing axis to +z.
FRONT_ROTATIONS = {
    "+z": np.eye(3),
    "-z": np.array([[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]]),
    "+x": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
    "-x": np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
}


def _read_mesh(p: Path, label: str) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (T, 3) int64 faces of the file at ``p``."""
    import trimesh

    if not p.is_file():
        raise NodeInputError(f"{label}: no such file")
    ext = p.suffix.lower()
    if ext not in EXTENSIONS:
        raise NodeInputError(
            f"{label}: unknown mesh extension {ext or '(none)'!r}, expected one of {', '.join(EXTENSIONS)}"
        )
    try:
        # force="mesh" concatenates a scene's geometry (with its node transforms).
        # Unprocessed first: processing would silently drop faces on NaN vertices.
        mesh = trimesh.load(str(p), force="mesh", process=False)
    except Exception as e:  # every loader raises its own kind: all mean "unreadable"
        raise NodeInputError(f"{label}: cannot read the mesh ({type(e).__name__}: {e})") from None
    if not isinstance(mesh, trimesh.Trimesh):
        raise NodeInputError(f"{label}: holds no triangle mesh (got {type(mesh).__name__})")
    raw = np.asarray(mesh.vertices, dtype=np.float64)
    if len(raw) and not np.isfinite(raw).all():
        bad = int((~np.isfinite(raw).all(axis=1)).sum())
        raise NodeInputError(f"{label}: {bad} vertices have non-finite coordinates")
    # Merge the duplicated vertices of triangle soups such as STL, drop degenerate faces.
    mesh.process(validate=True)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(v) == 0 or len(f) == 0:
        raise NodeInputError(f"{label}: the mesh is empty ({len(v)} vertices, {len(f)} triangles)")
    return v, f


@node("mesh.load_head", version=1, category="Mesh")
class LoadHead:
    """Load the character's head mesh (OBJ/PLY/GLB/STL, or a built-in head) into head space.

    Head space is metres, +y up, +z out of the face. ``unit``, ``up_axis`` and
    ``front_axis`` say how the file was modelled; ``recenter`` moves the bounding-box
    centre to the origin. Built-ins: ``builtin:head`` (the main character) and
    ``builtin:head2`` (a rounder, wider second character).
    """

    path = Param("builtin:head", kind="path", doc="mesh file (relative to the graph) or builtin:head / builtin:head2")
    unit = Param("m", choices=tuple(UNITS), doc="the unit the file's coordinates are in")
    up_axis = Param("y", choices=tuple(UP_ROTATIONS), doc="the file's up axis (z: Blender), turned to +y")
    front_axis = Param(
        "+z", choices=tuple(FRONT_ROTATIONS), doc="the way the face looks, after the up turn, turned to +z"
    )
    recenter = Param(False, doc="move the bounding-box centre to the origin")
    head = Out(HeadMesh, doc="the head in head space: metres, +y up, +z out of the face")

    def fingerprint(self, params: dict, ctx) -> dict:
        path = params.get("path", "builtin:head")
        if path in BUILTIN_HEADS:
            # The asset ships with the package; the node version covers a restyle, the
            # size catches an asset regenerated without one.
            asset = ASSETS / BUILTIN_HEADS[path]
            return {"builtin": path, "size": asset.stat().st_size if asset.is_file() else None}
        return ctx.file_fingerprint(path)

    def compute(self, *, path: str, unit: str, up_axis: str, front_axis: str, recenter: bool, ctx) -> dict:
        if path.startswith("builtin:"):
            if path not in BUILTIN_HEADS:
                raise NodeInputError(f"{path}: no such built-in head, expected one of {', '.join(BUILTIN_HEADS)}")
            file, label = ASSETS / BUILTIN_HEADS[path], path
        else:
            file = ctx.resolve_input(path)
            label = path
        v, f = _read_mesh(file, label)
        if unit not in UNITS or up_axis not in UP_ROTATIONS or front_axis not in FRONT_ROTATIONS:
            raise NodeInputError(f"{label}: unit {unit!r}, up_axis {up_axis!r} or front_axis {front_axis!r} unknown")
        if not np.isfinite(v).all():
            bad = int((~np.isfinite(v).all(axis=1)).sum())
            raise NodeInputError(f"{label}: {bad} vertices have non-finite coordinates")
        if f.min() < 0 or f.max() >= len(v):
            raise NodeInputError(f"{label}: face indices outside 0..{len(v) - 1}")

        rot = FRONT_ROTATIONS[front_axis] @ UP_ROTATIONS[up_axis]
        v = (v * UNITS[unit]) @ rot.T
        if recenter:
            v = v - 0.5 * (v.min(axis=0) + v.max(axis=0))
        extent = float(np.ptp(v, axis=0).max())
        if not extent > 0:
            raise NodeInputError(f"{label}: the mesh has no extent (all vertices coincide)")
        if ctx is not None and not 0.05 <= extent <= 1.0:
            ctx.warn(f"{label}: the head is {extent:.3g} m across; is unit={unit!r} right?")

        import trimesh

        mesh = trimesh.Trimesh(v, f, process=False)
        if mesh.is_watertight:
            # The hair model asks "inside or outside?": make the winding consistent and
            # outward (a negative volume means the whole mesh is inside out).
            trimesh.repair.fix_winding(mesh)
            if mesh.volume < 0:
                mesh.invert()
        elif ctx is not None:
            ctx.warn(f"{label}: the mesh is not watertight; inside/outside tests on it are approximate")
        return {
            "head": HeadMesh(
                vertices=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
                faces=np.ascontiguousarray(mesh.faces, dtype=np.int64),
                name=path if path in BUILTIN_HEADS else Path(path).name,
            )
        }
