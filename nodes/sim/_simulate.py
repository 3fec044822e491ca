"""The one entry point to the chain integrators: ``simulate(model, drive, state, backend=...)``.

This module owns the choice between the two implementations of ``_chain_model.Simulate`` (the
numpy reference ``_aba_reference.simulate_reference``, float64, and the OpenCL kernel
``_aba_opencl.simulate_opencl``, float32 or float64): callers name a backend instead of
importing one, and both get the same arguments (the model, the forcing, the start ``State``,
the time stepping, the scheme, a progress callback); the OpenCL options (precision, device,
lanes) pass through, and the numpy backend refuses them unless they say float64.
"""

from __future__ import annotations

from ._chain_model import ChainBatch, ChainDrive, SimResult, Simulate, State

BACKENDS = ("numpy", "opencl")


def integrator(backend: str) -> Simulate:
    """The simulate function of backend "numpy" or "opencl" (imported on first use)."""
    if backend == "numpy":
        from ._aba_reference import simulate_reference

        return simulate_reference
    if backend == "opencl":
        from ._aba_opencl import simulate_opencl

        return simulate_opencl
    raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")


def simulate(
    model: ChainBatch,
    drive: ChainDrive,
    state: State,
    *,
    backend: str = "numpy",
    dt: float,
    steps_per_frame: int,
    n_frames: int,
    scheme: str = "euler",
    progress=None,
    precision: str = "float64",
    **options,
) -> SimResult:
    """Advance state (B chains, at t = 0) n_frames * steps_per_frame steps of dt on backend.

    state: q (B, L, 4) float64, omega (B, L, 3) float64; precision: "float64", or "float32"
    on "opencl"; options: the OpenCL backend's device and lanes. Returns the SimResult
    (float64 arrays) of F = n_frames frames. Raises ValueError for a bad argument or a run
    that diverges.
    """
    run = integrator(backend)
    kw = dict(dt=dt, steps_per_frame=steps_per_frame, n_frames=n_frames, scheme=scheme, progress=progress)
    if backend == "opencl":
        return run(model, drive, state, precision=precision, **kw, **options)
    if precision != "float64" or options:
        bad = f"precision={precision!r}" if precision != "float64" else ", ".join(options)
        raise ValueError(f"backend 'numpy' runs in float64 only and takes no OpenCL options (got {bad})")
    return run(model, drive, state, **kw)
