"""Cel shading on the GL side: render.toon's fast renderer, with the numpy reference's look.

This module owns ``ToonGL``, one chunk's renderer, and the offscreen OpenGL context it
draws with (EGL on its own surfaceless display; one per thread, kept between chunks so
the shaders compile once). A chunk puts its static data on the GPU once (faces, ids,
the head in head space with its normals and colours, the palette and the background as
textures); each drawing then takes four passes over the window of the supersampled
frame that ``_toon.window`` picks and reads back only the output-sized window: the
geometry pass (``toon_geometry.vert``/``.frag``: N.L and the highlight term per vertex
from normals, tangents, light and camera, quantised per pixel to the reference's 8-bit
codes, then the tone band and the palette's colour or the head's own colour toned; the
ids; the inverse depth; the head is drawn alone into a layer of its own, kept while the
camera and its pose stay, and copied in before the locks are drawn), the outline flags
(``toon_edges.frag``: id changes, inverse-depth kinks; a fragment per output column,
its S pixels' flags packed in one texel), the rows' half of the round dilation
(``toon_dilate.frag``) and, at the output size, the background, the dilation's
columns, the ink and the box filter with the reference's integer rounding
(``toon_resolve.frag``). No multisampling: the
supersampling is the anti-aliasing and the ids stay exact (the reference's multisampled
code render blends ids at object edges, which widens some of its lines a little: see
tests/nodes/render/test_toon_gl.py). The camera is the project's pinhole, as
``_toon.CodeRenderer`` renders it: ``Camera.gl_pose``, its focal length, the principal
point at the image centre shifted into the window.
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from hairgraph.types import Camera

from ..common.clip_planes import Z_FAR, Z_NEAR
from ._toon import ToonStyle, head_tone_factors, line_radii, lock_tangents, window

_SHADERS = Path(__file__).parent
_EGL_PLATFORM_SURFACELESS_MESA = 0x31DD


class GLUnavailable(RuntimeError):
    """No OpenGL context for the fast renderer (no EGL, a shader that does not compile...)."""


def _source(name: str) -> str:
    return (_SHADERS / name).read_text(encoding="utf-8")


class _Context:
    """One OpenGL 4.1 core context and the compiled programs of render.toon's passes.

    The display is EGL's surfaceless one, not the device display pyrender uses:
    pyrender's renderers terminate their display when deleted, which would take this
    context (kept between chunks, so shaders compile once per thread) with them.
    """

    def __init__(self, display: int = 0):
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        # pyrender first: it installs PyOpenGL's EGL platform and loads the GL modules in
        # the order PyOpenGL 3.1 needs (OpenGL.EGL imported before them breaks them).
        import pyrender  # noqa: F401
        from OpenGL import arrays
        from pyrender.platforms import egl as pe

        egl = pe.egl
        self._egl = egl
        get_display = pe._eglGetPlatformDisplayEXT
        if get_display is None:
            raise GLUnavailable("EGL has no eglGetPlatformDisplayEXT")
        # Display 1 is asked for with an empty attribute list, display 0 with none: Mesa
        # keys its displays by their attribute lists, so the two are different displays,
        # each with a screen (llvmpipe's rasteriser and its threads) of its own. Contexts
        # of one screen take turns to rasterise; contexts of two draw at the same time.
        attributes = None if display == 0 else arrays.GLintArray.asArray([egl.EGL_NONE])
        self._display = get_display(_EGL_PLATFORM_SURFACELESS_MESA, None, attributes)
        if not self._display:
            self._display = pe.get_default_device().get_display()
        major, minor = ctypes.c_long(), ctypes.c_long()
        if not egl.eglInitialize(self._display, major, minor):
            raise GLUnavailable("eglInitialize failed")
        if not egl.eglBindAPI(egl.EGL_OPENGL_API):
            raise GLUnavailable("EGL cannot bind the OpenGL API")
        attribs = arrays.GLintArray.asArray(
            [
                egl.EGL_CONTEXT_MAJOR_VERSION,
                4,
                egl.EGL_CONTEXT_MINOR_VERSION,
                1,
                egl.EGL_CONTEXT_OPENGL_PROFILE_MASK,
                egl.EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                egl.EGL_NONE,
            ]
        )
        # No config: the context only ever draws into framebuffer objects (EGL_KHR_no_config_context).
        self._context = egl.eglCreateContext(self._display, None, egl.EGL_NO_CONTEXT, attribs)
        if not self._context:
            raise GLUnavailable("eglCreateContext failed (no OpenGL 4.1 core context)")
        self.make_current()
        from OpenGL import GL

        self.GL = GL
        self.renderer = GL.glGetString(GL.GL_RENDERER).decode(errors="replace")
        self.max_size = int(
            min(GL.glGetIntegerv(GL.GL_MAX_TEXTURE_SIZE), GL.glGetIntegerv(GL.GL_MAX_RENDERBUFFER_SIZE))
        )
        self._programs: dict = {}
        self._uniforms: dict = {}
        for name, defines in (
            ("geometry", (("PAINT", 0),)),
            ("edges", (("S", 2),)),
        ):  # a shader that fails, fails at start
            self.program(name, defines)
        self.empty_vao = GL.glGenVertexArrays(1)

    def _program(self, vert: str, frag: str) -> int:
        GL = self.GL
        shaders = []
        for kind, src in ((GL.GL_VERTEX_SHADER, vert), (GL.GL_FRAGMENT_SHADER, frag)):
            sh = GL.glCreateShader(kind)
            GL.glShaderSource(sh, src)
            GL.glCompileShader(sh)
            if not GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS):
                log = GL.glGetShaderInfoLog(sh)
                raise GLUnavailable(f"a toon shader does not compile: {_text(log)}")
            shaders.append(sh)
        prog = GL.glCreateProgram()
        for sh in shaders:
            GL.glAttachShader(prog, sh)
        GL.glLinkProgram(prog)
        if not GL.glGetProgramiv(prog, GL.GL_LINK_STATUS):
            raise GLUnavailable(f"the toon shaders do not link: {_text(GL.glGetProgramInfoLog(prog))}")
        for sh in shaders:
            GL.glDeleteShader(sh)
        return prog

    def program(self, name: str, defines: tuple = ()) -> int:
        """The program of pass ``name`` (``toon_<name>.frag`` and its vertex shader) with
        ``defines`` ((NAME, value) pairs) put after each #version line, compiled on first use."""
        key = (name, defines)
        if key not in self._programs:
            vert = _source("toon_geometry.vert" if name == "geometry" else "toon_fullscreen.vert")
            frag = _source(f"toon_{name}.frag")

            def defined(src: str) -> str:
                head, _, body = src.partition("\n")
                return "\n".join([head, *(f"#define {k} {v}" for k, v in defines), body])

            self._programs[key] = self._program(defined(vert), defined(frag))
        return self._programs[key]

    def use(self, name: str, defines: tuple = ()) -> int:
        prog = self.program(name, defines)
        self.GL.glUseProgram(prog)
        return prog

    def loc(self, prog: int, name: str) -> int:
        key = (prog, name)
        if key not in self._uniforms:
            self._uniforms[key] = self.GL.glGetUniformLocation(prog, name)
        return self._uniforms[key]

    def make_current(self) -> None:
        egl = self._egl
        if not egl.eglMakeCurrent(self._display, egl.EGL_NO_SURFACE, egl.EGL_NO_SURFACE, self._context):
            raise GLUnavailable("eglMakeCurrent failed")


