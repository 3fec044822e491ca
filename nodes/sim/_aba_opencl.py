"""Host wrapper of the OpenCL chain kernel (chain_aba.cl): its memory layout, packing, building, launching.

This module owns everything between numpy and the device: device choice and the fp64
check; the kernel's memory layout, declared once as slot tables (``LINK_PARAMS``,
``CHAIN_PARAMS``, ``LINK_STATE``, ``CHAIN_STATE``, ``CONSTS``, ``CAPSULE``, ``FRAME``) from which
both the packing (``pack_lanes``, ``pack_consts``) and the kernel's offsets (``Layout.header``,
``#define`` lines prepended to the source) are generated, so the .cl file names fields but never
spells an offset; building ``chain_aba.cl`` per (precision, lanes, links, features) and caching
the program; and the frame loop: the per-chain parameters and state in a structure-of-arrays
layout (W chains per work item, one SIMD lane each, lanes innermost), the shared constants
(time step, gravity, contact constants and capsules, then each frame's start, length and
boundary-spring propagator) in one small buffer, and one kernel launch per frame that advances
every chain by all its substeps and writes that frame's joint state, world points, point
velocities and boundary targets straight into the final (chain-major, float64 where the device
has fp64) host arrays; the next frame's launch is queued before the progress callback runs for
the previous one, so the device never waits on the host, and cancelling takes effect at the next
frame. The rest of the per-frame output (head poses, the boundary springs without their own
state) is assembled by ``_chain_model.assemble_result``, the same code as the numpy reference,
so both backends differ only in the integration itself. Features a batch lacks (forcing, a head
move, boundary lines and their springs, contact with a grid or capsules) are compiled out and
their slots left out of the layout, so a batch without contact runs exactly the kernel it had
before contact existed. pyopencl is imported softly: ``opencl_available()`` says whether there
is a device.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._chain_model import (
    ChainBatch,
    ChainDrive,
    SimResult,
    State,
    assemble_result,
    boundary_propagator,
    check_run,
    initial_boundary_targets,
    qconj,
)

_KERNEL = Path(__file__).with_name("chain_aba.cl")
_CTX: dict = {}
_PROGRAMS: dict = {}
last_build_seconds = 0.0  # wall time of the most recent program build (0 when cached)


_DEVICE_LIST: list = []
_REJECTED: list[str] = []  # one line per visible device that could not build a kernel

# A device is usable only if it runs the chain kernel: a PoCL whose LLVM predates the host
# CPU lists a device that then fails. pyopencl's bundled PoCL 3.0 / LLVM 14 fails every
# build on a Zen 5 ("unknown target CPU 'generic'"), and on a Zen 4 builds trivial kernels
# but not the chain kernel, or aborts the process generating its code (and a process that
# built on it can abort at exit: "still have references to IRs"). So nothing is built here
# on a device before ``_opencl_check`` has tried it in a child process (once per machine
# and driver, remembered on disk); a device that fails is kept out of the choice, and
# another platform (Debian's pocl-opencl-icd) or the numpy backend is used instead.


def _devices():
    """Every visible OpenCL device that runs the chain kernel (asked once per process)."""
    if not _DEVICE_LIST:
        _DEVICE_LIST.append(_enumerate_devices())
    return _DEVICE_LIST[0]


def _enumerate_devices():
    try:
        import pyopencl as cl
    except Exception:
        return []
    out = []
    try:
        platforms = cl.get_platforms()
    except Exception:
        return []
    from ._opencl_check import device_verdict

    for pi, p in enumerate(platforms):
        try:
            devices = p.get_devices()
        except Exception:
            continue
        for di, d in enumerate(devices):
            why = device_verdict(d, pi, di)
            if why is None:
                out.append(d)
            else:
                platform = " ".join(p.version.split()[:4])  # "OpenCL 3.0 PoCL 3.0-rc2"
                _REJECTED.append(f"{d.name!r} ({platform}): {why}")
    return out


def opencl_available() -> bool:
    """True when pyopencl imports and at least one OpenCL device runs the chain kernel."""
    return bool(_devices())


def unavailable_reason() -> str:
    """Why ``opencl_available()`` is False, in one line ("" when it is True)."""
    if _devices():
        return ""
    if _REJECTED:
        return (
            "no OpenCL device runs the chain kernel: "
            + "; ".join(_REJECTED)
            + " (a PoCL older than this CPU: install Debian's pocl-opencl-icd)"
        )
    return "no OpenCL device found (pip install pocl-binary-distribution gives a CPU one)"


def default_device():
    """The first CPU device (PoCL) that builds a kernel, else the first such device.
    Raises RuntimeError if none."""
    import pyopencl as cl

    devs = _devices()
    if not devs:
        raise RuntimeError(unavailable_reason())
    cpus = [d for d in devs if d.type & cl.device_type.CPU]
    return (cpus or devs)[0]


def _context(device):
    import pyopencl as cl

    key = device.int_ptr
    if key not in _CTX:
        ctx = cl.Context([device])
        _CTX[key] = (ctx, cl.CommandQueue(ctx))
    return _CTX[key]


def _has_fp64(device) -> bool:
    return bool(device.double_fp_config)


# ---------------------------------------------------------------------------------------
# the kernel's memory layout: one set of slot tables, read by the packing below and by the
# kernel (as the #defines ``Layout.header`` generates); the .cl file spells no offset of its own
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Slot:
    """One named field of a kernel buffer.

    name: the kernel's name after the block's prefix (``PL_LEN``, ``PC_ROOT``, ``C_DT``);
    width: number of values, or a function of the build's ``dims`` (``L``, ``ncaps``);
    only: the build feature it exists in ("contact", "sdf", "boundary", "spring"), None: always;
    value: the host's source, ``value(model, drive, state)`` -> (B, L) / (B, L, width) float64
    for a link block, (B,) / (B, width) float64 for a chain block (None: set by the host code).
    """

    name: str
    width: int | Callable[[dict], int]
    doc: str
    only: str | None = None
    value: Callable | None = None


# per link, in each chain's parameters (derived on the host in float64, then cast to REAL)
LINK_PARAMS = (
    Slot("LEN", 1, "link length l, m", value=lambda m, d, s: m.link_lengths),
    Slot("M", 1, "mass m, kg", value=lambda m, d, s: m.masses),
    Slot("AXX", 1, "Ixx + m (l/2)^2: rigid inertia about the joint, link axes",
         value=lambda m, d, s: m.inertias[..., 0] + m.masses * (0.5 * m.link_lengths) ** 2),
    Slot("AYY", 1, "Iyy", value=lambda m, d, s: m.inertias[..., 1]),
    Slot("AZZ", 1, "Izz + m (l/2)^2", value=lambda m, d, s: m.inertias[..., 2] + m.masses * (0.5 * m.link_lengths) ** 2),
    Slot("K", 1, "joint spring k, N m / rad", value=lambda m, d, s: m.stiffness),
    Slot("C", 1, "joint damping c, N m s / rad", value=lambda m, d, s: m.damping),
    Slot("RX", 4, "conj(rest) x, y, z, w", value=lambda m, d, s: qconj(m.rest_rotations)),
    Slot("WT", 1, "link weight of the push force", value=lambda m, d, s: d.link_weights),
    Slot("CLR", 1, "clearance of the link's distal point, m", "contact", lambda m, d, s: m.clearance[:, 1:]),
)  # fmt: skip
# per chain, after the NL * NPL link block
CHAIN_PARAMS = (
    Slot("ROOT", 3, "root position, head space, m", value=lambda m, d, s: m.root_positions),
    Slot("FORCE", 3, "push force at link weight 1, N", value=lambda m, d, s: d.force),
    Slot("WIND", 3, "wind velocity, m/s", value=lambda m, d, s: d.wind_velocity),
    Slot("DRAG", 1, "drag, kg/s", value=lambda m, d, s: d.drag),
    Slot("START", 1, "impulse start, s", value=lambda m, d, s: d.start),
    Slot("DUR", 1, "impulse duration, s", value=lambda m, d, s: d.duration),
    Slot("GAMP", 1, "gust amplitude", value=lambda m, d, s: d.gust_amplitude),
    Slot("GFREQ", 1, "gust angular frequency 2 pi f, rad/s", value=lambda m, d, s: 2.0 * np.pi * d.gust_frequency),
    Slot("GPHASE", 1, "gust phase, rad", value=lambda m, d, s: d.gust_phase),
    Slot("HROT", 3, "head rotation vector, rad", value=lambda m, d, s: d.head_rotation),
    Slot("HTRANS", 3, "head translation, m", value=lambda m, d, s: d.head_translation),
    Slot("PIVOT", 3, "head pivot, m", value=lambda m, d, s: d.head_pivot),
    Slot("HSTART", 1, "head move start, s", value=lambda m, d, s: d.head_start),
    Slot("HDUR", 1, "head move duration, s (1 where none)",
         value=lambda m, d, s: np.where(d.head_duration > 0, d.head_duration, 1.0)),
    Slot("BOFF", lambda n: 6 * (n["L"] + 1), "boundary offsets (L+1, 2, 3), link frames, m", "boundary",
         lambda m, d, s: m.boundary_offsets.reshape(m.n_chains, -1)),
)  # fmt: skip
# per link, in each chain's state (read and written by every launch)
LINK_STATE = (
    Slot("Q", 4, "joint rotation x, y, z, w", value=lambda m, d, s: s.q),
    Slot("W", 3, "joint angular velocity, child frame, rad/s", value=lambda m, d, s: s.omega),
)
# per chain, after the NL * NSL link block: the boundary springs, (L+1) * 6 values each
_NB6 = lambda n: 6 * (n["L"] + 1)  # noqa: E731
CHAIN_STATE = (
    Slot("BE", _NB6, "boundary offset from its target e, m", "spring", lambda m, d, s: np.zeros((m.n_chains, 1))),
    Slot("BDE", _NB6, "its rate e', m/s", "spring", lambda m, d, s: np.zeros((m.n_chains, 1))),
    Slot("BPREV", _NB6, "the previous frame's target, m", "spring",
         lambda m, d, s: initial_boundary_targets(m, d, s.q).reshape(m.n_chains, -1)),
    Slot("BRATE", _NB6, "the previous frame's target rate, m/s", "spring", lambda m, d, s: np.zeros((m.n_chains, 1))),
)  # fmt: skip
# shared by every chain (scalars, not lanes): the run, the contact constants, the capsules, then
# one FRAME row per frame
CONSTS = (
    Slot("DT", 1, "time step, s"),
    Slot("GRAV", 3, "gravity, head space, m/s^2"),
    Slot("SDF_ORIGIN", 3, "the grid's node (0, 0, 0), head space, m", "sdf"),
    Slot("SDF_ICELL", 1, "1 / cell, 1/m", "sdf"),
    Slot("SDF_CELL", 1, "cell, m", "sdf"),
    Slot("KC", 1, "contact stiffness per unit link mass, 1/s^2", "contact"),
    Slot("CC", 1, "contact damping per unit link mass, 1/s", "contact"),
    Slot("CAPS", lambda n: n["ncaps"] * n["cap_size"], "the capsules, CAP_SIZE values each", "contact"),
)
CAPSULE = (
    Slot("A", 3, "end a, head space, m"),
    Slot("AB", 3, "b - a, m"),
    Slot("IAB2", 1, "1 / |b - a|^2 (0 for a sphere), 1/m^2"),
    Slot("R", 1, "radius, m"),
)
FRAME = (
    Slot("T0", 1, "the frame's start time, s"),
    Slot("H", 1, "the frame's length, s"),
    Slot("P", 4, "the boundary spring's propagator over H, row major (p00, p01, p10, p11)"),
)

# block: (slots, prefix of each offset, name of the block's size)
_BLOCKS = {
    "link_params": (LINK_PARAMS, "PL_", "NPL"),
    "chain_params": (CHAIN_PARAMS, "PC_", "NPC"),
    "link_state": (LINK_STATE, "SL_", "NSL"),
    "chain_state": (CHAIN_STATE, "SC_", "NSC"),
    "capsule": (CAPSULE, "CAP_", "CAP_SIZE"),
    "frame": (FRAME, "FR_", "FR_SIZE"),
    "consts": (CONSTS, "C_", "C_FRAMES"),
}


@dataclass(frozen=True)
class Layout:
    """Offsets of every buffer field for one build: features (the set of "contact", "sdf",
    "boundary", "spring" it has), L links, ncaps capsules.

    ``block(name)``: {slot name: (offset, width)} of the slots present in that block (a key of
    ``_BLOCKS``); ``size(name)``: the block's length in values. Chain g's parameter p lives at params[(g * NPARAM + p) * W + lane]
    with NPARAM = L * NPL + NPC (link i's slot at i * NPL + PL_x, the chain slots from L * NPL),
    the state likewise with NSTATE = L * NSL + NSC.
    """

    L: int
    features: frozenset
    ncaps: int = 0

    def _dims(self) -> dict:
        return {"L": self.L, "ncaps": self.ncaps, "cap_size": sum(s.width for s in CAPSULE)}

    def block(self, name: str) -> dict:
        slots = _BLOCKS[name][0]
        out, off, dims = {}, 0, self._dims()
        for s in slots:
            if s.only is not None and s.only not in self.features:
                continue
            w = s.width(dims) if callable(s.width) else s.width
            out[s.name] = (off, w)
            off += w
        return out

    def size(self, name: str) -> int:
        return sum(w for _, w in self.block(name).values())

    @property
    def n_params(self) -> int:
        return self.L * self.size("link_params") + self.size("chain_params")

    @property
    def n_state(self) -> int:
        return self.L * self.size("link_state") + self.size("chain_state")

    def defines(self) -> dict:
        """Every offset and size as the kernel's name -> int."""
        out = {}
        for name, (_, prefix, count) in _BLOCKS.items():
            for s, (off, _w) in self.block(name).items():
                out[prefix + s] = off
            out[count] = self.size(name)
        out["NPARAM"], out["NSTATE"] = self.n_params, self.n_state
        return out

    def header(self) -> str:
        """The generated #define lines the kernel is built with (prepended to chain_aba.cl)."""
        lines = ["// generated by _aba_opencl.Layout from its slot tables: do not edit"]
        for name, (slots, prefix, count) in _BLOCKS.items():
            docs = {slot.name: slot.doc for slot in slots}
            for field, (off, w) in self.block(name).items():
                lines.append(f"#define {prefix}{field} {off}  // ({w}) {docs[field]}")
            lines.append(f"#define {count} {self.size(name)}")
        lines += [f"#define NPARAM {self.n_params}", f"#define NSTATE {self.n_state}"]
        return "\n".join(lines) + "\n"


def pack_lanes(layout: Layout, link: str, chain: str, model, drive, state, lanes: int, dtype) -> np.ndarray:
    """One per-chain buffer (params or state) in the kernel's layout, from the blocks' value functions.

    -> (G, L * n_link + n_chain, lanes) array of dtype, G = ceil(B / lanes), lanes innermost;
    written slot by slot straight into the lane layout (no (B, N) float64 intermediate); the
    padding lanes of the last group repeat the last chain.
    """
    B, L = model.n_chains, model.n_links
    G = -(-B // lanes)
    lb, cb = layout.block(link), layout.block(chain)
    nl = layout.size(link)
    c0 = L * nl
    out = np.empty((G, c0 + layout.size(chain), lanes), dtype=dtype)
    idx = None if G * lanes == B else np.minimum(np.arange(G * lanes), B - 1)

    def lanes_of(a):  # (B, ...) -> (G, lanes, ...)
        a = np.asarray(a)
        return (a if idx is None else a[idx]).reshape((G, lanes) + a.shape[1:])

    slots = {s.name: s for s in _BLOCKS[link][0] + _BLOCKS[chain][0]}
    for name, (f, w) in lb.items():  # (B, L) or (B, L, w) -> link i's slot f + nl * i
        a = lanes_of(slots[name].value(model, drive, state))
        for k in range(w):
            out[:, f + k : c0 : nl, :] = (a if a.ndim == 3 else a[..., k]).transpose(0, 2, 1)
    for name, (f, w) in cb.items():  # (B,) or (B, w) -> c0 + f ...
        a = lanes_of(slots[name].value(model, drive, state))
        if a.ndim == 2:
            out[:, c0 + f, :] = a
        else:  # a width-1 source broadcasts (the zero blocks)
            out[:, c0 + f : c0 + f + w, :] = np.broadcast_to(a, (G, lanes, w)).transpose(0, 2, 1)
    return out


def pack_consts(layout: Layout, model: ChainBatch, dt: float, frames: np.ndarray, dtype) -> np.ndarray:
    """The shared scalars: CONSTS then one FRAME row per frame.

    frames: (F, FR_SIZE) float64, each frame's T0, H, P (4). -> (C_FRAMES + F * FR_SIZE,) array of dtype.
    """
    cb, capb = layout.block("consts"), layout.block("capsule")
    out = np.zeros(layout.size("consts") + frames.size)

    def put(name, v, base=0, block=cb):
        f, w = block[name]
        out[base + f : base + f + w] = v

    put("DT", dt)
    put("GRAV", model.gravity)
    if "contact" in layout.features:
        c = model.colliders
        if c.has_sdf:
            put("SDF_ORIGIN", c.sdf_origin)
            put("SDF_ICELL", 1.0 / c.sdf_cell)
            put("SDF_CELL", c.sdf_cell)
        put("KC", model.contact_stiffness)
        put("CC", model.contact_damping)
        ncap = layout.size("capsule")
        for k, cap in enumerate(np.asarray(c.capsules, dtype=np.float64).reshape(-1, 7)):
            a, ab = cap[:3], cap[3:6] - cap[:3]
            den = float(ab @ ab)
            base = cb["CAPS"][0] + k * ncap
            put("A", a, base, capb)
            put("AB", ab, base, capb)
            put("IAB2", 1.0 / den if den > 0.0 else 0.0, base, capb)
            put("R", cap[6], base, capb)
    out[layout.size("consts") :] = frames.reshape(-1)
    return out.astype(dtype)


# ---------------------------------------------------------------------------------------
# building and launching
# ---------------------------------------------------------------------------------------


def _program(
    ctx,
    device,
    real: str,
    lanes: int,
    n_links: int,
    forcing: bool,
    head: bool,
    midpoint: bool = False,
    boundary: bool = False,
    spring: bool = False,
    contact: tuple | None = None,
):
    """The built program and its Layout. contact: None, or (grid shape (NX, NY, NZ) or None, number of capsules)."""
    import pyopencl as cl

    global last_build_seconds
    out64 = _has_fp64(device)
    key = (device.int_ptr, real, lanes, n_links, forcing, head, midpoint, boundary, spring, out64, contact)
    if key in _PROGRAMS:
        last_build_seconds = 0.0
        return _PROGRAMS[key]
    opts = [
        f"-DREAL={real}",
        f"-DW={lanes}",
        f"-DNL={n_links}",
        f"-DFORCING={int(forcing)}",
        f"-DHEAD={int(head)}",
        f"-DMIDPOINT={int(midpoint)}",
        f"-DBOUNDARY={int(boundary)}",
        f"-DBSPRING={int(boundary and spring)}",
    ]
    if contact is not None:
        shape, ncaps = contact
        opts += ["-DCONTACT=1", f"-DCONTACT_SDF={int(shape is not None)}", f"-DNCAPS={int(ncaps)}"]
        if shape is not None:
            opts += [f"-DSDF_NX={shape[0]}", f"-DSDF_NY={shape[1]}", f"-DSDF_NZ={shape[2]}"]
    if real == "double":
        opts.append("-DUSE_FP64")
    else:
        # flush float denormals: a chain at rest makes inertia cross terms whose squares are
        # denormal (~1e-40), and x86 runs those through microcode, at half the speed overall
        opts.append("-cl-denorms-are-zero")
    if out64:
        opts.append("-DOUT_FP64")
    features = {"boundary"} if boundary else set()
    if boundary and spring:
        features.add("spring")
    if contact is not None:
        features.add("contact")
        if contact[0] is not None:
            features.add("sdf")
    layout = Layout(n_links, frozenset(features), 0 if contact is None else int(contact[1]))
    t = time.perf_counter()
    # -w: Debian's PoCL prints its compiler's warnings about the kernel to stderr ("79
    # warnings generated.") and pyopencl repeats them as a CompilerWarning: nothing a user
    # can act on, and a CLI's stderr is kept to one line per problem.
    opts.append("-w")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cl.CompilerWarning)
        prog = cl.Program(ctx, layout.header() + _KERNEL.read_text()).build(options=opts)
    last_build_seconds = time.perf_counter() - t
    _PROGRAMS[key] = (prog, layout)
    return prog, layout


def simulate_opencl(
    model: ChainBatch,
    drive: ChainDrive,
    state: State,
    *,
    dt: float,
    steps_per_frame: int,
    n_frames: int,
    scheme: str = "euler",
    progress=None,
    precision: str = "float32",
    device=None,
    lanes: int | None = None,
) -> SimResult:
    """The batch advanced on an OpenCL device (``_chain_model.Simulate``, as ``simulate_reference``).

    state: the State at t = 0 (q (B, L, 4) float64, omega (B, L, 3) float64); precision
    "float32" or "float64" (the device must support fp64); lanes: chains per work item (SIMD
    lanes), default 16 for float32 and 8 for float64 (one AVX-512 register either way); device:
    a pyopencl Device, default ``default_device()``; scheme: "euler" (MuJoCo's Euler, HC16) or
    "midpoint" (no energy drift, twice the cost), as ``_aba_reference.step``. progress(fraction)
    is called as each frame completes (the next one already queued) and may raise to cancel.
    Returns a SimResult with float64 arrays (computed in `precision`); every chain's bits are
    independent of the other chains in the batch (chunked runs give the same bits as one run).
    """
    import pyopencl as cl

    if scheme not in ("euler", "midpoint"):
        raise ValueError(f"scheme: expected 'euler' or 'midpoint', got {scheme!r}")
    check_run(model, drive, dt, steps_per_frame, n_frames)
    start = state.checked(model)
    if precision not in ("float32", "float64"):
        raise ValueError(f"precision: expected 'float32' or 'float64', got {precision!r}")
    device = device or default_device()
    if precision == "float64" and not device.double_fp_config:
        raise ValueError(f"precision='float64': OpenCL device {device.name!r} has no fp64 support")
    real, dtype = ("float", np.float32) if precision == "float32" else ("double", np.float64)
    if lanes is None:
        lanes = int(os.environ.get("HAIRGRAPH_CL_LANES", 16 if precision == "float32" else 8))
    if lanes not in (1, 2, 4, 8, 16):
        raise ValueError(f"lanes: expected 1, 2, 4, 8 or 16, got {lanes!r}")
    B, L = model.n_chains, model.n_links
    forcing = bool(np.any(drive.force != 0) or np.any(drive.drag != 0))
    head = bool(np.any(drive.head_rotation != 0) or np.any(drive.head_translation != 0))
    boundary = model.boundary_offsets is not None
    spring = boundary and model.boundary_stiffness > 0.0
    contact = None
    if model.has_contact:
        cm = model.colliders
        contact = (tuple(int(n) for n in cm.sdf.shape) if cm.has_sdf else None, cm.n_capsules)
    ctx, queue = _context(device)
    prog, layout = _program(ctx, device, real, lanes, L, forcing, head, scheme == "midpoint", boundary, spring, contact)
    kernel = cl.Kernel(prog, "chain_steps")

    # each frame's start, length and spring propagator, before the device is busy (the same H repeats)
    F = n_frames
    times = (np.arange(F) + 1.0) * steps_per_frame * dt
    Hs = np.diff(times, prepend=0.0)
    frames = np.zeros((F, layout.size("frame")))
    frames[:, layout.block("frame")["T0"][0]] = np.arange(F) * steps_per_frame * dt
    frames[:, layout.block("frame")["H"][0]] = Hs
    p0 = layout.block("frame")["P"][0]
    props: dict = {}
    for f, H in enumerate(Hs):
        if spring and H not in props:
            props[H] = boundary_propagator(model.boundary_stiffness, model.boundary_damping, H)
        frames[f, p0 : p0 + 4] = props.get(H, np.eye(2)).reshape(4)

    mf = cl.mem_flags

    def device_copy(a, flags=mf.READ_ONLY):
        return cl.Buffer(ctx, flags | mf.COPY_HOST_PTR, hostbuf=a)

    d_params = device_copy(pack_lanes(layout, "link_params", "chain_params", model, drive, start, lanes, dtype))
    d_state = device_copy(
        pack_lanes(layout, "link_state", "chain_state", model, drive, start, lanes, dtype), mf.READ_WRITE
    )
    d_consts = device_copy(pack_consts(layout, model, dt, frames, dtype))
    sdf = np.ascontiguousarray(model.colliders.sdf, dtype=dtype).reshape(-1) if "sdf" in layout.features else None
    d_sdf = device_copy(sdf) if sdf is not None else cl.Buffer(ctx, mf.READ_ONLY, 64)
    G = -(-B // lanes)
    # the final host arrays, written by the kernel in place (zero copy on a CPU device)
    odt = np.float64 if _has_fp64(device) else np.float32
    host = {
        "pts": np.empty((B, F, L + 1, 3), odt),
        "vel": np.empty((B, F, L + 1, 3), odt),
        "q": np.empty((B, F, L, 4), odt),
        "w": np.empty((B, F, L, 3), odt),
    }
    if boundary:
        host["bnd"] = np.empty((B, F, L + 1, 2, 3), odt)
    bufs = {k: cl.Buffer(ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR, hostbuf=v) for k, v in host.items()}
    d_bnd = bufs.get("bnd", cl.Buffer(ctx, mf.WRITE_ONLY, 64))

    def launch(f):
        run = cl.cltypes.make_int4(f, steps_per_frame, F, B)  # frame, substeps, frames, chains
        args = (d_params, d_consts, d_state, d_sdf, bufs["pts"], bufs["vel"], bufs["q"], bufs["w"], d_bnd, run)
        return kernel(queue, (G,), (1,), *args)

    try:
        ev = launch(0)
        for f in range(n_frames):
            nxt = launch(f + 1) if f + 1 < n_frames else None  # queued before the host waits
            ev.wait()
            if progress is not None:
                progress((f + 1) / n_frames)
            ev = nxt
    finally:
        queue.finish()  # the device may still write into the host arrays
    for k, buf in bufs.items():  # coherence (no copy where the device used the host memory)
        mapped, _ = cl.enqueue_map_buffer(queue, buf, cl.map_flags.READ, 0, host[k].shape, odt)
        if mapped.__array_interface__["data"][0] != host[k].__array_interface__["data"][0]:
            host[k][...] = mapped
        del mapped
    queue.finish()
    pts, vel = host["pts"], host["vel"]
    # the points and velocities are sums along the chain: any non-finite value reaches the tip
    bad = ~np.isfinite(pts[:, :, -1].sum(axis=(0, 2)) + vel[:, :, -1].sum(axis=(0, 2)))
    if np.any(bad):
        f = int(np.argmax(bad))
        raise ValueError(f"simulation diverged in frame {f}: non-finite positions (forces too large for dt?)")
    if odt != np.float64:
        host = {k: v.astype(np.float64) for k, v in host.items()}
    return assemble_result(
        model,
        drive,
        start.q,
        host["q"],
        host["w"],
        times,
        points=host["pts"],
        velocities=host["vel"],
        boundary_targets=None if spring else host.get("bnd"),
        boundary=host.get("bnd") if spring else None,
        checked=True,
    )
