"""Host wrapper of the OpenCL chain kernel (chain_aba.cl): packing, building, launching.

This module owns everything between numpy and the device: device choice and the fp64
check, building ``chain_aba.cl`` per (precision, lanes, links, features) and caching the
program, packing the model and the forcing program into a structure-of-arrays layout
(W chains per work item, one SIMD lane each, lanes innermost), and the frame loop: one
kernel launch advances every chain by one frame (all its substeps), the state is read back
and the progress callback runs between launches, so that cancelling takes effect at the
next frame. The per-frame outputs are assembled by ``_chain_model.assemble_result``, the
same code as the numpy reference, so both backends differ only in the integration itself.
pyopencl is imported softly: ``opencl_available()`` says whether there is a device.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from ._chain_model import ChainBatch, ChainDrive, SimResult, assemble_result, check_run, check_state, qconj

_KERNEL = Path(__file__).with_name("chain_aba.cl")
_NPL = 12
_NPC = 26
_CTX: dict = {}
_PROGRAMS: dict = {}
last_build_seconds = 0.0  # wall time of the most recent program build (0 when cached)


def _devices():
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


def _program(ctx, device, real: str, lanes: int, n_links: int, forcing: bool, head: bool, midpoint: bool = False):
    import pyopencl as cl

    global last_build_seconds
    key = (device.int_ptr, real, lanes, n_links, forcing, head, midpoint)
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
    ]
    if real == "double":
        opts.append("-DUSE_FP64")
    t = time.perf_counter()
    prog = cl.Program(ctx, _KERNEL.read_text()).build(options=opts)
    last_build_seconds = time.perf_counter() - t
    _PROGRAMS[key] = prog
    return prog


def pack_params(model: ChainBatch, drive: ChainDrive, lanes: int, dtype) -> np.ndarray:
    """Model and drive in the kernel's layout. -> (G, NL*12+26, lanes) array of dtype, G = ceil(B/lanes)."""
    B, L = model.n_chains, model.n_links
    half2 = (0.5 * model.link_lengths) ** 2
    per_link = np.empty((B, L, _NPL))
    per_link[..., 0] = model.link_lengths
    per_link[..., 1] = model.masses
    per_link[..., 2] = model.inertias[..., 0] + model.masses * half2
    per_link[..., 3] = model.inertias[..., 1]
    per_link[..., 4] = model.inertias[..., 2] + model.masses * half2
    per_link[..., 5] = model.stiffness
    per_link[..., 6] = model.damping
    per_link[..., 7:11] = qconj(model.rest_rotations)
    per_link[..., 11] = drive.link_weights
    ch = np.empty((B, _NPC))
    ch[:, 0:3] = model.root_positions
    ch[:, 3:6] = drive.force
    ch[:, 6:9] = drive.wind_velocity
    ch[:, 9] = drive.drag
    ch[:, 10] = drive.start
    ch[:, 11] = drive.duration
    ch[:, 12] = drive.gust_amplitude
    ch[:, 13] = 2.0 * np.pi * drive.gust_frequency
    ch[:, 14] = drive.gust_phase
    ch[:, 15:18] = drive.head_rotation
    ch[:, 18:21] = drive.head_translation
    ch[:, 21:24] = drive.head_pivot
    ch[:, 24] = drive.head_start
    ch[:, 25] = np.where(drive.head_duration > 0, drive.head_duration, 1.0)
    flat = np.concatenate([per_link.reshape(B, -1), ch], axis=1)
    return _to_lanes(flat, lanes, dtype)


def _to_lanes(flat: np.ndarray, lanes: int, dtype) -> np.ndarray:
    """(B, N) -> (G, N, lanes), padding with copies of the last chain."""
    B = flat.shape[0]
    G = -(-B // lanes)
    pad = G * lanes - B
    if pad:
        flat = np.concatenate([flat, np.repeat(flat[-1:], pad, axis=0)], axis=0)
    return np.ascontiguousarray(flat.reshape(G, lanes, -1).transpose(0, 2, 1), dtype=dtype)


def _from_lanes(arr: np.ndarray, B: int) -> np.ndarray:
    """(G, N, lanes) -> (B, N) float64."""
    G, N, lanes = arr.shape
    return arr.transpose(0, 2, 1).reshape(G * lanes, N)[:B].astype(np.float64)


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
    energy drift, twice the cost), as ``_aba_reference.step``. progress(fraction) is called after each frame's launch and
    may raise to cancel. Returns a SimResult with float64 arrays (computed in `precision`).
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
    ctx, queue = _context(device)
    prog = _program(ctx, device, real, lanes, L, forcing, head, scheme == "midpoint")
    kernel = cl.Kernel(prog, "chain_steps")

    params = pack_params(model, drive, lanes, dtype)
    state = _to_lanes(np.concatenate([q, om], axis=2).reshape(B, L * 7), lanes, dtype)
    G = state.shape[0]
    mf = cl.mem_flags
    d_params = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=params)
    d_state = cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=state)
    host_out = np.empty((G, 6 * (L + 1), lanes), dtype=dtype)
    d_out = cl.Buffer(ctx, mf.WRITE_ONLY, host_out.nbytes)
    g = model.gravity.astype(dtype)
    # raw per-frame copies in the device layout, converted once at the end
    raw_state = np.empty((n_frames,) + state.shape, dtype=dtype)
    raw_out = np.empty((n_frames,) + host_out.shape, dtype=dtype)
    times = np.empty(n_frames)
    for f in range(n_frames):
        t0 = f * steps_per_frame * dt
        kernel(
            queue,
            (G,),
            (1,),
            d_params,
            dtype(t0),
            dtype(dt),
            np.int32(steps_per_frame),
            g[0],
            g[1],
            g[2],
            d_state,
            d_out,
        )
        cl.enqueue_copy(queue, raw_state[f], d_state)
        cl.enqueue_copy(queue, raw_out[f], d_out)
        if not np.isfinite(raw_out[f].sum()):
            raise ValueError(f"simulation diverged in frame {f}: non-finite positions (forces too large for dt?)")
        times[f] = (f + 1) * steps_per_frame * dt
        if progress is not None:
            progress((f + 1) / n_frames)
    # (F, G, N, lanes) -> (B, F, N)
    st = raw_state.transpose(1, 3, 0, 2).reshape(G * lanes, n_frames, L, 7)[:B].astype(np.float64)
    pv = raw_out.transpose(1, 3, 0, 2).reshape(G * lanes, n_frames, L + 1, 6)[:B].astype(np.float64)
    return assemble_result(model, drive, q, st[..., :4], st[..., 4:], times, points=pv[..., :3], velocities=pv[..., 3:])
