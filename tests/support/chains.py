"""Chain batches for the simulator tests: random and forced batches, undamped locks, their energy,
Pinocchio twins, and colliders (spheres, capsules) to drop chains onto."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph.bench.hc16 import CONTACT_SPHERE, DT, hc16_batch
from hairgraph.types import Colliders
from hairgraph_nodes.sim._aba_opencl import opencl_available, simulate_opencl
from hairgraph_nodes.sim._aba_reference import simulate_reference
from hairgraph_nodes.sim._chain_model import (
    ChainBatch,
    ChainDrive,
    State,
    qconj,
    qexp,
    qlog,
    qmul,
    world_points_velocities,
)

needs_cl = pytest.mark.skipif(not opencl_available(), reason="no OpenCL device")


def random_batch(B, L, seed=0, *, k=(1e-4, 1e-3), c=(1e-6, 2e-5), r=1e-3, rest_scale=0.3):
    rng = np.random.default_rng(seed)
    ll = rng.uniform(0.01, 0.03, (B, L))
    m = rng.uniform(1e-4, 3e-4, (B, L))
    inertia = np.stack([m * ll**2 / 12, m * r**2 / 2 + 0 * ll, m * ll**2 / 12 * 1.3], -1)
    rest = qexp(rng.normal(size=(B, L, 3)) * rest_scale)
    return ChainBatch(
        ll,
        m,
        inertia,
        rng.uniform(*k, (B, L)),
        rng.uniform(*c, (B, L)),
        rest,
        rng.normal(size=(B, 3)) * 0.1,
        np.array([0.3, -9.81, 0.2]),
    )


def forced_drive(B, L, seed=1):
    rng = np.random.default_rng(seed)
    return ChainDrive(
        force=rng.normal(size=(B, 3)) * 2e-3,
        link_weights=rng.uniform(0, 1, (B, L)),
        wind_velocity=rng.normal(size=(B, 3)),
        drag=np.full(B, 1e-4),
        start=np.full(B, 0.01),
        duration=np.full(B, 0.1),
        gust_amplitude=np.full(B, 0.3),
        gust_frequency=np.full(B, 5.0),
        gust_phase=rng.uniform(0, 6, B),
        head_rotation=rng.normal(size=(B, 3)) * 0.5,
        head_translation=rng.normal(size=(B, 3)) * 0.05,
        head_pivot=rng.normal(size=(B, 3)) * 0.1,
        head_start=np.full(B, 0.02),
        head_duration=np.full(B, 0.15),
    )


def pin_model(pin, model, b):
    pm = pin.Model()
    parent = 0
    for i in range(model.n_links):
        pos = model.root_positions[b] if i == 0 else np.array([0, -model.link_lengths[b, i - 1], 0])
        jid = pm.addJoint(parent, pin.JointModelSpherical(), pin.SE3(np.eye(3), pos), f"j{i}")
        com = np.array([0, -model.link_lengths[b, i] / 2, 0])
        pm.appendBodyToJoint(
            jid, pin.Inertia(model.masses[b, i], com, np.diag(model.inertias[b, i])), pin.SE3.Identity()
        )
        parent = jid
    pm.gravity.linear = model.gravity
    return pm


def chain_energy(model, q, omega):
    """Total energy per chain (head still). q: (B, L, 4), omega: (B, L, 3) -> (B,)."""
    pts, vel, Rw = world_points_velocities(model, ChainDrive.none(model.n_chains, model.n_links), q, omega, 0.0)
    ww = np.cumsum(np.einsum("blij,blj->bli", Rw, omega), axis=1)
    c = -0.5 * model.link_lengths[..., None] * Rw[..., :, 1]
    vcom = vel[:, :-1] + np.cross(ww, c)
    xcom = pts[:, :-1] + c
    wl = np.einsum("blji,blj->bli", Rw, ww)
    ke = 0.5 * model.masses * (vcom**2).sum(-1) + 0.5 * (model.inertias * wl**2).sum(-1)
    pe = -model.masses * (xcom @ model.gravity)
    phi = qlog(qmul(qconj(model.rest_rotations), q))
    pe = pe + 0.5 * model.stiffness * (phi**2).sum(-1)
    return (ke + pe).sum(-1)


def lock_model(B, L, length, radius, k, density=0.02):
    """An undamped lock: solid-cylinder links (as hair.build_strands), realistic twist inertia m r^2/2."""
    ll = np.full((B, L), length)
    m = density * ll
    ixx = m * (3 * radius**2 + ll**2) / 12
    inertia = np.stack([ixx, 0.5 * m * radius**2, ixx], -1)
    return ChainBatch(
        ll, m, inertia, np.full((B, L), k), np.zeros((B, L)), np.tile([0, 0, 0, 1.0], (B, L, 1)),
        np.zeros((B, 3)), np.array([0, -9.81, 0]),
    )  # fmt: skip


def energy_drift(sim, model, dt, frames, spf, scale, **kw):
    """Max |E - E0| and |mean E(last 20 frames) - mean E(first 20)|, both over the swing energy."""
    B, L = model.n_chains, model.n_links
    rng = np.random.default_rng(3)
    q0 = qexp(rng.normal(size=(B, L, 3)) * scale)  # bend and twist every joint
    w0 = np.zeros((B, L, 3))
    res = sim(model, ChainDrive.none(B, L), State(q0, w0), dt=dt, steps_per_frame=spf, n_frames=frames, **kw)
    assert res.times[-1] == pytest.approx(10.0)  # 10 simulated seconds
    e0 = chain_energy(model, q0, w0)
    e = np.stack([chain_energy(model, res.q[:, f], res.omega[:, f]) for f in range(frames)], 1)
    # scale: the energy that can slosh between kinetic and potential
    swing = e0 - chain_energy(model, np.tile([0, 0, 0, 1.0], (B, L, 1)), w0)
    rel = np.abs(e - e0[:, None]) / np.abs(swing)[:, None]
    drift = np.abs(e[:, -20:].mean(1) - e[:, :20].mean(1)) / np.abs(swing)
    return rel.max(), drift.max()


NO_SDF = (np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0)


def spheres(*rows) -> Colliders:
    """Colliders of spheres/capsules given as (a (3), b (3), radius) rows."""
    caps = np.array([list(r) for r in rows], dtype=np.float64)
    return Colliders(*NO_SDF, caps, tuple(f"c{i}" for i in range(len(caps))))


BENCH_BALL = spheres([*CONTACT_SPHERE[0], *CONTACT_SPHERE[0], CONTACT_SPHERE[1]])


# the HC16 sphere and a capsule across the chains' swing
BALL_AND_BAR = spheres(
    [*CONTACT_SPHERE[0], *CONTACT_SPHERE[0], CONTACT_SPHERE[1]], [0.05, -0.15, -0.1, 0.05, -0.15, 0.1, 0.02]
)


def with_contact(model: ChainBatch, colliders, **kw) -> ChainBatch:
    return ChainBatch(**{**model.__dict__, "colliders": colliders, **kw})


def depth(points: np.ndarray, colliders: Colliders) -> np.ndarray:
    """How deep each point is inside the nearest solid (> 0 inside), m."""
    d, _ = colliders.signed_distance(points)
    return -d


def head_space(res) -> np.ndarray:
    """A SimResult's points in head space (the colliders' space). -> (B, F, L+1, 3) float64."""
    pose = res.head_pose
    return np.einsum("bfji,bfpj->bfpi", pose[..., :3, :3], res.points - pose[:, :, None, :3, 3])


def head_move_drive(B, L):
    d = ChainDrive.none(B, L).__dict__
    return ChainDrive(
        **{
            **d,
            "head_rotation": np.tile([0.0, 0.3, 0.5], (B, 1)),
            "head_translation": np.tile([0.02, 0.0, -0.01], (B, 1)),
            "head_pivot": np.tile([0.0, -0.1, 0.0], (B, 1)),
            "head_start": np.full(B, 0.01),
            "head_duration": np.full(B, 0.15),
        }
    )


def drop_onto(colliders, seconds, damping, *, backend, steps_per_frame=50):
    """HC16 start states (straight chains, horizontal to 30 degrees down) falling onto colliders."""
    model, drive, st = hc16_batch(14)
    m = with_contact(model, colliders, damping=np.full_like(model.damping, damping))
    sim = simulate_opencl if backend == "opencl" else simulate_reference
    extra = {"precision": "float64"} if backend == "opencl" else {}
    n = int(round(seconds / (DT * steps_per_frame)))
    return sim(m, drive, st, dt=DT, steps_per_frame=steps_per_frame, n_frames=n, **extra)
