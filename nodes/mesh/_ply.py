"""A small PLY reader for what trimesh does not read right: triangle strips (``tristrips``)
and texture coordinates without a texture.

This module owns reading PLY files (binary little/big endian and ASCII) whose faces
come as ``element tristrips`` (one or more strips of vertex indices, ``-1`` restarting
a strip), as exported by some scanners and older tools. trimesh only understands
``face`` lists and silently returns a point cloud for such files; and for UVs with no
``TextureFile`` comment it makes up a grey texture (the mesh would render grey, not in
the skin colour of a mesh without colours). Vertex positions, texture coordinates
(``s``/``t``, ``u``/``v``, ``texture_u``/``texture_v``) and colours (``red``/``green``/
``blue``) are read; a ``face`` element in the same file is read too (polygons fanned
into triangles), as are several parts in one file (they are just more vertices and faces).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PlyError", "has_tristrips", "needs_own_reader", "read_ply", "strips_to_triangles"]

_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


class PlyError(ValueError):
    """The PLY file is malformed; the message says where."""


def _header(data: bytes) -> tuple[str, list, int]:
    """(format, elements, offset of the body); elements: [(name, count, [(prop, type)])]
    where type is a numpy type string or a (count type, item type) pair for lists."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise PlyError("not a PLY file (no 'ply' ... 'end_header' header)")
    nl = data.find(b"\n", end)
    body = len(data) if nl < 0 else nl + 1
    fmt, elements = "", []
    for raw in data[:end].decode("latin-1").splitlines()[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1] if len(words) > 1 else ""
        elif words[0] == "element" and len(words) == 3:
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            try:
                if words[1] == "list":
                    prop = (words[4], (_TYPES[words[2]], _TYPES[words[3]]))
                else:
                    prop = (words[2], _TYPES[words[1]])
            except (KeyError, IndexError):
                raise PlyError(f"bad property line {raw.strip()!r}") from None
            elements[-1][2].append(prop)
        else:
            raise PlyError(f"bad header line {raw.strip()!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise PlyError(f"unknown format {fmt!r}")
    return fmt, elements, body


def has_tristrips(data: bytes) -> bool:
    """Whether the PLY header (the bytes of the whole file or its start) declares strips."""
    end = data.find(b"end_header")
    return end >= 0 and b"element tristrips" in data[:end]


_UV_NAMES = ((b"s", b"t"), (b"u", b"v"), (b"texture_u", b"texture_v"), (b"texture_s", b"texture_t"))


def needs_own_reader(data: bytes) -> bool:
    """Whether ``read_ply`` must read this PLY rather than trimesh (the bytes of the whole
    file or its start): triangle strips (trimesh returns a point cloud), or texture
    coordinates with no ``TextureFile`` for them (trimesh then paints the mesh with a
    grey placeholder texture of its own, where the file has no colour at all)."""
    end = data.find(b"end_header")
    if end < 0:
        return False
    head = data[:end]
    if b"element tristrips" in head:
        return True
    if b"texturefile" in head.lower():
        return False
    props = {line.split()[-1] for line in head.splitlines() if line.strip().startswith(b"property")}
    return b"texcoord" in props or any(a in props and b in props for a, b in _UV_NAMES)


def _read_ascii(text: str, elements: list) -> dict:
    tokens = text.split()
    pos, out = 0, {}
    for name, count, props in elements:
        cols: dict[str, list] = {p: [] for p, _ in props}
        if all(not isinstance(t, tuple) for _, t in props):
            n = len(props) * count
            block = np.asarray(tokens[pos : pos + n], dtype=np.float64)
            if len(block) != n:
                raise PlyError(f"element {name!r}: the file ends early")
            block = block.reshape(count, len(props))
            out[name] = {p: block[:, i].astype(t) for i, (p, t) in enumerate(props)}
            pos += n
            continue
        for _ in range(count):
            for p, t in props:
                if isinstance(t, tuple):
                    k = int(tokens[pos])
                    cols[p].append(np.asarray(tokens[pos + 1 : pos + 1 + k], dtype=np.float64).astype(t[1]))
                    pos += 1 + k
                else:
                    cols[p].append(float(tokens[pos]))
                    pos += 1
            if pos > len(tokens):
                raise PlyError(f"element {name!r}: the file ends early")
        out[name] = {
            p: (v if isinstance(t, tuple) else np.asarray(v).astype(t)) for (p, t), v in zip(props, cols.values())
        }
    return out


def _read_binary(data: bytes, elements: list, endian: str) -> dict:
    pos, out = 0, {}
    for name, count, props in elements:
        if all(not isinstance(t, tuple) for _, t in props):
            dt = np.dtype([(p, endian + t) for p, t in props])
            if pos + dt.itemsize * count > len(data):
                raise PlyError(f"element {name!r}: the file ends early")
            arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
            out[name] = {p: arr[p].astype(t) for p, t in props}
            pos += dt.itemsize * count
            continue
        cols: dict[str, list] = {p: [] for p, _ in props}
        for _ in range(count):
            for p, t in props:
                if isinstance(t, tuple):
                    ct, it = np.dtype(endian + t[0]), np.dtype(endian + t[1])
                    if pos + ct.itemsize > len(data):
                        raise PlyError(f"element {name!r}: the file ends early")
                    k = int(np.frombuffer(data, dtype=ct, count=1, offset=pos)[0])
                    pos += ct.itemsize
                    if k < 0 or pos + it.itemsize * k > len(data):
                        raise PlyError(f"element {name!r}: the file ends early")
                    cols[p].append(np.frombuffer(data, dtype=it, count=k, offset=pos).astype(t[1]))
                    pos += it.itemsize * k
                else:
                    dt = np.dtype(endian + t)
                    if pos + dt.itemsize > len(data):
                        raise PlyError(f"element {name!r}: the file ends early")
                    cols[p].append(np.frombuffer(data, dtype=dt, count=1, offset=pos)[0])
                    pos += dt.itemsize
        out[name] = {
            p: (v if isinstance(t, tuple) else np.asarray(v).astype(t)) for (p, t), v in zip(props, cols.values())
        }
    return out


def strips_to_triangles(strips: list) -> np.ndarray:
    """Triangles of triangle strips, every other one turned so all keep the first's winding.

    strips: 1-D integer arrays of vertex indices, -1 ending a strip and starting the next
    returns: (T, 3) int64, degenerate triangles (a repeated index, used to join strips)
        dropped
    """
    out = []
    for s in strips:
        s = np.asarray(s, dtype=np.int64)
        cuts = np.flatnonzero(s < 0)
        for run in np.split(s, cuts):
            run = run[run >= 0]
            if len(run) < 3:
                continue
            a, b, c = run[:-2], run[1:-1], run[2:]
            odd = (np.arange(len(a)) % 2) == 1
            tri = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)
            out.append(tri)
    if not out:
        return np.zeros((0, 3), dtype=np.int64)
    tri = np.concatenate(out)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep]


