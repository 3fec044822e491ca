"""Cel shading as a deferred pass: pyrender rasterises codes, numpy turns them into tones.

pyrender (offscreen, EGL) draws the head and the lock meshes unlit (``RenderFlags.FLAT``)
with a per-vertex *code* colour instead of a shade: red holds N.L (the light's cosine,
interpolated across triangles), green the hair's anisotropic highlight term
1 - |T.H| (Kajiya-Kay: bright where the lock's direction is perpendicular to the half
vector, which draws the anime "angel ring" across the locks), blue the object id (0
background, 1 head, 2 + k lock k). Numpy then picks each pixel's tone band by
thresholds, looks its colour up in a palette by id, draws outlines where the id
changes (silhouettes, lock against lock, lock against head) and where the inverse
depth kinks (a lock folding over itself), all at ``supersample`` times the output
size, and box-filters down: the anti-aliasing. Pyrender's own 4x MSAA resolve
averages codes at object edges; those pixels always lie under an outline. No custom
GL shader and no private pyrender API are needed, and thresholds apply per pixel,
so bands have smooth edges and hold still from frame to frame. A head with its own
colours (a texture through its uv, or vertex colours) gets a second, head-only FLAT
pass that draws those colours (``CodeRenderer.render_head_colour``); the bands then multiply them by
the skin's tone ratios instead of using the flat skin colours. Locks can each have
their own palette (per group). The camera is the
project's one pinhole model, ``hairgraph.types.Camera``: the render's pose is its
``gl_pose()`` and its intrinsics its focal length and image centre, so a rendered
pixel is exactly where ``Camera.project`` puts the point. This is render.toon's reference
renderer (``toon.render_chunk_reference``); the node draws with ``_toon_gl``, the same
shading on the GPU, which the tests compare with this one. ``window``, ``palette``,
``line_radii`` and the codes' conventions serve both.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from hairgraph.types import Camera

from ..common.clip_planes import Z_FAR, Z_NEAR

MAX_OBJECTS = 255  # ids fit in one 8-bit channel: background, head, up to 252 locks, scalp
HEAD_ID = 1
FIRST_LOCK_ID = 2
SCALP_ID = MAX_OBJECTS  # the head's hair-covered part, painted in the hair's tones

# Tone slots of the palette: lit, shadow, deep shadow, highlight.
LIT, SHADOW, DEEP, HIGHLIGHT = range(4)


@dataclass(frozen=True)
class ToonStyle:
    """Colours (float RGB in [0, 1]) and thresholds of the cel look."""

    light: tuple = (-0.5, 0.8, 0.6)
    light_space: str = "camera"
    bands: int = 2
    shadow_threshold: float = 0.1
    deep_threshold: float = -0.5
    specular: bool = True
    specular_width: float = 0.07
    hair: tuple = (0.55, 0.33, 0.22)
    hair_shadow: tuple = (0.35, 0.19, 0.15)
    hair_highlight: tuple = (0.86, 0.64, 0.47)
    skin: tuple = (1.0, 0.88, 0.78)
    skin_shadow: tuple = (0.92, 0.68, 0.6)
    outline: tuple = (0.0, 0.0, 0.0)
    outline_width: float = 2.0
    silhouette_width: float = 3.0
    depth_edge: float = 0.004


DEEP_FACTOR = 0.72  # the third band: the shadow colour darkened by this


def palette(style: ToonStyle, n_locks: int, lock_colours: np.ndarray | None = None) -> np.ndarray:
    """(MAX_OBJECTS + 1, 4, 3) uint8 colours by object id and tone slot.

    lock_colours: (n_locks, 3, 3) float RGB in [0, 1] or None: each lock's lit, shadow
        and highlight colour (a per-group palette); None: the style's hair colours
    """
    pal = np.zeros((MAX_OBJECTS + 1, 4, 3), dtype=np.float64)

    def deep(c):
        return np.asarray(c) * DEEP_FACTOR

    skin = [style.skin, style.skin_shadow, deep(style.skin_shadow), style.skin]
    hair = [style.hair, style.hair_shadow, deep(style.hair_shadow), style.hair_highlight]
    pal[HEAD_ID] = skin
    if lock_colours is None:
        pal[FIRST_LOCK_ID : FIRST_LOCK_ID + n_locks] = hair
    else:
        lc = np.asarray(lock_colours, dtype=np.float64).reshape(n_locks, 3, 3)
        pal[FIRST_LOCK_ID : FIRST_LOCK_ID + n_locks] = lc[:, [0, 1, 1, 2]] * [[1.0], [1.0], [DEEP_FACTOR], [1.0]]
    pal[SCALP_ID] = [style.hair_shadow, style.hair_shadow, deep(style.hair_shadow), style.hair_shadow]
    return np.clip(np.round(pal * 255.0), 0, 255).astype(np.uint8)


def head_tone_factors(style: ToonStyle) -> np.ndarray:
    """(4, 3) float32 per-channel multipliers of a head's own colour by tone slot.

    Lit (and the unused highlight slot) 1; shadow skin_shadow / skin, the ratio the
    flat skin look darkens by; deep that times ``DEEP_FACTOR``. A skin channel of
    (nearly) zero takes skin_shadow's value as the ratio (as if that channel were 1).
    """
    skin, shadow = np.asarray(style.skin, dtype=np.float64), np.asarray(style.skin_shadow, dtype=np.float64)
    ratio = np.where(skin > 0.5 / 255.0, shadow / np.maximum(skin, 1e-12), shadow)
    return np.stack([np.ones(3), ratio, ratio * DEEP_FACTOR, np.ones(3)]).astype(np.float32)


def scalp_faces(vertices: np.ndarray, faces: np.ndarray, roots: np.ndarray, radius: float) -> np.ndarray:
    """Which head faces the hair grows from: within ``radius`` of a lock's root and not
    below it (so the hairline stays at the roots), the way a cel artist paints the
    scalp between locks in the hair's shadow tone instead of leaving skin showing.

    vertices: (V, 3) float64, faces: (F, 3) int, roots: (K, 3) float64, all head space
    returns: (F,) bool
    """
    d = vertices[:, None, :] - roots[None, :, :]  # (V, K, 3)
    dist = np.linalg.norm(d, axis=-1)
    near = (dist < radius) & (d[..., 1] > -0.25 * radius)
    return near.any(axis=1)[faces].sum(axis=1) >= 2


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def lock_tangents(vertices: np.ndarray, sides: int) -> np.ndarray:
    """(K, V, 3) lock vertices (``ThicknessMeshes`` layout) -> (K, V, 3) float64 unit
    root-to-tip directions at each vertex, from the ring centres."""
    k, v_n, _ = vertices.shape
    rings = (v_n - 2) // sides
    ring_c = vertices[:, : rings * sides].reshape(k, rings, sides, 3).mean(axis=2, dtype=np.float64)
    line = np.concatenate([ring_c, vertices[:, -1:].astype(np.float64)], axis=1)  # + the apex
    t = np.empty_like(line)
    t[:, 1:-1] = line[:, 2:] - line[:, :-2]
    t[:, 0] = line[:, 1] - line[:, 0]
    t[:, -1] = line[:, -1] - line[:, -2]
    t = _unit(t)
    per_vertex = np.concatenate([np.repeat(t[:, :rings], sides, axis=1), t[:, :1], t[:, -1:]], axis=1)
    return per_vertex


def code_colours(n_dot_l: np.ndarray, highlight: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(N,) N.L in [-1, 1], (N,) highlight in [0, 1], (N,) int ids -> (N, 4) float32 codes."""
    c = np.empty((n_dot_l.shape[0], 4), dtype=np.float32)
    c[:, 0] = np.clip(0.5 * (n_dot_l + 1.0), 0.0, 1.0)
    c[:, 1] = np.clip(highlight, 0.0, 1.0)
    c[:, 2] = ids / 255.0
    c[:, 3] = 1.0
    return c


