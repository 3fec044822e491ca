"""The ``mesh.load_head`` node: a head mesh from a file or a built-in asset, in head space.

This module owns reading a head as it comes from the wild (OBJ with its MTL and
textures, PLY with faces or triangle strips, binary or ASCII, GLB/glTF with a base
colour texture or vertex colours, STL, OFF; a scene's parts concatenated with their
transforms; open, off-centre meshes in any unit), converting it to head space (metres,
+y up, +z out of the face, optionally centred and scaled to a height) and refusing data
the hair model cannot work on with one line that names the file and what is wrong. The
base colour travels with the mesh: per-vertex UVs and an sRGB texture, or per-vertex
colours, kept aligned with the vertices through the clean-up (vertices are merged only
where position, UV and colour all agree, so UV seams stay split). Built-in heads live in
``assets/`` beside this module, are named ``builtin:NAME`` and carry a painted face;
each is two closed parts, the head (first in the file) and a neck buried under its jaw
(``builtin_head_part`` gives the head part alone, for measures that compare head sizes).
"""

from __future__ import annotations

import functools
import io
from pathlib import Path

import numpy as np

from hairgraph import NodeInputError, Out, Param, node
from hairgraph.types import HeadMesh

ASSETS = Path(__file__).resolve().parent / "assets"
BUILTIN_HEADS = {"builtin:head": "head.ply", "builtin:head2": "head2.ply"}
# The painted face of each built-in head (tools/make_builtin_heads.py), indexed by _builtin_uv.builtin_uv().
BUILTIN_TEXTURES = {"builtin:head": "head_face.png", "builtin:head2": "head2_face.png"}
EXTENSIONS = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_FORMAT = {".obj": "OBJ", ".ply": "PLY", ".glb": "GLB", ".gltf": "glTF", ".stl": "STL", ".off": "OFF"}
# Content that is plainly not a mesh, by its first bytes.
_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"),
    (b"PK\x03\x04", "a ZIP archive"),
    (b"%PDF", "a PDF document"),
    (b"\x1f\x8b", "gzip-compressed data"),
    (b"7z\xbc\xaf", "a 7-Zip archive"),
    (b"Rar!", "a RAR archive"),
    (b"RIFF", "a RIFF (WAV/AVI/WebP) file"),
    (b"BLENDER", "a .blend file (export OBJ, GLB or PLY from Blender)"),
    (b"Kaydara FBX", "an FBX file (export OBJ, GLB or PLY instead)"),
    (b"glTF", "a binary glTF (GLB)"),
    (b"ply", "a PLY file"),
)
_DEFAULT_GREY = (180, 180, 180)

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


def _looks_binary(chunk: bytes) -> bool:
    """Whether bytes are not text: a NUL, or more than 5% control characters."""
    if b"\x00" in chunk:
        return True
    ctrl = sum(1 for b in chunk if b < 32 and b not in (9, 10, 12, 13))
    return ctrl > 0.05 * max(len(chunk), 1)


def _sniff(data: bytes, ext: str, label: str) -> None:
    """Refuse content that cannot be the format its extension names, before any loader
    (whose errors on garbage are obscure: a missing text-encoding module, a bad header)."""
    fmt = _FORMAT[ext]
    if len(data) == 0:
        raise NodeInputError(f"{label}: the file is empty (0 bytes)")
    for magic, what in _MAGIC:
        if data.startswith(magic):
            if (magic == b"glTF" and ext == ".glb") or (magic == b"ply" and ext == ".ply"):
                return
            raise NodeInputError(f"{label}: the file is {what}, not {fmt} mesh data")
    start = data[:8192]
    if ext == ".glb":
        raise NodeInputError(f"{label}: not a GLB file (a GLB starts with the bytes 'glTF')")
    if ext == ".ply":
        raise NodeInputError(f"{label}: not a PLY file (a PLY starts with the line 'ply')")
    if ext == ".stl":
        n = int(np.frombuffer(data[80:84], dtype="<u4")[0]) if len(data) >= 84 else -1
        if n >= 0 and len(data) == 84 + 50 * n:
            return  # binary STL: an 80-byte header, a count, 50 bytes a triangle
        if start.lstrip().lower().startswith(b"solid") and not _looks_binary(start):
            return
        raise NodeInputError(
            f"{label}: not an STL file (neither ASCII 'solid ...' nor a binary STL of the size its triangle count gives)"
        )
    if _looks_binary(start):
        raise NodeInputError(f"{label}: the file holds binary data, not {fmt} text")
    if ext == ".gltf" and not start.lstrip().startswith(b"{"):
        raise NodeInputError(f"{label}: not a glTF file (glTF is JSON, starting with '{{')")