def read_ply(data: bytes) -> dict:
    """The mesh in a PLY file's bytes, strips and polygon faces turned into triangles.

    returns: {"vertices": (V, 3) float64, "faces": (T, 3) int64, "uv": (V, 2) float64 or
        None, "colors": (V, 3) uint8 or None}
    raises: PlyError naming what is wrong
    """
    fmt, elements, body = _header(data)
    if fmt == "ascii":
        parsed = _read_ascii(data[body:].decode("latin-1"), elements)
    else:
        parsed = _read_binary(data[body:], elements, "<" if fmt == "binary_little_endian" else ">")
    vert = parsed.get("vertex")
    if vert is None or not all(k in vert for k in "xyz"):
        raise PlyError("no 'vertex' element with x, y, z")
    v = np.stack([np.asarray(vert[k], dtype=np.float64) for k in "xyz"], axis=1)
    tris = []
    if "tristrips" in parsed:
        lists = next((c for c in parsed["tristrips"].values() if isinstance(c, list)), [])
        tris.append(strips_to_triangles(lists))
    if "face" in parsed:
        face = parsed["face"]
        # The vertex indices, not another list (a per-face ``texcoord``) that may come first.
        named = [face[k] for k in ("vertex_indices", "vertex_index") if isinstance(face.get(k), list)]
        lists = named[0] if named else next((c for c in face.values() if isinstance(c, list)), [])
        for poly in lists:
            poly = np.asarray(poly, dtype=np.int64)
            if len(poly) >= 3:
                tris.append(np.stack([np.full(len(poly) - 2, poly[0]), poly[1:-1], poly[2:]], axis=1))
    f = np.concatenate(tris) if tris else np.zeros((0, 3), dtype=np.int64)
    uv = None
    for a, b in (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t")):
        if a in vert and b in vert:
            uv = np.stack([np.asarray(vert[a], dtype=np.float64), np.asarray(vert[b], dtype=np.float64)], axis=1)
            break
    colors = None
    if all(k in vert for k in ("red", "green", "blue")):
        c = np.stack([np.asarray(vert[k]) for k in ("red", "green", "blue")], axis=1)
        if np.issubdtype(c.dtype, np.floating) and c.max(initial=0.0) <= 1.0:
            c = c * 255.0
        colors = np.clip(np.round(c), 0, 255).astype(np.uint8)
    return {"vertices": v, "faces": f.astype(np.int64), "uv": uv, "colors": colors}
