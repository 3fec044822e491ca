"""The ``sim.batch`` node: every (design, lock) chain simulated at once into the motion database."""

from __future__ import annotations

import math

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.limits import check_memory
from hairgraph.types import HairModel, ImpulseDesigns, MotionDB

from ._chain_model import CONTACT_DAMPING, CONTACT_STIFFNESS, check_stability
from ._database import batch_drive, batch_model, cut_units, estimate_bytes, unit_starts
from ._simulate import simulate

FPS = 24.0
MEMORY_LIMIT_BYTES = 16 << 30


@node("sim.batch", version=2, category="Simulation")
class SimBatch:
    """Simulate every lock under every impulse design in one batch: the motion database.

    Each (design, lock) centerline is a chain of rigid links with ball joints, passive
    spring-dampers toward the rest pose, gravity, the design's forces and the head's
    prescribed motion (a moving base); forward dynamics by Featherstone's articulated-
    body algorithm, semi-implicit Euler with the joint damping implicit. The springs'
    rest poses make the modelled style the static equilibrium under gravity, so hair
    at rest keeps its shape and every design starts from it. The trajectories are cut
    into units of F frames at 24 fps. With ``contact`` the chains collide with the
    model's solids (the head's distance grid, the user's spheres and capsules): a
    penalty force at each link's end keeps it its clearance outside, and the database
    records the solids and clearances it was simulated against.
    """

    model = In(HairModel, doc="the sparse hair model: K locks of L links")
    impulses = In(ImpulseDesigns, doc="the D force designs")
    duration = Param(1.0, min=0.1, max=60.0, unit="s", doc="simulated time per design")
    frames_per_unit = Param(5, min=2, max=240, doc="frames in each database unit (the paper: about 5)")
    unit_stride = Param(5, min=1, max=240, doc="frames between the starts of consecutive units")
    substep = Param(1 / 1200, min=1e-5, max=1 / 240, scale="log", unit="s", doc="integration step")
    precision = Param("float32", choices=("float32", "float64"), doc="simulation precision (OpenCL)")
    backend = Param("auto", choices=("auto", "opencl", "numpy"), doc="auto: OpenCL when a device exists")
    scheme = Param(
        "euler",
        choices=("euler", "midpoint"),
        doc="euler: MuJoCo's semi-implicit Euler; midpoint: velocity terms at the midpoint, no energy drift, 2x cost",
    )
    contact = Param(True, doc="collide with the hair model's head and user colliders (when it has them)")
    contact_stiffness = Param(
        CONTACT_STIFFNESS,
        min=1.0,
        max=1e7,
        scale="log",
        unit="1/s^2",
        doc="contact spring per unit link mass (a resting lock sinks g / stiffness)",
    )
    contact_damping = Param(
        CONTACT_DAMPING, min=0.0, max=1e5, unit="1/s", doc="contact damping per unit link mass, normal velocity"
    )
    chunk_designs = Param(32, min=1, max=100_000, doc="designs per chunk of work (a task on a cluster)")
    db = Out(MotionDB, doc="S units x F frames x K locks")

    def compute(
        self,
        model,
        impulses,
        *,
        duration,
        frames_per_unit,
        unit_stride,
        substep,
        precision,
        backend,
        scheme,
        chunk_designs,
        ctx,
        contact=True,
        contact_stiffness=CONTACT_STIFFNESS,
        contact_damping=CONTACT_DAMPING,
    ):
        steps = max(1, round(1.0 / (FPS * substep)))
        dt = 1.0 / (FPS * steps)
        n_frames = int(round(duration * FPS))
        unit_starts(n_frames, frames_per_unit, unit_stride)  # refuse a too-short duration before any work
        D, K, L = impulses.n_designs, model.n_locks, model.n_links
        check_memory(
            estimate_bytes(D * K, L, n_frames),
            f"{D} designs x {K} locks x {n_frames} frames",
            "use fewer designs or a shorter duration",
            cap_bytes=MEMORY_LIMIT_BYTES,
        )
        for name in ("link_lengths", "masses", "stiffness", "damping"):
            if not np.all(np.isfinite(getattr(model, name))):
                raise NodeInputError(f"hair model: non-finite {name}")
        _refuse_extreme_forces(impulses, model)
        chains, start = batch_model(
            model,
            D,
            contact=bool(contact),
            contact_stiffness=float(contact_stiffness),
            contact_damping=float(contact_damping),
        )
        try:  # stability depends on the lock, not on the design: check one design's K chains
            check_stability(chains.subset(np.arange(K)), dt)
        except ValueError as e:
            raise NodeInputError(f"cannot integrate this hair model stably at substep {dt:.3g} s: {e}") from None
        drive = batch_drive(impulses, model)

        use = backend
        if backend in ("auto", "opencl"):
            from ._aba_opencl import opencl_available, unavailable_reason

            # the first run on a machine (or after a driver update) runs the device check
            ctx.progress(0.0, "choosing the OpenCL device (its kernel check runs once per machine and driver)")
            if opencl_available():
                use = "opencl"
            elif backend == "opencl":
                raise NodeInputError(f"backend 'opencl' asked for, but {unavailable_reason()}")
            else:
                ctx.warn(f"{unavailable_reason()}: using the numpy reference simulation (much slower)")
                use = "numpy"

        n_chunks = max(1, math.ceil(D / chunk_designs))
        bounds = np.linspace(0, D, n_chunks + 1).round().astype(int)
        chunks = [
            {
                "model": chains.subset(np.arange(a * K, b * K)),
                "drive": drive.subset(np.arange(a * K, b * K)),
                "state": start.subset(np.arange(a * K, b * K)),
                "dt": dt,
                "steps": steps,
                "n_frames": n_frames,
                "backend": use,
                "precision": precision,
                "scheme": scheme,
            }
            for a, b in zip(bounds[:-1], bounds[1:])
        ]
        parts = ctx.map(simulate_chunk, chunks, label="designs", message=f"{D * K} chains, {n_frames} frames ({use})")
        ran = precision if use == "opencl" else "float64"
        db = cut_units(
            parts,
            impulses,
            model,
            frames_per_unit=frames_per_unit,
            stride=unit_stride,
            fps=FPS,
            precision=ran,
            colliders=chains.colliders if chains.has_contact else None,
            clearance=chains.clearance[:K] if chains.has_contact else None,
        )
        if not (np.isfinite(db.points).all() and np.isfinite(db.velocities).all()):
            raise NodeInputError("the simulation produced non-finite positions: a design's forces are too strong")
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