def _image_rgb(img) -> np.ndarray | None:
    """(H, W, 3) uint8 sRGB from a PIL image (alpha dropped; 16-bit scaled), or None."""
    if img is None:
        return None
    try:
        if img.mode in ("I", "I;16", "I;16B", "I;16L", "F"):
            arr = np.asarray(img, dtype=np.float64)
            arr = np.repeat((arr / max(float(arr.max()), 1.0) * 255.0)[..., None], 3, axis=2)
        else:
            arr = np.asarray(img.convert("RGB"), dtype=np.float64)
    except Exception:  # an unreadable texture: the mesh still loads, without it
        return None
    if arr.ndim != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        return None
    return np.ascontiguousarray(np.clip(np.round(arr), 0, 255).astype(np.uint8))


def _part(mesh) -> dict:
    """One trimesh part's geometry and base colour.

    returns: {"v": (V, 3) float64, "f": (T, 3) int64, "uv": (V, 2) float64 or None,
        "image": (H, W, 3) uint8 or None (only with uv), "colors": (V, 3) uint8 or None}
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    out = {"v": v, "f": f, "uv": None, "image": None, "colors": None}
    vis = getattr(mesh, "visual", None)
    kind = getattr(vis, "kind", None)
    if kind == "texture":
        mat = getattr(vis, "material", None)
        uv = getattr(vis, "uv", None)
        image, factor = None, None
        if mat is not None:
            if hasattr(mat, "baseColorTexture"):  # PBR (glTF): the factor multiplies the texture
                image = _image_rgb(mat.baseColorTexture)
                bcf = getattr(mat, "baseColorFactor", None)
                factor = None if bcf is None else np.asarray(bcf, dtype=np.float64)[:3]
            else:  # an OBJ's MTL: map_Kd is the colour, as in Blender's importer
                image = _image_rgb(getattr(mat, "image", None))
        if image is not None and uv is not None and np.shape(uv) == (len(v), 2) and np.isfinite(uv).all():
            if factor is not None:
                scale = factor / 255.0 if factor.max() > 1.0 else factor
                if not np.allclose(scale, 1.0):
                    image = np.clip(image * scale, 0, 255).astype(np.uint8)
            out["uv"], out["image"] = np.asarray(uv, dtype=np.float64), image
        elif mat is not None:
            main = np.asarray(getattr(mat, "main_color", _DEFAULT_GREY), dtype=np.float64)[:3]
            out["colors"] = np.tile(np.clip(main, 0, 255).astype(np.uint8), (len(v), 1))
    elif kind in ("vertex", "face"):
        c = np.asarray(vis.vertex_colors)
        if c.shape[:1] == (len(v),) and c.ndim == 2 and c.shape[1] >= 3:
            out["colors"] = c[:, :3].astype(np.uint8)
    return out


def _load_parts(p: Path, data: bytes, ext: str, label: str) -> list[dict]:
    """The triangle parts of the file, in its own coordinates, with their colours."""
    import trimesh

    from ._ply import PlyError, needs_own_reader, read_ply

    if ext == ".ply" and needs_own_reader(data[:65536]):
        try:
            r = read_ply(data)
        except (PlyError, ValueError, IndexError) as e:
            raise NodeInputError(f"{label}: not a readable PLY file ({e})") from None
        return [{"v": r["vertices"], "f": r["faces"], "uv": None, "image": None, "colors": r["colors"]}]
    if ext in (".obj", ".off"):
        # trimesh guesses the encoding of text that is not UTF-8 with an optional module;
        # decode it here (Latin-1 never fails) and hand over UTF-8.
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            data = data.decode("latin-1").encode("utf-8")
    try:
        # Unprocessed: processing would merge vertices across UV seams and drop colours.
        loaded = trimesh.load(
            file_obj=io.BytesIO(data),
            file_type=ext[1:],
            resolver=trimesh.resolvers.FilePathResolver(str(p)),
            process=False,
        )
    except ImportError:
        raise NodeInputError(f"{label}: not a readable {_FORMAT[ext]} file (its content cannot be decoded)") from None
    except Exception as e:  # every loader raises its own kind: all mean "unreadable"
        msg = str(e).splitlines()[0] if str(e) else ""
        raise NodeInputError(f"{label}: not a readable {_FORMAT[ext]} file ({type(e).__name__}: {msg})") from None
    if isinstance(loaded, trimesh.Scene):
        try:
            geoms = loaded.dump(concatenate=False)  # copies with their node transforms applied
        except Exception as e:
            raise NodeInputError(f"{label}: cannot place the scene's parts ({type(e).__name__}: {e})") from None
    else:
        geoms = [loaded]
    parts = [_part(g) for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    if not parts:
        kinds = sorted({type(g).__name__ for g in geoms}) or ["nothing"]
        raise NodeInputError(f"{label}: holds no triangle mesh (got {', '.join(kinds)})")
    return parts


def _atlas(parts: list[dict]) -> tuple[np.ndarray, list[np.ndarray]]:
    """One texture for parts with different images (side by side) and plain colours
    (small swatches); returns the (H, W, 3) uint8 atlas and each part's (V, 2) UVs in it."""
    from PIL import Image

    images, slot_of = [], []
    for part in parts:
        img = part["image"]
        if img is None:
            c = part["colors"]
            col = np.asarray(_DEFAULT_GREY if c is None else c.mean(axis=0), dtype=np.float64)
            img = np.tile(np.round(col).astype(np.uint8), (8, 8, 1))
        same = next(
            (i for i, other in enumerate(images) if other.shape == img.shape and np.array_equal(other, img)), None
        )
        if same is None:
            images.append(img)
            same = len(images) - 1
        slot_of.append(same)
    if len(images) == 1:
        return images[0], [p["uv"] if p["uv"] is not None else np.full((len(p["v"]), 2), 0.5) for p in parts]
    height = min(max(i.shape[0] for i in images), 2048)
    scaled = []
    for img in images:
        if img.shape[0] > height or (img.shape[0] < height and img.shape[0] > 8):
            w = max(1, round(img.shape[1] * height / img.shape[0]))
            img = np.asarray(Image.fromarray(img).resize((w, height), Image.Resampling.LANCZOS))
        scaled.append(img)
    widths = [i.shape[1] for i in scaled]
    x0 = np.concatenate([[0], np.cumsum(widths)[:-1]])
    total_w = int(sum(widths))
    atlas = np.zeros((height, total_w, 3), dtype=np.uint8)
    for img, x in zip(scaled, x0):
        atlas[: img.shape[0], x : x + img.shape[1]] = img
    uvs = []
    for part, s in zip(parts, slot_of):
        h, w = scaled[s].shape[:2]
        uv = part["uv"] if part["image"] is not None else np.full((len(part["v"]), 2), 0.5)
        uv = np.where((uv < 0) | (uv > 1), np.mod(uv, 1.0), uv)  # tiled UVs: best effort
        u = (x0[s] + uv[:, 0] * w) / total_w
        vv = 1.0 - (1.0 - uv[:, 1]) * h / height
        uvs.append(np.stack([u, vv], axis=1))
    return atlas, uvs