def _text(log) -> str:
    s = log.decode(errors="replace") if isinstance(log, bytes) else str(log)
    return " ".join(s.split())[:300]


def _disk_rows(r: int) -> list[int]:
    """_toon._disk(r) as its rows: per dy in -r..r the widest |dx| (dx^2 + dy^2 <= r^2 + r)."""
    return [math.isqrt(r * r + r - dy * dy) for dy in range(-r, r + 1)]


def _glsl_rows(rows: list[int], r_max: int) -> str:
    """GLSL int[2 r_max + 1] of a footprint's rows centred in -r_max..r_max, -1 outside it."""
    pad = r_max - len(rows) // 2
    return f"int[]({', '.join(map(str, [-1] * pad + list(rows) + [-1] * pad))})"


_local = threading.local()
_failure: list = []  # the reason the first context failed in this process, if it did


def context() -> _Context:
    """This thread's context, made on first use (on display 0, or on the display a
    ``render_threads`` thread was given, display 0 where that one cannot be made);
    raises GLUnavailable (and keeps the reason: later calls raise it again at once) when
    none can be made."""
    ctx = getattr(_local, "context", None)
    if ctx is not None:
        return ctx
    if _failure:
        raise GLUnavailable(_failure[0])
    display = getattr(_local, "display", 0)
    try:
        try:
            ctx = _Context(display)
        except Exception:
            if display == 0:
                raise
            ctx = _Context(0)  # no second display here: this thread shares the first (in turn)
    except GLUnavailable as e:
        _failure.append(str(e))
        raise
    except Exception as e:  # no EGL library, no device, an OpenGL error: all mean "cannot start"
        _failure.append(f"{type(e).__name__}: {e}")
        raise GLUnavailable(_failure[0]) from None
    _local.context = ctx
    return ctx


def kept_renderer(shot: str | None, make):
    """This thread's renderer for the shot ``shot`` (a digest of everything a ToonGL is
    made from: size, style, palette, topology, the head), kept from the thread's last
    chunk when that was the same shot, else ``make()`` (and the old one freed). An edit
    redraws a drawing or two, and a fresh renderer's buffers and head layer cost more
    than the drawing. ``shot`` None: a renderer of its own, not kept.
    returns: (renderer, kept): a kept renderer is freed by ``drop_kept_renderer`` only.
    """
    context()  # GLUnavailable where no context can be made, kept renderer or not
    kept = getattr(_local, "renderer", None)
    if shot is not None and kept is not None and kept[0] == shot:
        return kept[1], True
    if shot is not None:
        drop_kept_renderer()
    renderer = make()
    if shot is not None:
        _local.renderer = (shot, renderer)
    return renderer, shot is not None


def drop_kept_renderer() -> None:
    """Free this thread's kept renderer, if any (a failed drawing may have left it half way)."""
    kept = getattr(_local, "renderer", None)
    _local.renderer = None
    if kept is not None:
        kept[1].close()


_pool: list = []  # render_threads' pool, made on first use
_pool_lock = threading.Lock()