def simulate_chunk(chunk: dict) -> dict:
    """One chunk of designs, simulated (module-level so a Dask worker can run it).

    chunk: model (ChainBatch), drive (ChainDrive), state (State: q (C, L, 4) float64, omega
        (C, L, 3) float64, the styled start at rest), dt, steps, n_frames, backend ("opencl" |
        "numpy"), precision, scheme
    returns: points, velocities (C, N, L+1, 3), boundary (C, N, L+1, 2, 3), head_pose
        (C, N, 4, 4), float64 arrays; the same bits whichever process runs it
    """
    kwargs = {
        "dt": chunk["dt"],
        "steps_per_frame": chunk["steps"],
        "n_frames": chunk["n_frames"],
        "scheme": chunk.get("scheme", "euler"),
    }
    backend = chunk["backend"]
    precision = chunk["precision"] if backend == "opencl" else "float64"
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is reported, not warned
            sim = simulate(
                chunk["model"], chunk["drive"], chunk["state"], backend=backend, precision=precision, **kwargs
            )
    except ValueError as e:
        raise NodeInputError(f"simulation failed: {e}") from None
    boundary = sim.boundary if sim.boundary is not None else np.repeat(sim.points[:, :, :, None], 2, axis=3)
    return {"points": sim.points, "velocities": sim.velocities, "boundary": boundary, "head_pose": sim.head_pose}