def _merge(v: np.ndarray, f: np.ndarray, attrs: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge coincident vertices (of triangle soups such as STL) whose attributes agree,
    keeping the first vertex's order; drop degenerate and duplicate triangles and unused
    vertices.

    v: (V, 3) float64; f: (T, 3) int64; attrs: (V, A) float64 or None (UVs, colours)
    returns: kept (V',) int64 indices into v (one per merged vertex, in file order), the
        (T', 3) int64 faces into them, and (V,) int64 the merged index of every input
        vertex by position alone (for topology checks)
    """
    ext = float(np.ptp(v, axis=0).max()) if len(v) else 0.0
    q = np.round(v / max(ext * 1e-9, 1e-300)).astype(np.int64)
    keys = q if attrs is None else np.concatenate([q, np.round(attrs * 1e6).astype(np.int64)], axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")  # merged vertices in the order of the file
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    kept, f2 = first[order], rank[inverse][f]
    # Degenerate (a repeated index, or no area) and duplicate triangles go.
    good = (f2[:, 0] != f2[:, 1]) & (f2[:, 1] != f2[:, 2]) & (f2[:, 0] != f2[:, 2])
    tri = v[kept][f2]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    good &= area2 > (ext * 1e-9) ** 2
    f2 = f2[good]
    _, uniq = np.unique(np.sort(f2, axis=1), axis=0, return_index=True)
    f2 = f2[np.sort(uniq)]
    used = np.zeros(len(kept), dtype=bool)
    used[f2.reshape(-1)] = True
    remap = np.cumsum(used) - 1
    kept, f2 = kept[used], remap[f2]
    _, pos_inv = np.unique(q[kept], axis=0, return_inverse=True)
    return kept, f2.astype(np.int64), pos_inv.reshape(-1).astype(np.int64)


def _read_head(p: Path, label: str) -> dict:
    """The mesh in the file at ``p``, cleaned, in the file's coordinates.

    returns: {"vertices": (V, 3) float64, "faces": (T, 3) int64, "geo": (V,) int64 (the
        vertex index merged by position only), "uv": (V, 2) float32 or None, "texture":
        (H, W, 3) uint8 or None, "vertex_colors": (V, 3) uint8 or None}
    """
    if not p.is_file():
        raise NodeInputError(f"{label}: no such file")
    ext = p.suffix.lower()
    if ext not in EXTENSIONS:
        raise NodeInputError(
            f"{label}: unknown mesh extension {ext or '(none)'!r}, expected one of {', '.join(EXTENSIONS)}"
        )
    try:
        data = p.read_bytes()
    except OSError as e:
        raise NodeInputError(f"{label}: cannot read the file ({e.strerror or e})") from None
    _sniff(data, ext, label)
    parts = _load_parts(p, data, ext, label)
    for part in parts:
        v = part["v"]
        if len(v) and not np.isfinite(v).all():
            bad = int((~np.isfinite(v).all(axis=1)).sum())
            raise NodeInputError(f"{label}: {bad} vertices have non-finite coordinates")
        if len(part["f"]) and (part["f"].min() < 0 or part["f"].max() >= len(v)):
            raise NodeInputError(f"{label}: face indices outside 0..{len(v) - 1}")
    v = np.concatenate([p_["v"] for p_ in parts]) if parts else np.zeros((0, 3))
    offsets = np.concatenate([[0], np.cumsum([len(p_["v"]) for p_ in parts])[:-1]])
    f = np.concatenate([p_["f"] + o for p_, o in zip(parts, offsets)]).astype(np.int64)
    if len(v) == 0 or len(f) == 0:
        raise NodeInputError(f"{label}: the mesh is empty ({len(v)} vertices, {len(f)} triangles)")

    uv = texture = colors = None
    if any(p_["image"] is not None for p_ in parts):
        texture, uvs = _atlas(parts)
        uv = np.concatenate(uvs)
    elif any(p_["colors"] is not None for p_ in parts):
        colors = np.concatenate(
            [
                p_["colors"] if p_["colors"] is not None else np.tile(np.uint8(_DEFAULT_GREY), (len(p_["v"]), 1))
                for p_ in parts
            ]
        )
    attrs = [a for a in (uv, None if colors is None else colors.astype(np.float64)) if a is not None]
    kept, f, geo = _merge(v, f, np.concatenate(attrs, axis=1) if attrs else None)
    if len(f) == 0:
        raise NodeInputError(f"{label}: the mesh is empty (every triangle is degenerate)")
    return {
        "vertices": v[kept],
        "faces": f,
        "geo": geo,
        "uv": None if uv is None else uv[kept].astype(np.float32),
        "texture": texture,
        "vertex_colors": None if colors is None else colors[kept],
    }


@functools.lru_cache(maxsize=4)
def _builtin_texture(name: str) -> np.ndarray | None:
    """(H, W, 3) uint8 painted face of a built-in head, or None if the asset is missing."""
    from PIL import Image

    asset = ASSETS / BUILTIN_TEXTURES[name]
    if not asset.is_file():
        return None
    with Image.open(asset) as img:
        arr = np.asarray(img.convert("RGB"), dtype=np.uint8)
    arr.setflags(write=False)
    return arr


@functools.lru_cache(maxsize=4)
def builtin_head_part(name: str) -> tuple[np.ndarray, np.ndarray]:
    """The head part of a built-in head, without its neck, as the asset holds it.

    name: a BUILTIN_HEADS key ("builtin:head", "builtin:head2")
    returns: vertices (V, 3) float64 and faces (T, 3) int64 indexing them (read-only;
        the file's first V vertices and T faces)
    """
    import trimesh

    from ._builtin_uv import head_part

    mesh = trimesh.load(str(ASSETS / BUILTIN_HEADS[name]), force="mesh", process=False)
    v, f = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
    keep = head_part(f, len(v))
    remap = np.cumsum(keep) - 1
    v, f = np.ascontiguousarray(v[keep]), np.ascontiguousarray(remap[f[keep[f[:, 0]]]])
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def _orient(vertices: np.ndarray, faces: np.ndarray, geo: np.ndarray) -> tuple[np.ndarray, bool]:
    """Consistent outward winding for a closed surface; (T, 3) faces and whether closed.

    The topology is judged on vertices merged by position (``geo``, (V,) int64), so a
    mesh split along UV seams still counts as closed; flips are applied to ``faces``.
    """
    import trimesh

    fg = geo[faces]
    mesh = trimesh.Trimesh(vertices[np.unique(geo, return_index=True)[1]], fg, process=False)
    if not mesh.is_watertight:
        return faces, False
    trimesh.repair.fix_winding(mesh)
    new = np.asarray(mesh.faces)
    if new.shape != fg.shape:
        return faces, True
    # A face kept its winding when it is a cyclic rotation of the one it was.
    same = np.zeros(len(fg), dtype=bool)
    for k in range(3):
        same |= (np.roll(fg, k, axis=1) == new).all(axis=1)
    faces = np.where(same[:, None], faces, faces[:, ::-1])
    if mesh.volume < 0:  # the whole mesh is inside out
        faces = faces[:, ::-1]
    return np.ascontiguousarray(faces), True


@node("mesh.load_head", version=2, category="Mesh")
class LoadHead:
    """Load the character's head mesh (OBJ/PLY/GLB/STL, or a built-in head) into head space.

    Head space is metres, +y up, +z out of the face. ``unit``, ``up_axis`` and
    ``front_axis`` say how the file was modelled; ``fit_height`` scales the mesh
    uniformly (about the origin) so it is that tall, and ``recenter`` then moves the
    bounding-box centre to the origin: for an off-centre mesh in arbitrary units set
    both. A scene's parts are joined (with their transforms); an open mesh loads with a
    warning. The base colour comes along: the UVs and base-colour texture (OBJ map_Kd,
    glTF baseColorTexture), or the vertex colours. Built-ins: ``builtin:head`` (the main
    character) and ``builtin:head2`` (a rounder, wider second character), with a face
    and a neck (a second closed part under the jaw, part of the solid hair stays out of).
    """

    path = Param("builtin:head", kind="path", doc="mesh file (relative to the graph) or builtin:head / builtin:head2")
    unit = Param("m", choices=tuple(UNITS), doc="the unit the file's coordinates are in")
    up_axis = Param("y", choices=tuple(UP_ROTATIONS), doc="the file's up axis (z: Blender), turned to +y")
    front_axis = Param(
        "+z", choices=tuple(FRONT_ROTATIONS), doc="the way the face looks, after the up turn, turned to +z"
    )
    fit_height = Param(
        0.0,
        min=0.0,
        unit="m",
        doc="scale uniformly so the bounding box is this tall (y, after the axis turns); 0 keeps the file's size",
    )
    recenter = Param(False, doc="move the bounding-box centre to the origin (after fit_height)")
    head = Out(HeadMesh, doc="the head in head space: metres, +y up, +z out of the face, with its colours")

    def fingerprint(self, params: dict, ctx) -> dict:
        path = params.get("path", "builtin:head")
        if path in BUILTIN_HEADS:
            # The assets ship with the package; the node version covers a restyle, the
            # sizes catch assets regenerated without one.
            sizes = []
            for asset in (ASSETS / BUILTIN_HEADS[path], ASSETS / BUILTIN_TEXTURES[path]):
                sizes.append(asset.stat().st_size if asset.is_file() else None)
            return {"builtin": path, "size": sizes[0], "texture_size": sizes[1]}
        return ctx.file_fingerprint(path)

    def compute(
        self,
        *,
        path: str,
        unit: str,
        up_axis: str,
        front_axis: str,
        recenter: bool,
        fit_height: float = 0.0,
        ctx,
    ) -> dict:
        if path.startswith("builtin:"):
            if path not in BUILTIN_HEADS:
                raise NodeInputError(f"{path}: no such built-in head, expected one of {', '.join(BUILTIN_HEADS)}")
            file, label = ASSETS / BUILTIN_HEADS[path], path
        else:
            file = ctx.resolve_input(path)
            label = path
        if unit not in UNITS or up_axis not in UP_ROTATIONS or front_axis not in FRONT_ROTATIONS:
            raise NodeInputError(f"{label}: unit {unit!r}, up_axis {up_axis!r} or front_axis {front_axis!r} unknown")
        fit_height = float(fit_height or 0.0)
        if not (np.isfinite(fit_height) and fit_height >= 0.0):
            raise NodeInputError(
                f"{label}: fit_height must be a height in metres >= 0 (0: keep the size), got {fit_height}"
            )
        r = _read_head(file, label)
        v, f = r["vertices"], r["faces"]
        if path in BUILTIN_HEADS:
            from ._builtin_uv import builtin_uv

            tex = _builtin_texture(path)
            if tex is not None:
                # The head part keeps its face map (from its own bounding box), the neck
                # maps into a patch of plain skin.
                r["uv"], r["texture"], r["vertex_colors"] = builtin_uv(v, f).astype(np.float32), tex, None

        rot = FRONT_ROTATIONS[front_axis] @ UP_ROTATIONS[up_axis]
        v = (v * UNITS[unit]) @ rot.T
        if fit_height > 0:
            height = float(np.ptp(v[:, 1]))
            if not height > 0:
                raise NodeInputError(f"{label}: fit_height: the mesh has no height (y extent 0) to scale")
            v = v * (fit_height / height)
        if recenter:
            v = v - 0.5 * (v.min(axis=0) + v.max(axis=0))
        extent = float(np.ptp(v, axis=0).max())
        if not extent > 0:
            raise NodeInputError(f"{label}: the mesh has no extent (all vertices coincide)")
        if ctx is not None and not 0.05 <= extent <= 1.0:
            hint = "fit_height" if fit_height > 0 else "unit (or fit_height)"
            ctx.warn(f"{label}: the head is {extent:.3g} m across; is {hint} right?")

        # The hair model asks "inside or outside?": make the winding consistent and
        # outward (a negative volume means the whole mesh is inside out).
        f, closed = _orient(v, f, r["geo"])
        if not closed and ctx is not None:
            ctx.warn(f"{label}: the mesh is not watertight; inside/outside tests on it are approximate")
        return {
            "head": HeadMesh(
                vertices=np.ascontiguousarray(v, dtype=np.float64),
                faces=np.ascontiguousarray(f, dtype=np.int64),
                name=path if path in BUILTIN_HEADS else Path(path).name,
                uv=None if r["uv"] is None else np.ascontiguousarray(r["uv"], dtype=np.float32),
                texture=r["texture"],
                vertex_colors=r["vertex_colors"],
            )
        }