def render_threads() -> ThreadPoolExecutor:
    """This process's threads for drawing chunks at the same time (``EvalContext.map``'s
    ``local_pool``): two where there are two cores or more (one on one core), thread i
    drawing on display i, so their rasterising runs in parallel (a quarter off render.toon's
    time on wind_demo, 2 cores, measured alternating with one thread: llvmpipe's own threads
    leave a core idle between a drawing's passes).
    The threads, and so their contexts and compiled shaders, live as long as the process."""
    with _pool_lock:
        if not _pool:
            n = 2 if (os.cpu_count() or 1) >= 2 else 1
            slots = iter(range(n))

            def start() -> None:
                _local.display = next(slots)

            _pool.append(ThreadPoolExecutor(max_workers=n, thread_name_prefix="render.toon-gl", initializer=start))
        return _pool[0]


def _view_key(camera: Camera, pose: np.ndarray, head_pose: np.ndarray) -> tuple:
    """What the head's place in a frame depends on: the camera (its ``gl_pose()``, focal
    length and size) and the head's pose; the head layer and its bounds are kept while it stays."""
    return (pose.tobytes(), camera.focal_pixels(), camera.width, camera.height, head_pose.tobytes())


_SETUP_UNIT = 15  # the texture unit textures are made on (the passes sample units 0 to 3)
MAX_RADIUS = 254  # outline radii travel between passes as bytes, 255 meaning "none"


def unavailable(
    style: ToonStyle | None = None, supersample: int = 1, height: int = 720, width: int | None = None
) -> str | None:
    """Why the fast renderer cannot draw here (one line), or None when it can: no
    OpenGL context, or (given the style, the supersample and the output's size)
    outlines wider than it draws or a supersampled frame larger than its framebuffers."""
    if style is not None:
        r = max(line_radii(style, supersample, height))
        if r > MAX_RADIUS:
            return f"outline radius {r} px: the GL renderer draws radii up to {MAX_RADIUS}"
    try:
        ctx = context()
    except GLUnavailable as e:
        return str(e)
    big = max(int(height), int(width or 0)) * int(supersample)
    if big > ctx.max_size:
        return f"a {big} px supersampled frame: this OpenGL draws at most {ctx.max_size} px a side"
    return None