def _disk(radius: int) -> np.ndarray:
    r = np.arange(-radius, radius + 1)
    return (r[:, None] ** 2 + r[None, :] ** 2) <= radius * radius + radius  # a round footprint


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    if radius <= 0:
        return mask
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, structure=_disk(radius))


def line_radii(style: ToonStyle, supersample: int, height: int) -> tuple[int, int]:
    """Dilation radii (supersampled pixels) of the inner lines and the silhouettes.

    Widths are pixels of a 720-line frame, scaled with ``height`` (the output's), so a
    shot looks the same at any size; an id change marks two pixels (about one output
    pixel at supersample 2, the thinnest line) and each unit of radius adds two."""
    s = int(supersample)
    k = s * height / 720.0
    r_in = max(0, int(round(style.outline_width * k / 2.0 - 1.0)))
    r_sil = max(0, int(round(style.silhouette_width * k / 2.0 - 1.0)))
    return r_in, r_sil


def shade(
    code: np.ndarray,
    depth: np.ndarray,
    origin: tuple[int, int],
    pal: np.ndarray,
    style: ToonStyle,
    background: np.ndarray,
    supersample: int,
    head_colour: np.ndarray | None = None,
) -> np.ndarray:
    """The cel image from one code render of a window of the supersampled frame.

    code: (h, w, 3) uint8, the FLAT render of the code colours in the window
    depth: (h, w) float32, metres, 0 where nothing was drawn
    head_colour: (h, w, 3) uint8 or None, the head's own colour (``render_head_colour``)
        in the same window: head pixels then take it times ``head_tone_factors`` of
        their band instead of the palette's flat skin colours
    origin: (row, column) of the window's top left in the supersampled frame, both
        multiples of ``supersample``, as are h and w
    pal: palette(); background: (H, W, 3) uint8, the output-sized background
    returns (H, W, 3) uint8: the background with the window's shaded pixels filtered
        down (a box filter over supersample x supersample blocks)
    """
    s = int(supersample)
    r_in, r_sil = line_radii(style, s, background.shape[0])
    out = background.copy()
    # Shade only the box around what was drawn (plus room for the lines), in whole
    # s x s blocks: everything outside it is background, already in ``out``.
    drawn = code[..., 2] != 0
    rows, cols = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
    if rows.size == 0:
        return out
    pad = max(r_in, r_sil) + 2
    y0, y1 = max(0, (rows[0] - pad) // s * s), min(code.shape[0], -(-(rows[-1] + 1 + pad) // s) * s)
    x0, x1 = max(0, (cols[0] - pad) // s * s), min(code.shape[1], -(-(cols[-1] + 1 + pad) // s) * s)
    code, depth = code[y0:y1, x0:x1], depth[y0:y1, x0:x1]
    if head_colour is not None:
        head_colour = head_colour[y0:y1, x0:x1]
    oy, ox = (origin[0] + y0) // s, (origin[1] + x0) // s  # output pixels
    h, w = code.shape[0] // s, code.shape[1] // s
    bg = background[oy : oy + h, ox : ox + w]
    if s > 1:
        bg = np.repeat(np.repeat(bg, s, axis=0), s, axis=1)
    ids = code[..., 2]
    n_dot_l = code[..., 0].astype(np.float32) * (2.0 / 255.0) - 1.0
    tone = np.full(ids.shape, LIT, dtype=np.uint8)
    shadow = n_dot_l < style.shadow_threshold
    tone[shadow] = SHADOW
    if style.bands >= 3:
        tone[n_dot_l < style.deep_threshold] = DEEP
    if style.specular:
        hl = (code[..., 1].astype(np.float32) * (1.0 / 255.0) > 1.0 - style.specular_width) & ~shadow
        tone[hl & (ids >= FIRST_LOCK_ID)] = HIGHLIGHT
    flat = pal.reshape(-1, 3)[ids.astype(np.intp) * 4 + tone]
    if head_colour is not None:
        is_head = ids == HEAD_ID
        lit = head_colour[is_head].astype(np.float32) * head_tone_factors(style)[tone[is_head]]
        flat[is_head] = np.clip(np.round(lit), 0, 255).astype(np.uint8)
    img = np.where((ids == 0)[..., None], bg, flat)

    # Outlines: an id change marks both of its sides; silhouettes (against the
    # background) are drawn wider than the inner lines.
    inner = np.zeros(ids.shape, dtype=bool)
    sil = np.zeros(ids.shape, dtype=bool)
    for a, b in ((np.s_[:, 1:], np.s_[:, :-1]), (np.s_[1:, :], np.s_[:-1, :])):
        diff = ids[a] != ids[b]
        bg = diff & ((ids[a] == 0) | (ids[b] == 0))
        inner[a] |= diff
        inner[b] |= diff
        sil[a] |= bg
        sil[b] |= bg
    # Folds within one object: the inverse depth (affine in screen space over a plane)
    # kinks or jumps; its second difference, relative to itself, flags the crease.
    inv = np.where(depth > 0, 1.0 / np.maximum(depth, 1e-6), 0.0).astype(np.float32)
    for axis in (0, 1):
        c = np.s_[1:-1, :] if axis == 0 else np.s_[:, 1:-1]
        lo = np.s_[:-2, :] if axis == 0 else np.s_[:, :-2]
        hi = np.s_[2:, :] if axis == 0 else np.s_[:, 2:]
        same = (ids[lo] == ids[c]) & (ids[hi] == ids[c]) & (ids[c] != 0)
        lap = np.abs(inv[lo] + inv[hi] - 2.0 * inv[c])
        inner[c] |= same & (lap > style.depth_edge * inv[c])
    lines = _dilate(inner, r_in) | _dilate(sil, r_sil)
    ink = np.clip(np.round(np.asarray(style.outline) * 255.0), 0, 255).astype(np.uint8)
    img[lines] = ink

    if s > 1:
        acc = img.reshape(h, s, w, s, 3).sum(axis=(1, 3), dtype=np.uint16)
        img = (acc + (s * s) // 2) // (s * s)
    out[oy : oy + h, ox : ox + w] = img
    return out


def window(points: np.ndarray, camera: Camera, pad: int, align: int):
    """The window of the frame that ``points`` project into, padded by ``pad`` pixels,
    its corners on multiples of ``align``; the whole frame if a point is behind the
    camera. points: (N, 3) float world; camera: the (supersampled) frame's camera;
    returns (row0, col0, rows, cols) ints."""
    width, height = int(camera.width), int(camera.height)
    uv, d = camera.project(points)
    if not len(d) or d.min() <= Z_NEAR or not np.isfinite(uv).all():
        return 0, 0, height, width
    lo = np.floor(uv.min(axis=0)).astype(np.int64) - pad
    hi = np.ceil(uv.max(axis=0)).astype(np.int64) + pad
    # Quantised sizes, so the renderer's framebuffer is rarely reallocated.
    q = align * max(1, 64 // align)
    c0, r0 = (max(0, int(v) // align * align) for v in lo)
    c1 = min(width, c0 + -(-(int(hi[0]) - c0) // q) * q)
    r1 = min(height, r0 + -(-(int(hi[1]) - r0) // q) * q)
    if c1 <= c0 or r1 <= r0:
        return 0, 0, 0, 0
    return r0, c0, r1 - r0, c1 - c0


class CodeRenderer:
    """One offscreen pyrender context drawing code colours into windows of a frame."""

    def __init__(self, width: int, height: int):
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        import pyrender

        self._pyrender = pyrender
        self.width, self.height = int(width), int(height)
        self._r = pyrender.OffscreenRenderer(self.width, self.height)
        self._material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], doubleSided=True, alphaMode="OPAQUE"
        )
        self._resident = None  # a Mesh of zero-area primitives holding textures, in every scene

    def keep_resident(self, material) -> None:
        """Keep ``material``'s textures on the GPU between renders (the last material
        given; one head per chunk): pyrender deletes a texture no scene uses, so every
        scene gets a zero-area (never drawn) triangle with it, the same Mesh each time,
        or a big face texture would be uploaded (and mipmapped) again per drawing."""
        pr = self._pyrender
        if self._resident is not None and any(p.material is material for p in self._resident.primitives):
            return
        prim = pr.Primitive(
            positions=np.zeros((3, 3), dtype=np.float32),
            texcoord_0=np.zeros((3, 2), dtype=np.float32),
            indices=np.array([[0, 1, 2]], dtype=np.int32),
            material=material,
            mode=pr.GLTF.TRIANGLES,
        )
        self._resident = pr.Mesh([prim])  # one at a time: a chunk has one head

    def render(
        self,
        positions: np.ndarray,
        colours: np.ndarray,
        faces: np.ndarray,
        camera: Camera,
        win: tuple[int, int, int, int],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw the window ``win`` = (row0, col0, rows, cols) of the frame.

        positions (N, 3) float32 world, colours (N, 4) float32 codes, faces (F, 3) int32,
        camera: the whole frame's camera (its width and height this renderer's)
        returns code (rows, cols, 3) uint8 and depth (rows, cols) float32 (0: nothing)
        """
        pr = self._pyrender
        prim = pr.Primitive(
            positions=positions, color_0=colours, indices=faces, material=self._material, mode=pr.GLTF.TRIANGLES
        )
        return self._draw(prim, camera, win)

    def _draw(self, prim, camera: Camera, win: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Render one primitive FLAT into the window: (rows, cols, 3) uint8, (rows, cols) float32."""
        pr = self._pyrender
        r0, c0, rows, cols = win
        scene = pr.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
        scene.add(pr.Mesh([prim]))
        if self._resident is not None:  # the same Mesh every time: pyrender keeps it bound
            scene.add(self._resident)
        # The full frame's pinhole, its principal point shifted into the window: the
        # window's pixels are exactly the frame's pixels there.
        # pyrender's IntrinsicsCamera takes cy from the top (v down) like Camera.project.
        f = camera.focal_pixels()
        cam = pr.IntrinsicsCamera(
            fx=f, fy=f, cx=0.5 * camera.width - c0, cy=0.5 * camera.height - r0, znear=Z_NEAR, zfar=Z_FAR
        )
        scene.add(cam, pose=camera.gl_pose())
        self._r.viewport_width, self._r.viewport_height = cols, rows
        code, depth = self._r.render(scene, flags=pr.RenderFlags.FLAT)
        return code, depth

    def render_head_colour(
        self,
        positions: np.ndarray,
        faces: np.ndarray,
        camera: Camera,
        win: tuple[int, int, int, int],
        paint: HeadPaint,
    ) -> np.ndarray:
        """The head alone, drawn FLAT in its own colours, in the window ``win``.

        positions (N, 3) float32 world head vertices (one per face corner, the order of
        ``paint``'s uv / colours), faces (F, 3) int32 into them; returns (rows, cols, 3)
        uint8 sRGB: where the code render shows the head this is the visible head
        surface's colour (the head occludes itself the same way in both passes)
        """
        pr = self._pyrender
        if paint.texture is not None:
            self.keep_resident(paint.material(pr))
            prim = pr.Primitive(
                positions=positions,
                texcoord_0=paint.uv,
                indices=faces,
                material=paint.material(pr),
                mode=pr.GLTF.TRIANGLES,
            )
        else:
            prim = pr.Primitive(
                positions=positions,
                color_0=paint.colours,
                indices=faces,
                material=self._material,
                mode=pr.GLTF.TRIANGLES,
            )
        colour, _ = self._draw(prim, camera, win)
        return colour

    def close(self) -> None:
        if self._r is not None:
            self._r.delete()
            self._r = None


class HeadPaint:
    """A head's own colours, one per face corner, for ``CodeRenderer.render_head_colour``.

    uv: (N, 2) float32 (u right, v up) and texture: (H, W, 3) uint8 sRGB (row 0 at the
    top), or colours: (N, 4) float32 RGBA in [0, 1] (vertex colours). The pyrender
    texture is made once per instance, so a chunk of drawings uploads it once per
    drawing at most (pyrender drops textures a scene no longer uses).
    """

    def __init__(self, uv=None, texture=None, colours=None):
        self.uv = None if uv is None else np.ascontiguousarray(uv, dtype=np.float32)
        self.texture = texture
        self.colours = None if colours is None else np.ascontiguousarray(colours, dtype=np.float32)
        self._material = None

    def material(self, pr):
        if self._material is None:
            rgba = np.empty(self.texture.shape[:2] + (4,), dtype=np.uint8)  # RGBA: rows 4-byte aligned
            rgba[..., :3] = self.texture[..., :3]
            rgba[..., 3] = 255
            tex = pr.Texture(source=rgba, source_channels="RGBA", sampler=pr.Sampler())
            self._material = pr.MetallicRoughnessMaterial(
                baseColorFactor=[1.0, 1.0, 1.0, 1.0], baseColorTexture=tex, doubleSided=True, alphaMode="OPAQUE"
            )
        return self._material
