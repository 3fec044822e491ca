"""Host wrapper of the OpenCL chain kernel (chain_aba.cl): packing, building, launching.

This module owns everything between numpy and the device: device choice and the fp64
check, building ``chain_aba.cl`` per (precision, lanes, links, features) and caching the
program, packing the model and the forcing program into a structure-of-arrays layout
(W chains per work item, one SIMD lane each, lanes innermost), and the frame loop: one
kernel launch advances every chain by one frame (all its substeps) and writes that frame's
joint state, world points, point velocities and boundary targets straight into the final
(chain-major, float64 where the device has fp64) host arrays; the next frame's launch is
queued before the progress callback runs for the previous one, so the device never waits
on the host, and cancelling takes effect at the next frame. The rest of the per-frame output
(head poses, the boundary springs) is assembled by ``_chain_model.assemble_result``, the same
code as the numpy reference, so both backends differ only in the integration itself.
A batch with colliders builds the kernel with its contact switches (``-DCONTACT=1``, the grid's
size, the number of capsules) and gets each link's clearance in its parameters, the grid as a
REAL buffer and the capsules, grid metadata and contact constants as a small one (``pack_colliders``);
a batch without builds exactly the kernel it had before contact existed.
pyopencl is imported softly: ``opencl_available()`` says whether there is a device.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from ._chain_model import (
    ChainBatch,
    ChainDrive,
    SimResult,
    assemble_result,
    boundary_propagator,
    check_run,
    check_state,
    initial_boundary_targets,
    qconj,
)

_KERNEL = Path(__file__).with_name("chain_aba.cl")
_NPL = 12
_NPC = 26
_CTX: dict = {}
_PROGRAMS: dict = {}
last_build_seconds = 0.0  # wall time of the most recent program build (0 when cached)


_DEVICE_LIST: list = []


def _devices():
    """Every visible OpenCL device (enumerated once per process: it takes ~20 ms)."""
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
        for p in cl.get_platforms():
            try:
                out.extend(p.get_devices())
            except Exception:
                continue
    except Exception:
        return []
    return out


def opencl_available() -> bool:
    """True when pyopencl imports and at least one OpenCL device is visible."""
    return bool(_devices())


def default_device():
    """The first CPU device (PoCL), else the first device. Raises RuntimeError if none."""
    import pyopencl as cl

    devs = _devices()
    if not devs:
        raise RuntimeError("no OpenCL device found (pip install pocl-binary-distribution gives a CPU one)")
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
    """contact: None, or (grid shape (NX, NY, NZ) or None, number of capsules)."""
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
    t = time.perf_counter()
    prog = cl.Program(ctx, _KERNEL.read_text()).build(options=opts)
    last_build_seconds = time.perf_counter() - t
    _PROGRAMS[key] = prog
    return prog


def pack_params(model: ChainBatch, drive: ChainDrive, lanes: int, dtype) -> np.ndarray:
    """Model and drive in the kernel's layout. -> (G, NL*NPL+26, lanes) array of dtype, G = ceil(B/lanes),
    NPL = 12, or 13 with contact (the clearance of each link's distal point).

    Written field by field straight into the lane layout (no (B, N) float64 intermediate);
    the padding lanes of the last group repeat the last chain.
    """
    B, L = model.n_chains, model.n_links
    G = -(-B // lanes)
    npl = _NPL + int(model.has_contact)
    out = np.empty((G, L * npl + _NPC, lanes), dtype=dtype)
    idx = None if G * lanes == B else np.minimum(np.arange(G * lanes), B - 1)

    def lanes_of(a):  # (B, ...) -> (G, lanes, ...)
        a = np.asarray(a)
        return (a if idx is None else a[idx]).reshape((G, lanes) + a.shape[1:])

    def link(f, a):  # a: (B, L) -> params f + NPL * i
        out[:, f : L * npl : npl, :] = lanes_of(a).transpose(0, 2, 1)

    half2 = (0.5 * model.link_lengths) ** 2
    link(0, model.link_lengths)
    link(1, model.masses)
    link(2, model.inertias[..., 0] + model.masses * half2)
    link(3, model.inertias[..., 1])
    link(4, model.inertias[..., 2] + model.masses * half2)
    link(5, model.stiffness)
    link(6, model.damping)
    rc = qconj(model.rest_rotations)
    for k in range(4):
        link(7 + k, rc[..., k])
    link(11, drive.link_weights)
    if model.has_contact:
        link(12, model.clearance[:, 1:])  # link i carries point i+1
    c0 = L * npl

    def chain(f, a):  # a: (B,) or (B, n) -> params c0 + f ...
        a = lanes_of(a)
        if a.ndim == 2:
            out[:, c0 + f, :] = a
        else:
            out[:, c0 + f : c0 + f + a.shape[2], :] = a.transpose(0, 2, 1)

    chain(0, model.root_positions)
    chain(3, drive.force)
    chain(6, drive.wind_velocity)
    chain(9, drive.drag)
    chain(10, drive.start)
    chain(11, drive.duration)
    chain(12, drive.gust_amplitude)
    chain(13, 2.0 * np.pi * drive.gust_frequency)
    chain(14, drive.gust_phase)
    chain(15, drive.head_rotation)
    chain(18, drive.head_translation)
    chain(21, drive.head_pivot)
    chain(24, drive.head_start)
    chain(25, np.where(drive.head_duration > 0, drive.head_duration, 1.0))
    return out


def pack_colliders(model: ChainBatch, dtype) -> tuple[np.ndarray, np.ndarray]:
    """The contact constants and solids for the kernel.

    -> col (8 + 8 C,) of dtype: grid origin (3), 1 / cell, cell, kc, cc, 0, then per capsule
    a (3), b - a (3), 1 / |b - a|^2 (0 for a sphere), radius; and sdf (NX*NY*NZ,) of dtype,
    the grid in C order (a single 0 without a grid).
    """
    c = model.colliders
    caps = np.asarray(c.capsules, dtype=np.float64).reshape(-1, 7)
    col = np.zeros(8 + 8 * len(caps))
    if c.has_sdf:
        col[0:3] = c.sdf_origin
        col[3] = 1.0 / c.sdf_cell
        col[4] = c.sdf_cell
    col[5], col[6] = model.contact_stiffness, model.contact_damping
    for k, cap in enumerate(caps):
        a, ab = cap[:3], cap[3:6] - cap[:3]
        den = float(ab @ ab)
        col[8 + 8 * k : 16 + 8 * k] = [*a, *ab, 1.0 / den if den > 0.0 else 0.0, cap[6]]
    sdf = np.ascontiguousarray(c.sdf, dtype=dtype).reshape(-1) if c.has_sdf else np.zeros(1, dtype)
    return col.astype(dtype), sdf


def _to_lanes(flat: np.ndarray, lanes: int, dtype) -> np.ndarray:
    """(B, N) -> (G, N, lanes), padding with copies of the last chain."""
    B = flat.shape[0]
    G = -(-B // lanes)
    pad = G * lanes - B
    if pad:
        flat = np.concatenate([flat, np.repeat(flat[-1:], pad, axis=0)], axis=0)
    return np.ascontiguousarray(flat.reshape(G, lanes, -1).transpose(0, 2, 1), dtype=dtype)


def simulate_opencl(
    model: ChainBatch,
    drive: ChainDrive,
    q0: np.ndarray,
    omega0: np.ndarray,
    *,
    dt: float,
    steps_per_frame: int,
    n_frames: int,
    precision: str = "float32",
    progress=None,
    device=None,
    lanes: int | None = None,
    scheme: str = "euler",
) -> SimResult:
    """The batch advanced on an OpenCL device; same contract as ``simulate_reference``.

    q0: (B, L, 4) float64, omega0: (B, L, 3) float64; precision "float32" or "float64" (the
    device must support fp64); lanes: chains per work item (SIMD lanes), default 16 for
    float32 and 8 for float64 (one AVX-512 register either way); device: a pyopencl Device,
    default ``default_device()``; scheme: "euler" (MuJoCo's Euler, HC16) or "midpoint" (no
    energy drift, twice the cost), as ``_aba_reference.step``. progress(fraction) is called as
    each frame completes (the next one already queued) and may raise to cancel. Returns a
    SimResult with float64 arrays (computed in `precision`); every chain's bits are independent
    of the other chains in the batch (chunked runs give the same bits as one run).
    """
    import pyopencl as cl

    if scheme not in ("euler", "midpoint"):
        raise ValueError(f"scheme: expected 'euler' or 'midpoint', got {scheme!r}")
    check_run(model, drive, dt, steps_per_frame, n_frames)
    q, om = check_state(model, q0, omega0)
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
    prog = _program(ctx, device, real, lanes, L, forcing, head, scheme == "midpoint", boundary, spring, contact)
    kernel = cl.Kernel(prog, "chain_steps")

    params = pack_params(model, drive, lanes, dtype)
    state = _to_lanes(np.concatenate([q, om], axis=2).reshape(B, L * 7), lanes, dtype)
    G = state.shape[0]
    mf = cl.mem_flags
    d_params = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=params)
    d_state = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=state)
    # the final host arrays, written by the kernel in place (zero copy on a CPU device)
    odt = np.float64 if _has_fp64(device) else np.float32
    F = n_frames
    host = {
        "pts": np.empty((B, F, L + 1, 3), odt),
        "vel": np.empty((B, F, L + 1, 3), odt),
        "q": np.empty((B, F, L, 4), odt),
        "w": np.empty((B, F, L, 3), odt),
    }
    if boundary:
        host["bnd"] = np.empty((B, F, L + 1, 2, 3), odt)
        boff = _to_lanes(model.boundary_offsets.reshape(B, -1), lanes, dtype)
        d_boff = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=boff)
    else:
        d_boff = cl.Buffer(ctx, mf.READ_ONLY, 64)
    if spring:  # e, e', previous target, its rate; the targets at t = 0 from the host
        nb = (L + 1) * 6
        sp0 = np.zeros((B, 4 * nb))
        sp0[:, 2 * nb : 3 * nb] = initial_boundary_targets(model, drive, q).reshape(B, nb)
        d_bsp = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=_to_lanes(sp0, lanes, dtype))
    else:
        d_bsp = cl.Buffer(ctx, mf.READ_WRITE, 64)
    if contact is not None:
        col, sdf = pack_colliders(model, dtype)
        d_col = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=col)
        d_sdf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=sdf)
    else:
        d_col = d_sdf = cl.Buffer(ctx, mf.READ_ONLY, 64)
    bufs = {k: cl.Buffer(ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR, hostbuf=v) for k, v in host.items()}
    d_bnd = bufs.get("bnd", cl.Buffer(ctx, mf.WRITE_ONLY, 64))
    g = model.gravity.astype(dtype)
    times = (np.arange(n_frames) + 1.0) * steps_per_frame * dt

    # every frame's length and spring propagator, before the device is busy (the same H repeats)
    Hs = np.diff(times, prepend=0.0)
    props: dict = {}
    if spring:
        for H in Hs:
            if H not in props:
                props[H] = boundary_propagator(model.boundary_stiffness, model.boundary_damping, H)

    def launch(f):
        H = Hs[f]
        P = props.get(H, np.eye(2))
        return kernel(
            queue,
            (G,),
            (1,),
            d_params,
            dtype(f * steps_per_frame * dt),
            dtype(dt),
            np.int32(steps_per_frame),
            g[0],
            g[1],
            g[2],
            d_state,
            np.int32(f),
            np.int32(F),
            np.int32(B),
            bufs["pts"],
            bufs["vel"],
            bufs["q"],
            bufs["w"],
            d_boff,
            d_bnd,
            d_bsp,
            dtype(H),
            dtype(P[0, 0]),
            dtype(P[0, 1]),
            dtype(P[1, 0]),
            dtype(P[1, 1]),
            d_col,
            d_sdf,
        )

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
        q,
        host["q"],
        host["w"],
        times,
        points=host["pts"],
        velocities=host["vel"],
        boundary_targets=None if spring else host.get("bnd"),
        boundary=host.get("bnd") if spring else None,
        checked=True,
    )