class ToonGL:
    """One chunk's renderer: the shot's static data on the GPU, ``render`` per drawing.

    width, height: the output size; supersample: s; style, palette ((256, 4, 3) uint8),
    background ((height, width, 3) uint8): as for ``_toon.shade``;
    faces: (F, 3) int32 into the vertices, the K x V lock vertices first, then the head's
    (one per face corner); lock_ids: (K*V,) int ids; sides: vertices per lock ring;
    head_vertices, head_normals: (N, 3) float64 head space, head_ids: (N,) int, or None;
    head_paint: None, {"uv": (N, 2) float32, "texture": (H, W, 3) uint8} or
    {"colours": (N, 4) float32 RGBA}: the head's own colours per face corner
    """

    def __init__(
        self,
        width: int,
        height: int,
        supersample: int,
        style: ToonStyle,
        palette: np.ndarray,
        background: np.ndarray,
        faces: np.ndarray,
        lock_ids: np.ndarray,
        sides: int,
        head_vertices: np.ndarray | None = None,
        head_normals: np.ndarray | None = None,
        head_ids: np.ndarray | None = None,
        head_paint: dict | None = None,
    ):
        why = unavailable(style, supersample, height, width)
        if why is not None:
            raise GLUnavailable(why)
        self.ctx = context()
        self.ctx.make_current()
        GL = self.ctx.GL
        self.width, self.height, self.s = int(width), int(height), int(supersample)
        self.style, self.sides = style, int(sides)
        self.background = np.ascontiguousarray(background, dtype=np.uint8)
        self.r_in, self.r_sil = line_radii(style, self.s, self.height)
        self.n_lock = len(lock_ids)
        has_head = head_vertices is not None and len(head_vertices) > 0
        n_head = len(head_vertices) if has_head else 0
        self.paint = 0
        if has_head and head_paint:
            self.paint = 1 if head_paint.get("texture") is not None else 2
        self._objects: dict[str, list] = {"buffers": [], "textures": [], "framebuffers": [], "renderbuffers": []}

        n = self.n_lock + n_head
        pnt = np.zeros((n, 9), dtype=np.float32)  # position, normal, tangent
        attr = np.zeros((n, 7), dtype=np.float32)  # id, uv, colour
        attr[: self.n_lock, 0] = lock_ids
        if has_head:
            pnt[self.n_lock :, 0:3] = head_vertices
            pnt[self.n_lock :, 3:6] = head_normals
            attr[self.n_lock :, 0] = head_ids
            if self.paint == 1:
                attr[self.n_lock :, 1:3] = head_paint["uv"]
            elif self.paint == 2:
                attr[self.n_lock :, 3:7] = head_paint["colours"]
            # the window needs each point once, not once per face corner (rows as bytes: a fast unique)
            hv = np.ascontiguousarray(head_vertices, dtype=np.float64)
            rows = np.unique(hv.view(np.dtype((np.void, hv.dtype.itemsize * 3))).ravel())
            self._head_points = rows.view(np.float64).reshape(-1, 3)
        else:
            self._head_points = None
        self.n_indices = int(np.asarray(faces).size)
        # the locks' faces come first, the head's after them: two ranges of one index buffer
        lock_faces = np.asarray(faces).reshape(-1, 3).max(axis=1) < self.n_lock
        self.n_lock_indices = 3 * int(np.count_nonzero(lock_faces))
        if not lock_faces[: self.n_lock_indices // 3].all():
            raise ValueError("faces: the locks' faces must come before the head's")

        self.vao = GL.glGenVertexArrays(1)
        GL.glBindVertexArray(self.vao)
        self.vbo_pnt, self.vbo_attr, self.ibo = (int(b) for b in GL.glGenBuffers(3))
        self._objects["buffers"] += [self.vbo_pnt, self.vbo_attr, self.ibo]
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo_pnt)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, pnt.nbytes, pnt, GL.GL_DYNAMIC_DRAW)
        for loc, off in ((0, 0), (1, 12), (2, 24)):
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, 3, GL.GL_FLOAT, GL.GL_FALSE, 36, ctypes.c_void_p(off))
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo_attr)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, attr.nbytes, attr, GL.GL_STATIC_DRAW)
        for loc, size, off in ((3, 1, 0), (4, 2, 4), (5, 4, 12)):
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, size, GL.GL_FLOAT, GL.GL_FALSE, 28, ctypes.c_void_p(off))
        idx = np.ascontiguousarray(faces, dtype=np.uint32)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.ibo)
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, idx.nbytes, idx, GL.GL_STATIC_DRAW)
        GL.glBindVertexArray(0)

        pal = np.zeros((palette.shape[0], 4, 4), dtype=np.uint8)
        pal[..., :3] = palette
        pal[..., 3] = 255
        self.tex_palette = self._texture(GL.GL_RGBA8, 4, pal.shape[0], GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, pal)
        bg = np.full((self.height, self.width, 4), 255, dtype=np.uint8)
        bg[..., :3] = self.background
        self.tex_background = self._texture(GL.GL_RGBA8, self.width, self.height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, bg)
        self.tex_head_paint = None
        if self.paint == 1:
            tex = np.asarray(head_paint["texture"], dtype=np.uint8)
            rgba = np.full(tex.shape[:2] + (4,), 255, dtype=np.uint8)
            rgba[..., :3] = tex[..., :3]
            rgba = np.ascontiguousarray(rgba[::-1])  # GL's rows start at the bottom (uv v up), as pyrender's
            t = int(GL.glGenTextures(1))
            self._objects["textures"].append(t)
            GL.glBindTexture(GL.GL_TEXTURE_2D, t)
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
            # pyrender's Texture upload and its default sampler: mipmapped, trilinear, repeating
            GL.glTexImage2D(
                GL.GL_TEXTURE_2D, 0, GL.GL_RGBA, rgba.shape[1], rgba.shape[0], 0, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, rgba
            )
            GL.glGenerateMipmap(GL.GL_TEXTURE_2D)
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_S, GL.GL_REPEAT)
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_T, GL.GL_REPEAT)
            self.tex_head_paint = t
        # Loop bounds and the disks' rows are compile-time constants of the outline passes.
        r_max = max(self.r_in, self.r_sil)
        self._radii = (("S", self.s), ("R_INNER", self.r_in), ("R_SILHOUETTE", self.r_sil), ("R_MAX", r_max))
        self._resolve_defines = (
            ("S", self.s),
            ("R_MAX", r_max),
            ("HALF_INNER", _glsl_rows(_disk_rows(self.r_in), r_max)),
            ("HALF_SILHOUETTE", _glsl_rows(_disk_rows(self.r_sil), r_max)),
        )
        self._ink = np.clip(np.round(np.asarray(style.outline, dtype=np.float64) * 255.0), 0, 255).astype(np.float32)
        self.ctx.program("dilate", self._radii)
        self.ctx.program("resolve", self._resolve_defines)
        self._cap = (0, 0)  # the framebuffers' size, grown as windows need
        self._targets: dict = {}
        self._layer: dict = {}  # the head drawn alone, kept while the camera and its pose stay
        self._bounds: dict = {}  # the head's points that bound its window, likewise

    # -- GL objects ---------------------------------------------------------------------
    def _texture(self, internal, w, h, fmt, typ, data=None) -> int:
        GL = self.ctx.GL
        t = int(GL.glGenTextures(1))
        self._objects["textures"].append(t)
        # on a unit no pass samples: a texture made mid-drawing (the head layer's) must
        # not replace one a pass has bound
        GL.glActiveTexture(GL.GL_TEXTURE0 + _SETUP_UNIT)
        GL.glBindTexture(GL.GL_TEXTURE_2D, t)
        GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, internal, w, h, 0, fmt, typ, data)
        # texelFetch only, but an incomplete (mipmap-filtered) texture would read as zero
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_NEAREST)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_NEAREST)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE)
        return t

    def _framebuffer(self, colours: list, depth_renderbuffer: int | None = None) -> int:
        """A framebuffer drawing into the textures ``colours`` (attachments 0, 1, ...)."""
        GL = self.ctx.GL
        fb = int(GL.glGenFramebuffers(1))
        self._objects["framebuffers"].append(fb)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fb)
        for i, c in enumerate(colours):
            GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0 + i, GL.GL_TEXTURE_2D, c, 0)
        if depth_renderbuffer is not None:
            GL.glFramebufferRenderbuffer(
                GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth_renderbuffer
            )
        GL.glDrawBuffers(len(colours), [GL.GL_COLOR_ATTACHMENT0 + i for i in range(len(colours))])
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise GLUnavailable(f"a toon framebuffer is incomplete (status {int(status):#x})")
        return fb

    def _geometry_framebuffer(self, w: int, h: int) -> tuple[int, int, int]:
        """(framebuffer, colour, surface): what the geometry pass draws into, w x h: two
        RGBA8 textures (llvmpipe fetches that format several times faster than any other,
        integer and float formats included) and pyrender's 24-bit depth buffer."""
        GL = self.ctx.GL
        depth = int(GL.glGenRenderbuffers(1))
        self._objects["renderbuffers"].append(depth)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, depth)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, w, h)
        colour, surface = (self._texture(GL.GL_RGBA8, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE) for _ in range(2))
        return self._framebuffer([colour, surface], depth), colour, surface

    def _free(self, objects: dict | None) -> None:
        """Delete the GL objects listed in ``objects`` ({"framebuffers": [...], ...})."""
        GL = self.ctx.GL
        if not objects:
            return
        GL.glDeleteFramebuffers(len(objects["framebuffers"]), objects["framebuffers"])
        GL.glDeleteRenderbuffers(len(objects["renderbuffers"]), objects["renderbuffers"])
        GL.glDeleteTextures(objects["textures"])
        for k in ("framebuffers", "renderbuffers", "textures"):
            self._objects[k] = [x for x in self._objects[k] if x not in objects[k]]

    def _free_targets(self) -> None:
        self._free(self._targets)
        self._targets = {}

    def _ensure_targets(self, cols: int, rows: int) -> dict:
        """The passes' framebuffers, at least ``cols`` x ``rows`` (grown in steps of 256)."""
        if cols <= self._cap[0] and rows <= self._cap[1]:
            return self._targets
        GL = self.ctx.GL
        self._free_targets()
        top = self.ctx.max_size
        w = min(-(-max(cols, self._cap[0]) // 256) * 256, top)
        h = min(-(-max(rows, self._cap[1]) // 256) * 256, top)
        before = {k: list(v) for k, v in self._objects.items()}
        t: dict = {}
        t["fb_geometry"], t["colour"], t["surface"] = self._geometry_framebuffer(w, h)
        # blank buffers, cleared once: what a window starts from outside the head layer
        t["fb_blank"] = self._geometry_framebuffer(w, h)[0]
        self._clear_geometry()
        # the flags and the row distances, RGBA8 as every intermediate: one texel per
        # output column (S supersampled pixels; the distances two where S > 2)
        blocks = w // self.s + 1
        t["edges"] = self._texture(GL.GL_RGBA8, blocks, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
        t["fb_edges"] = self._framebuffer([t["edges"]])
        t["near"] = self._texture(GL.GL_RGBA8, blocks, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
        t["far"] = self._texture(GL.GL_RGBA8, blocks, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
        t["fb_dilate"] = self._framebuffer([t["near"], t["far"]] if self.s > 2 else [t["near"]])
        t["out"] = self._texture(GL.GL_RGBA8, blocks, h // self.s + 1, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
        t["fb_out"] = self._framebuffer([t["out"]])
        for k in ("framebuffers", "renderbuffers", "textures"):
            t[k] = [x for x in self._objects[k] if x not in before[k]]
        self._targets, self._cap = t, (w, h)
        return t

    def _bind(self, prog: int, textures: tuple) -> None:
        """Bind ``textures`` ((uniform name, texture) pairs) to units 0, 1, ... of ``prog``."""
        GL, ctx = self.ctx.GL, self.ctx
        for i, (name, tex) in enumerate(textures):
            GL.glActiveTexture(GL.GL_TEXTURE0 + i)
            GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
            GL.glUniform1i(ctx.loc(prog, name), i)

    def _head_layer(self, camera: Camera, pose: np.ndarray, hp: np.ndarray, uniforms) -> dict | None:
        """The head drawn alone by the geometry pass into a framebuffer of its own, over
        its own window of the frame, or None when it is outside the frame. Drawn again
        only when the camera or the head's pose changes: in a shot with a still head the
        head is rasterised once a chunk, not once a drawing. Every drawing copies it in
        (the same path whether it was drawn now or before), so a drawing's pixels never
        depend on the drawings rendered before it. ``uniforms(proj)`` sets the geometry
        program's uniforms for a window's projection; pose: the camera's ``gl_pose()``."""
        key = _view_key(camera, pose, hp)
        if self._layer.get("key") == key:
            return self._layer if self._layer["rows"] else None
        GL = self.ctx.GL
        head_world = (self._head_points @ hp[:3, :3].T + hp[:3, 3]).astype(np.float32)
        r0, c0, rows, cols = window(head_world, camera, pad=max(self.r_in, self.r_sil) + 4, align=self.s)
        layer = self._layer
        cap = layer.get("cap", (0, 0))
        if rows and (cols > cap[0] or rows > cap[1]):
            self._free(layer.get("objects"))
            cols_cap, rows_cap = max(cols, cap[0]), max(rows, cap[1])
            w, h = -(-cols_cap // 256) * 256, -(-rows_cap // 256) * 256
            before = {k: list(v) for k, v in self._objects.items()}
            layer = {"fb": self._geometry_framebuffer(w, h)[0], "cap": (w, h)}
            layer["objects"] = {k: [x for x in self._objects[k] if x not in before[k]] for k in before}
        layer.update(key=key, r0=r0, c0=c0, rows=rows, cols=cols)
        self._layer = layer
        if not rows:
            return None
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, layer["fb"])
        self._clear_geometry()
        GL.glViewport(0, 0, cols, rows)
        uniforms(self._projection(camera, r0, c0, rows, cols))
        GL.glBindVertexArray(self.vao)
        n_head = self.n_indices - self.n_lock_indices
        GL.glDrawElements(GL.GL_TRIANGLES, n_head, GL.GL_UNSIGNED_INT, ctypes.c_void_p(4 * self.n_lock_indices))
        return layer

    def _head_bounds(self, camera: Camera, pose: np.ndarray, hp: np.ndarray) -> np.ndarray:
        """(M, 3) float32, world: the posed head's points that decide its part of a
        drawing's window (those projecting furthest left, right, up and down, and the
        nearest), all of them where a point is behind the camera or off to infinity; kept
        while the camera and the head's pose stay, as the head layer is."""
        key = _view_key(camera, pose, hp)
        if self._bounds.get("key") != key:
            head_world = (self._head_points @ hp[:3, :3].T + hp[:3, 3]).astype(np.float32)
            uv, depth = camera.project(head_world)
            if len(depth) and np.isfinite(uv).all() and depth.min() > Z_NEAR:
                pick = [uv[:, 0].argmin(), uv[:, 0].argmax(), uv[:, 1].argmin(), uv[:, 1].argmax(), depth.argmin()]
                head_world = head_world[pick]
            self._bounds = {"key": key, "points": head_world}
        return self._bounds["points"]

    def _blit(self, source_fb: int, target_fb: int, src: tuple, dst: tuple) -> None:
        """Copy the rectangle ``src`` (x0, y0, x1, y1, GL's rows) of ``source_fb``'s
        colour, surface and depth onto ``dst`` of ``target_fb``, pixel for pixel (same
        formats, no scaling: Mesa copies the memory)."""
        GL = self.ctx.GL
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, source_fb)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, target_fb)
        for i in range(2):  # a colour blit writes every draw buffer: one attachment at a time
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0 + i)
            GL.glDrawBuffers(1, [GL.GL_COLOR_ATTACHMENT0 + i])
            GL.glBlitFramebuffer(*src, *dst, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
        GL.glBlitFramebuffer(*src, *dst, GL.GL_DEPTH_BUFFER_BIT, GL.GL_NEAREST)
        GL.glDrawBuffers(2, [GL.GL_COLOR_ATTACHMENT0, GL.GL_COLOR_ATTACHMENT1])

    def _start_window(self, t: dict, layer: dict | None, r0: int, c0: int, rows: int, cols: int) -> None:
        """Make the geometry framebuffer's window (r0, c0, rows, cols) what clearing it
        and copying the head layer in would: the layer's colour, surface and depth where
        it overlaps the window, blank (0, 0, depth 1) elsewhere, each pixel written once.
        Copies, not clears: a clear of the window alone is drawn by Mesa as a quad per
        buffer, and a whole-framebuffer clear writes every pixel of it, most outside the
        window and many again under the layer (a tenth of a drawing). The passes read
        only inside the window, so what lies outside it does not matter."""
        overlap = None
        if layer is not None:
            top, bottom = max(r0, layer["r0"]), min(r0 + rows, layer["r0"] + layer["rows"])
            left, right = max(c0, layer["c0"]), min(c0 + cols, layer["c0"] + layer["cols"])
            if bottom > top and right > left:
                src_top = layer["r0"] + layer["rows"]  # the frame row just below each window, in GL's row 0
                src = (left - layer["c0"], src_top - bottom, right - layer["c0"], src_top - top)
                overlap = (left - c0, r0 + rows - bottom, right - c0, r0 + rows - top)
                self._blit(layer["fb"], t["fb_geometry"], src, overlap)
        # the rest of the window, as up to four strips around the overlap, from the blank buffers
        if overlap is None:
            strips = [(0, 0, cols, rows)]
        else:
            x0, y0, x1, y1 = overlap
            strips = [(0, 0, cols, y0), (0, y1, cols, rows), (0, y0, x0, y1), (x1, y0, cols, y1)]
        for rect in strips:
            if rect[2] > rect[0] and rect[3] > rect[1]:
                self._blit(t["fb_blank"], t["fb_geometry"], rect, rect)
        self.ctx.GL.glBindFramebuffer(self.ctx.GL.GL_FRAMEBUFFER, t["fb_geometry"])

    def _clear_geometry(self) -> None:
        """Clear the bound geometry framebuffer whole: colour and surface to 0, depth to 1.
        Whole, with no scissor: Mesa clears a scissored part by drawing a quad per buffer
        (an eighth of a drawing's time on llvmpipe), the whole of it by a clear value per
        tile, applied as each tile is drawn."""
        GL = self.ctx.GL
        GL.glDisable(GL.GL_SCISSOR_TEST)
        for i in range(2):
            GL.glClearBufferfv(GL.GL_COLOR, i, np.zeros(4, dtype=np.float32))
        GL.glClearBufferfv(GL.GL_DEPTH, 0, np.ones(1, dtype=np.float32))

    def _use_geometry(self, paint: int, proj: np.ndarray, scene: dict) -> None:
        """Bind the geometry pass's program for ``paint`` (0: the palette only; 1, 2: the
        head's texture or vertex colours, ``#define PAINT``: a lock draw interpolates no
        colours it never uses) with the projection ``proj`` and the drawing's ``scene``
        (view, head_pose, normal_m, to_light, cam_pos)."""
        ctx, GL, style = self.ctx, self.ctx.GL, self.style
        prog = ctx.use("geometry", (("PAINT", int(paint)),))
        f32 = np.float32  # constants as numpy makes them from the reference's Python floats

        def matrix(name, m):
            fn = GL.glUniformMatrix4fv if len(m) == 4 else GL.glUniformMatrix3fv
            fn(ctx.loc(prog, name), 1, GL.GL_TRUE, np.asarray(m, dtype=f32))

        matrix("P", proj)
        matrix("V", scene["view"])
        matrix("head_pose", scene["head_pose"])
        matrix("head_normal_m", scene["normal_m"])
        GL.glUniform3fv(ctx.loc(prog, "to_light"), 1, np.asarray(scene["to_light"], dtype=f32))
        GL.glUniform3fv(ctx.loc(prog, "cam_pos"), 1, np.asarray(scene["cam_pos"], dtype=f32))
        textures = [("palette_tex", self.tex_palette)]
        if paint == 1:
            textures.append(("head_texture", self.tex_head_paint))
        self._bind(prog, tuple(textures))
        GL.glUniform1i(ctx.loc(prog, "bands"), int(style.bands))
        GL.glUniform1i(ctx.loc(prog, "specular"), int(bool(style.specular)))
        GL.glUniform1f(ctx.loc(prog, "code_scale"), f32(2.0 / 255.0))
        GL.glUniform1f(ctx.loc(prog, "highlight_scale"), f32(1.0 / 255.0))
        GL.glUniform1f(ctx.loc(prog, "shadow_threshold"), f32(style.shadow_threshold))
        GL.glUniform1f(ctx.loc(prog, "deep_threshold"), f32(style.deep_threshold))
        GL.glUniform1f(ctx.loc(prog, "highlight_threshold"), f32(1.0 - style.specular_width))
        GL.glUniform3fv(ctx.loc(prog, "tone_factors"), 4, head_tone_factors(style).astype(f32))

    @staticmethod
    def _projection(camera: Camera, r0: int, c0: int, rows: int, cols: int) -> np.ndarray:
        """(4, 4) float64: the full frame's pinhole with its principal point shifted into
        the window (r0, c0, rows, cols), as pyrender's IntrinsicsCamera makes it
        (_toon.CodeRenderer): the window's pixels are the frame's pixels there."""
        f = camera.focal_pixels()
        cx, cy = 0.5 * camera.width - c0, 0.5 * camera.height - r0
        proj = np.zeros((4, 4))
        proj[0, 0], proj[1, 1] = 2.0 * f / cols, 2.0 * f / rows
        proj[0, 2], proj[1, 2] = 1.0 - 2.0 * cx / cols, 2.0 * cy / rows - 1.0
        proj[3, 2] = -1.0
        proj[2, 2] = (Z_FAR + Z_NEAR) / (Z_NEAR - Z_FAR)
        proj[2, 3] = (2 * Z_FAR * Z_NEAR) / (Z_NEAR - Z_FAR)
        return proj

    # -- one drawing --------------------------------------------------------------------
    def render(
        self,
        vertices: np.ndarray,
        normals: np.ndarray,
        camera: Camera,
        head_pose: np.ndarray | None,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """One drawing: (height, width, 3) uint8, written into ``out`` when given (so a
        chunk's drawings are copied once, not twice).

        vertices, normals: (K, V, 3) float, world space (``ThicknessMeshes`` layout);
        camera: the supersampled frame's Camera; head_pose: (4, 4) float, head -> world
        """
        ctx = self.ctx
        ctx.make_current()
        GL = ctx.GL
        s, style = self.s, self.style
        pose = camera.gl_pose()
        light = np.asarray(style.light, dtype=np.float64)
        to_light = pose[:3, :3] @ light if style.light_space == "camera" else light
        verts = np.asarray(vertices, dtype=np.float64)
        tan = lock_tangents(verts, self.sides)
        lock_pos = verts.reshape(-1, 3).astype(np.float32)
        hp = np.eye(4) if head_pose is None else np.asarray(head_pose, dtype=np.float64)
        points = lock_pos
        if self._head_points is not None:
            points = np.concatenate([lock_pos, self._head_bounds(camera, pose, hp)])
        win = window(points, camera, pad=max(self.r_in, self.r_sil) + 4, align=s)
        r0, c0, rows, cols = win
        if out is None:
            out = np.empty_like(self.background)
        if rows == 0:
            out[...] = self.background
            return out
        # the background around the window (the window itself comes back from GL)
        top, bottom, left, right = r0 // s, (r0 + rows) // s, c0 // s, (c0 + cols) // s
        bg = self.background
        out[:top], out[bottom:] = bg[:top], bg[bottom:]
        out[top:bottom, :left], out[top:bottom, right:] = bg[top:bottom, :left], bg[top:bottom, right:]
        t = self._ensure_targets(cols, rows)

        pnt = np.empty((self.n_lock, 9), dtype=np.float32)
        pnt[:, 0:3] = lock_pos
        pnt[:, 3:6] = np.asarray(normals, dtype=np.float32).reshape(-1, 3)
        pnt[:, 6:9] = tan.reshape(-1, 3)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo_pnt)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, pnt.nbytes, pnt)

        view = np.linalg.inv(pose)
        normal_m = np.linalg.inv(hp[:3, :3]).T

        GL.glDisable(GL.GL_CULL_FACE)  # pyrender's double-sided material (the head; the locks: below)
        GL.glDisable(GL.GL_BLEND)

        # 1. geometry: the cel colour, the id and the inverse depth of the nearest
        # surface; the head first (drawn alone, or kept from an earlier drawing, and
        # copied in), then the locks over it
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthMask(GL.GL_TRUE)
        GL.glDepthFunc(GL.GL_LESS)
        scene = {"view": view, "head_pose": hp, "normal_m": normal_m, "to_light": to_light, "cam_pos": pose[:3, 3]}
        layer = None
        if self._head_points is not None:
            layer = self._head_layer(camera, pose, hp, lambda proj: self._use_geometry(self.paint, proj, scene))
        self._start_window(t, layer, r0, c0, rows, cols)
        GL.glViewport(0, 0, cols, rows)
        GL.glScissor(0, 0, cols, rows)  # the passes touch the window only
        GL.glEnable(GL.GL_SCISSOR_TEST)
        self._use_geometry(0, self._projection(camera, r0, c0, rows, cols), scene)  # locks: no head paint
        GL.glBindVertexArray(self.vao)
        # The locks are closed meshes, wound counter-clockwise seen from outside: with the
        # camera outside them and none cut by the near plane, a back face is never the
        # nearest surface, so culling them draws the same pixels from half the fragments.
        # Where a lock reaches the near plane its cut tube shows its inside, as the
        # reference's double-sided render does: no culling then.
        lock_depth = camera.project(lock_pos, np.float32)[1]  # the one camera core's depth
        if len(lock_depth) and lock_depth.min() > 1.01 * Z_NEAR:  # a margin for float32 rounding
            GL.glEnable(GL.GL_CULL_FACE)
            GL.glCullFace(GL.GL_BACK)
        GL.glDrawElements(GL.GL_TRIANGLES, self.n_lock_indices, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0))
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glDisable(GL.GL_DEPTH_TEST)
        GL.glBindVertexArray(ctx.empty_vao)

        # 2. the outline flags, per output column (the block's S pixels packed) and supersampled row
        oc, orow = cols // s, rows // s
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, t["fb_edges"])
        GL.glViewport(0, 0, oc, rows)
        GL.glScissor(0, 0, oc, rows)
        prog = ctx.use("edges", (("S", s),))
        self._bind(prog, (("surface_tex", t["surface"]),))
        GL.glUniform2i(ctx.loc(prog, "size"), cols, rows)
        GL.glUniform1f(ctx.loc(prog, "depth_edge"), np.float32(style.depth_edge))
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)

        # 3. the rows' half of the round dilation, per output column and supersampled row
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, t["fb_dilate"])
        prog = ctx.use("dilate", self._radii)
        self._bind(prog, (("edges_tex", t["edges"]),))
        GL.glUniform2i(ctx.loc(prog, "size"), cols, rows)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)

        # 4. the colours, the columns' half of the dilation, the ink and the box filter
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, t["fb_out"])
        GL.glViewport(0, 0, oc, orow)
        GL.glScissor(0, 0, oc, orow)
        prog = ctx.use("resolve", self._resolve_defines)
        self._bind(
            prog,
            (
                ("colour_tex", t["colour"]),
                ("near_tex", t["near"]),
                ("far_tex", t["far"]),
                ("background_tex", self.tex_background),
            ),
        )
        GL.glUniform2i(ctx.loc(prog, "size"), cols, rows)
        GL.glUniform2i(ctx.loc(prog, "origin"), c0 // s, r0 // s)
        GL.glUniform3fv(ctx.loc(prog, "ink"), 1, self._ink)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)
        GL.glBindVertexArray(0)

        # 5. only the output-sized window comes back
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, t["fb_out"])
        GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        # as RGB: Mesa drops the alpha faster than numpy copies three bytes of every four
        buf = GL.glReadPixels(0, 0, oc, orow, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        GL.glDisable(GL.GL_SCISSOR_TEST)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        img = np.frombuffer(buf, dtype=np.uint8).reshape(orow, oc, 3)
        out[top:bottom, left:right] = img[::-1]  # GL's rows start at the bottom
        return out

    def close(self) -> None:
        """Free this chunk's GL objects (the context stays, for the thread's next chunk)."""
        if self._objects is None:
            return
        try:
            self.ctx.make_current()
            GL = self.ctx.GL
            o = self._objects
            if o["framebuffers"]:
                GL.glDeleteFramebuffers(len(o["framebuffers"]), o["framebuffers"])
            if o["renderbuffers"]:
                GL.glDeleteRenderbuffers(len(o["renderbuffers"]), o["renderbuffers"])
            if o["textures"]:
                GL.glDeleteTextures(o["textures"])
            if o["buffers"]:
                GL.glDeleteBuffers(len(o["buffers"]), o["buffers"])
            GL.glDeleteVertexArrays(1, [self.vao])
        finally:
            self._objects = None
            self._targets, self._layer, self._bounds = {}, {}, {}
