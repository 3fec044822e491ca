"""The ``sim.batch`` node: every (design, lock) chain simulated at once into the motion database."""

from __future__ import annotations

import math

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types import HairModel, ImpulseDesigns, MotionDB

from ._chain_model import check_stability
from ._database import batch_drive, batch_model, cut_units, estimate_bytes, unit_starts

FPS = 24.0
MEMORY_LIMIT_BYTES = 16 << 30


def _available_memory() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return MEMORY_LIMIT_BYTES


@node("sim.batch", version=1, category="Simulation")
class SimBatch:
    """Simulate every lock under every impulse design in one batch: the motion database.

    Each (design, lock) centerline is a chain of rigid links with ball joints, passive
    spring-dampers toward the rest pose, gravity, the design's forces and the head's
    prescribed motion (a moving base); forward dynamics by Featherstone's articulated-
    body algorithm, semi-implicit Euler with the joint damping implicit. The springs'
    rest poses make the modelled style the static equilibrium under gravity, so hair
    at rest keeps its shape and every design starts from it. The trajectories are cut
    into units of F frames at 24 fps.
    """

    model = In(HairModel, doc="the sparse hair model: K locks of L links")
    impulses = In(ImpulseDesigns, doc="the D force designs")
    duration = Param(1.0, min=0.1, max=60.0, unit="s", doc="simulated time per design")
    frames_per_unit = Param(5, min=2, max=240, doc="frames in each database unit (the paper: about 5)")
    unit_stride = Param(5, min=1, max=240, doc="frames between the starts of consecutive units")
    substep = Param(1 / 1200, min=1e-5, max=1 / 240, scale="log", unit="s", doc="integration step")
    precision = Param("float32", choices=("float32", "float64"), doc="simulation precision (OpenCL)")
    backend = Param("auto", choices=("auto", "opencl", "numpy"), doc="auto: OpenCL when a device exists")
    db = Out(MotionDB, doc="S units x F frames x K locks")

    def compute(self, model, impulses, *, duration, frames_per_unit, unit_stride, substep, precision, backend, ctx):
        steps = max(1, round(1.0 / (FPS * substep)))
        dt = 1.0 / (FPS * steps)
        n_frames = int(round(duration * FPS))
        unit_starts(n_frames, frames_per_unit, unit_stride)  # refuse a too-short duration before any work
        D, K, L = impulses.n_designs, model.n_locks, model.n_links
        need = estimate_bytes(D * K, L, n_frames)
        avail = min(_available_memory(), MEMORY_LIMIT_BYTES)
        if need > 0.8 * avail:
            raise NodeInputError(
                f"{D} designs x {K} locks x {n_frames} frames needs about {need / 2**30:.1f} GiB, "
                f"more than the {0.8 * avail / 2**30:.1f} GiB this machine can give; use fewer designs or a shorter duration"
            )
        for name in ("link_lengths", "masses", "stiffness", "damping"):
            if not np.all(np.isfinite(getattr(model, name))):
                raise NodeInputError(f"hair model: non-finite {name}")
        _refuse_extreme_forces(impulses, model)
        chains, q0 = batch_model(model, D)
        try:  # stability depends on the lock, not on the design: check one design's K chains
            check_stability(chains.subset(np.arange(K)), dt)
        except ValueError as e:
            raise NodeInputError(f"cannot integrate this hair model stably at substep {dt:.3g} s: {e}") from None
        drive = batch_drive(impulses, model)
        omega0 = np.zeros((D * K, L, 3))

        use = backend
        if backend in ("auto", "opencl"):
            from ._aba_opencl import opencl_available

            if opencl_available():
                use = "opencl"
            elif backend == "opencl":
                raise NodeInputError("backend 'opencl' asked for, but no OpenCL device is available")
            else:
                ctx.warn("no OpenCL device found: using the numpy reference simulation (much slower)")
                use = "numpy"

        def progress(f):
            ctx.progress(f, f"{D * K} chains, {n_frames} frames ({use})")

        kwargs = {"dt": dt, "steps_per_frame": steps, "n_frames": n_frames, "progress": progress}
        try:
            with np.errstate(over="ignore", invalid="ignore"):  # divergence is reported below, not warned
                if use == "opencl":
                    from ._aba_opencl import simulate_opencl

                    sim = simulate_opencl(chains, drive, q0, omega0, precision=precision, **kwargs)
                    ran = precision
                else:
                    from ._aba_reference import simulate_reference

                    sim = simulate_reference(chains, drive, q0, omega0, **kwargs)
                    ran = "float64"
        except ValueError as e:
            raise NodeInputError(f"simulation failed: {e}") from None
        if not (np.all(np.isfinite(sim.points)) and np.all(np.isfinite(sim.velocities))):
            raise NodeInputError("the simulation produced non-finite positions: a design's forces are too strong")
        db = cut_units(
            sim, impulses, model, frames_per_unit=frames_per_unit, stride=unit_stride, fps=FPS, precision=ran
        )
        if not math.isfinite(float(np.abs(db.points).max())):
            raise NodeInputError("non-finite database")
        return {"db": db}


# A force more than this many times a link's weight accelerates a link by more than
# ~500 g: no hair design needs it, and it only ever ends in a diverged integration.
MAX_FORCE_OVER_WEIGHT = 500.0


def _refuse_extreme_forces(impulses: ImpulseDesigns, model: HairModel) -> None:
    weight = float(model.masses.min()) * 9.81
    force = impulses.magnitude * (impulses.kind == 2) * np.abs(impulses.weights).max(axis=1)
    wind = impulses.drag * impulses.magnitude * (impulses.kind == 0) * (1.0 + impulses.gust_amplitude)
    worst = np.maximum(force, wind)
    d = int(np.argmax(worst))
    if worst[d] > MAX_FORCE_OVER_WEIGHT * weight:
        raise NodeInputError(
            f"design {impulses.names[d]!r} pushes a link with {worst[d]:.3g} N, {worst[d] / weight:.0f} times its "
            f"weight; at most {MAX_FORCE_OVER_WEIGHT:.0f} times can be simulated"
        )
