"""The simulation core: ABA vs Pinocchio, physics checks, OpenCL vs numpy, MuJoCo agreement, refusals."""

from __future__ import annotations

import re

import numpy as np
import pytest

from hairgraph_nodes.sim._aba_opencl import opencl_available, simulate_opencl
from hairgraph_nodes.sim._aba_reference import forward_dynamics, simulate_reference
from hairgraph_nodes.sim._chain_model import (
    ChainBatch,
    ChainDrive,
    State,
    check_stability,
    equilibrium_rest_rotations,
    link_points,
    link_world_rotations,
    qconj,
    qexp,
    qlog,
    qmat,
    qmul,
    styled_state,
    world_points_velocities,
)
from hairgraph_nodes.sim._hc16 import DT, hc16_batch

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


# ---------------------------------------------------------------------------- Pinocchio


def _pin_model(pin, model, b):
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


@pytest.mark.parametrize("L", [16, 32])
@pytest.mark.parametrize("implicit_dt", [0.0, DT])
def test_forward_dynamics_matches_pinocchio(L, implicit_dt):
    pin = pytest.importorskip("pinocchio")
    B = 3
    # without the implicit term a 1 mm rod's twist axis (m r^2/2 ~ 1e-11) makes M ill-conditioned
    # (cond ~ 1e8): two exact algorithms then differ by cond * eps, so use a thicker rod there
    model = random_batch(B, L, seed=L, r=1e-3 if implicit_dt else 5e-3)
    rng = np.random.default_rng(7)
    q = qexp(rng.normal(size=(B, L, 3)) * 0.5)
    w = rng.normal(size=(B, L, 3)) * 3
    ours = forward_dynamics(model, q, w, implicit_dt=implicit_dt)
    for b in range(B):
        pm = _pin_model(pin, model, b)
        # our implicit damping term dt*c*I in D_i is Pinocchio's joint armature
        pm.armature = np.repeat(implicit_dt * model.damping[b], 3)
        tau = -model.stiffness[b, :, None] * qlog(qmul(qconj(model.rest_rotations[b]), q[b]))
        tau = tau - model.damping[b, :, None] * w[b]
        a = pin.aba(pm, pm.createData(), q[b].ravel(), w[b].ravel(), tau.ravel())
        rel = np.abs(a - ours[b].ravel()).max() / np.abs(a).max()
        # backward error: our accelerations through Pinocchio's inverse dynamics (armature included)
        f = pin.rnea(pm, pm.createData(), q[b].ravel(), w[b].ravel(), ours[b].ravel())
        backward = np.abs(f - tau.ravel()).max() / np.abs(tau).max()
        assert backward < 1e-8, backward
        # forward error: 1e-9 for the system the integrator solves (M + dt c I); the bare M of a
        # 32-link thin chain has cond ~ 1e8 and two exact ABAs differ by up to ~4e-7 there (the backward error above is the check)
        assert rel < (1e-9 if implicit_dt or L <= 16 else 1e-6), rel


# ---------------------------------------------------------------------------- physics


def test_single_link_pendulum_period():
    ln, m = 0.05, 1e-3
    inertia = np.array([[[m * ln * ln / 12, m * 1e-6, m * ln * ln / 12]]])
    model = ChainBatch(
        [[ln]], [[m]], inertia, [[0.0]], [[0.0]], [[[0, 0, 0, 1.0]]], np.zeros((1, 3)), np.array([0, -9.81, 0])
    )
    th0 = 0.01
    q0 = qexp(np.array([[[0, 0, th0]]]))
    dt = 1 / 2400
    res = simulate_reference(model, ChainDrive.none(1, 1), State.at_rest(q0), dt=dt, steps_per_frame=1, n_frames=2400)
    angle = qlog(res.q[0, :, 0])[:, 2]
    t = res.times
    # zero crossings (linearly interpolated), half a period apart
    idx = np.nonzero(np.sign(angle[:-1]) != np.sign(angle[1:]))[0]
    tz = t[idx] - angle[idx] * (t[idx + 1] - t[idx]) / (angle[idx + 1] - angle[idx])
    assert len(tz) >= 4
    period = 2 * np.diff(tz).mean()
    theory = 2 * np.pi * np.sqrt((m * ln * ln / 12 + m * ln * ln / 4) / (m * 9.81 * ln / 2))
    assert abs(period / theory - 1) < 0.005, (period, theory)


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


def _energy_drift(sim, model, dt, frames, spf, scale, **kw):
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


def test_energy_function_matches_pinocchio():
    pin = pytest.importorskip("pinocchio")
    model = random_batch(2, 5, seed=2)
    rng = np.random.default_rng(0)
    q = qexp(rng.normal(size=(2, 5, 3)) * 0.5)
    w = rng.normal(size=(2, 5, 3))
    e = chain_energy(model, q, w)
    for b in range(2):
        pm = _pin_model(pin, model, b)
        d = pm.createData()
        ke = pin.computeKineticEnergy(pm, d, q[b].ravel(), w[b].ravel())
        pe = pin.computePotentialEnergy(pm, d, q[b].ravel())
        phi = qlog(qmul(qconj(model.rest_rotations[b]), q[b]))
        spring = 0.5 * (model.stiffness[b] * (phi**2).sum(-1)).sum()
        assert abs(e[b] - (ke + pe + spring)) < 1e-12 * abs(ke), (e[b], ke + pe + spring)


def test_undamped_chain_keeps_energy_numpy():
    # a limp 16 cm lock in 2 links, 5 mm thick (twist inertia m r^2/2), swinging under gravity;
    # fastest mode ~30 rad/s, so dt w ~ 0.02 and symplectic Euler's energy oscillation is < 1%
    model = lock_model(2, 2, 0.08, 5e-3, 5e-6)
    rel, drift = _energy_drift(simulate_reference, model, 1 / 1600, 200, 80, 0.3, scheme="midpoint")
    print(f"numpy energy error {rel:.3g}, drift {drift:.3g}")
    assert rel < 0.01 and drift < 0.002


@needs_cl
def test_undamped_chain_keeps_energy_opencl():
    # an 8 cm lock in 4 links of 2 cm, 3 mm thick, springs 2e-4 N m/rad: twist mode ~670 rad/s
    # (the stiff one), bending ~240 rad/s; dt = 1/19200 s puts dt w at 0.035
    model = lock_model(4, 4, 0.02, 3e-3, 2e-4)
    rel, drift = _energy_drift(simulate_opencl, model, 1 / 19200, 240, 800, 0.1, precision="float64", scheme="midpoint")
    print(f"opencl f64 4-link energy error {rel:.3g}, drift {drift:.3g}")
    assert rel < 0.01 and drift < 0.002
    # the cause of the drift: MuJoCo's Euler (velocity-product terms explicit) on the same chain
    rel_e, drift_e = _energy_drift(simulate_opencl, model, 1 / 19200, 240, 800, 0.1, precision="float64")
    print(f"  with scheme='euler': energy error {rel_e:.3g}, drift {drift_e:.3g}")
    assert drift_e > 0.05


def test_equilibrium_rest_rotations_hold_the_style():
    B, L = 2, 6
    rng = np.random.default_rng(5)
    # a styled curl: world link orientations bending progressively
    ang = np.cumsum(rng.uniform(0.1, 0.4, (B, L)), axis=1)
    world = qexp(np.stack([np.zeros((B, L)), np.zeros((B, L)), ang], -1))
    ll = np.full((B, L), 0.02)
    m = np.full((B, L), 2e-4)
    inertia = np.stack([m * ll**2 / 12, m * 1e-6 / 2, m * ll**2 / 12], -1)
    base = ChainBatch(
        ll, m, inertia, np.full((B, L), 1e-3), np.full((B, L), 2e-5), np.tile([0, 0, 0, 1.0], (B, L, 1)),
        np.zeros((B, 3)), np.array([0, -9.81, 0]),
    )  # fmt: skip
    q = styled_state(base, world)
    np.testing.assert_allclose(link_world_rotations(q), qmat(world), atol=1e-12)
    rest = equilibrium_rest_rotations(base, q)
    model = ChainBatch(**{**base.__dict__, "rest_rotations": rest})
    p0 = link_points(model, q)
    res = simulate_reference(model, ChainDrive.none(B, L), State.at_rest(q), dt=DT, steps_per_frame=100, n_frames=12)
    motion = np.abs(res.points - p0[:, None]).max()
    assert motion < 1e-9, motion
    # without the equilibrium rest pose the same chain sags
    res2 = simulate_reference(base, ChainDrive.none(B, L), State.at_rest(q), dt=DT, steps_per_frame=100, n_frames=1)
    assert np.abs(res2.points - p0[:, None]).max() > 1e-3


def test_equilibrium_refuses_weak_springs():
    model, _, st = hc16_batch(3)
    q0 = st.q
    weak = ChainBatch(**{**model.__dict__, "stiffness": np.full((3, 16), 1e-7)})
    with pytest.raises(ValueError, match="chain 0, joint 0"):
        equilibrium_rest_rotations(weak, q0)


# ---------------------------------------------------------------------------- OpenCL


@needs_cl
def test_opencl_matches_numpy_with_forcing():
    B, L = 19, 16  # not a multiple of the lane count: padding is exercised
    model = random_batch(B, L, seed=11)
    drive = forced_drive(B, L)
    rng = np.random.default_rng(2)
    q0 = qexp(rng.normal(size=(B, L, 3)) * 0.1)
    w0 = rng.normal(size=(B, L, 3))
    kw = dict(dt=DT, steps_per_frame=50, n_frames=3)
    ref = simulate_reference(model, drive, State(q0, w0), **kw)
    assert np.abs(ref.points[:, -1] - ref.points[:, 0]).max() > 0.01  # the forcing does something
    for lanes in (1, 8):
        r64 = simulate_opencl(model, drive, State(q0, w0), precision="float64", lanes=lanes, **kw)
        assert np.abs(r64.points - ref.points).max() < 1e-9
        assert np.abs(r64.velocities - ref.velocities).max() < 1e-7
        np.testing.assert_allclose(r64.head_pose, ref.head_pose)
    r32 = simulate_opencl(model, drive, State(q0, w0), precision="float32", **kw)
    err = np.linalg.norm(r32.points[:, :, -1] - ref.points[:, :, -1], axis=-1).max()
    print(f"float32 vs float64 tip error after 3 frames: {err:.3g} m")
    assert err < 1e-4


@needs_cl
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_opencl_chain_bits_independent_of_lane_neighbours(precision):
    # chain 3 spins fast enough (dt |omega| > 0.5 rad) to take qexp's library path; its lane
    # neighbours must keep the bits they get alone (chunked runs rely on it)
    B, L = 16, 8
    model = random_batch(B, L, seed=3)
    drive = forced_drive(B, L)
    q0 = qexp(np.random.default_rng(4).normal(size=(B, L, 3)) * 0.1)
    w0 = np.zeros((B, L, 3))
    w0[3, :, 1] = 800.0
    kw = dict(dt=DT, steps_per_frame=3, n_frames=2, precision=precision)
    together = simulate_opencl(model, drive, State(q0, w0), **kw)
    for b in (0, 2, 15):
        alone = simulate_opencl(model.subset([b]), drive.subset([b]), State(q0[[b]], w0[[b]]), **kw)
        assert np.array_equal(alone.points[0], together.points[b])
        assert np.array_equal(alone.q[0], together.q[b])


@needs_cl
def test_opencl_float32_matches_numpy_with_soft_boundary():
    B, L = 5, 6
    model = random_batch(B, L, seed=6)
    off = np.zeros((B, L + 1, 2, 3))
    off[..., 0, 0], off[..., 1, 0] = -0.004, 0.004
    soft = ChainBatch(
        **{**model.__dict__, "boundary_offsets": off, "boundary_stiffness": 400.0, "boundary_damping": 5.0}
    )
    drive = forced_drive(B, L)
    q0 = qexp(np.zeros((B, L, 3)))
    w0 = np.zeros((B, L, 3))
    kw = dict(dt=DT, steps_per_frame=20, n_frames=4)
    ref = simulate_reference(soft, drive, State(q0, w0), **kw)
    r32 = simulate_opencl(soft, drive, State(q0, w0), precision="float32", **kw)
    assert r32.boundary.dtype == np.float64 and r32.points.dtype == np.float64
    assert np.abs(r32.boundary - ref.boundary).max() < 1e-5
    assert np.abs(r32.points - ref.points).max() < 1e-5
    np.testing.assert_allclose(r32.head_pose, ref.head_pose, atol=1e-6)


@needs_cl
def test_opencl_progress_and_cancel():
    model, drive, st = hc16_batch(16)
    seen = []
    simulate_opencl(model, drive, st, dt=DT, steps_per_frame=5, n_frames=4, progress=seen.append)
    assert seen == [0.25, 0.5, 0.75, 1.0]

    def cancel(frac):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate_opencl(model, drive, st, dt=DT, steps_per_frame=5, n_frames=4, progress=cancel)


def test_boundary_lines_follow_and_agree():
    B, L = 3, 5
    model = random_batch(B, L, seed=4)
    off = np.zeros((B, L + 1, 2, 3))
    off[..., 0, 0], off[..., 1, 0] = -0.004, 0.004
    drive = forced_drive(B, L)
    q0 = qexp(np.zeros((B, L, 3)))
    w0 = np.zeros((B, L, 3))
    kw = dict(dt=DT, steps_per_frame=20, n_frames=6)
    rigid = ChainBatch(**{**model.__dict__, "boundary_offsets": off})
    r = simulate_reference(rigid, drive, State(q0, w0), **kw)
    width = np.linalg.norm(r.boundary[..., 0, :] - r.boundary[..., 1, :], axis=-1)
    np.testing.assert_allclose(width, 0.008, atol=1e-12)
    soft = ChainBatch(
        **{**model.__dict__, "boundary_offsets": off, "boundary_stiffness": 400.0, "boundary_damping": 5.0}
    )
    r2 = simulate_reference(soft, drive, State(q0, w0), **kw)
    lag = np.abs(r2.boundary - r.boundary).max()
    assert np.all(np.isfinite(r2.boundary)) and 0 < lag < 0.2
    if opencl_available():
        r3 = simulate_opencl(soft, drive, State(q0, w0), precision="float64", **kw)
        assert np.abs(r3.boundary - r2.boundary).max() < 1e-9


# ---------------------------------------------------------------------------- MuJoCo


def test_mujoco_agreement_hc16():
    pytest.importorskip("mujoco")
    from hairgraph_nodes.sim._hc16 import mujoco_rollout

    model, drive, st = hc16_batch(7)
    q0, w0 = st.q, st.omega
    qm, _ = mujoco_rollout(model, q0, 250, DT, threads=1)
    tip_mj = link_points(model, qm)[:, -1]
    ref = simulate_reference(model, drive, State(q0, w0), dt=DT, steps_per_frame=50, n_frames=5)
    err = np.linalg.norm(ref.points[:, -1, -1] - tip_mj, axis=-1).max()
    assert err < 1e-6, err
    assert np.abs(ref.points[:, -1, -1] - ref.points[:, 0, -1]).max() > 1e-3  # it did move
    if opencl_available():
        r64 = simulate_opencl(model, drive, State(q0, w0), dt=DT, steps_per_frame=50, n_frames=5, precision="float64")
        err64 = np.linalg.norm(r64.points[:, -1, -1] - tip_mj, axis=-1).max()
        print(f"OpenCL f64 vs MuJoCo tip: {err64:.3g} m, numpy vs MuJoCo: {err:.3g} m")
        assert err64 < 1e-6


# ---------------------------------------------------------------------------- refusals


def test_check_stability_accepts_hc16_refuses_unstable():
    model, *_ = hc16_batch(4)
    check_stability(model, DT)
    with pytest.raises(ValueError, match="unstable: chain 0, link"):
        check_stability(model, 1 / 10)
    undamped = ChainBatch(**{**model.__dict__, "damping": np.zeros((4, 16))})  # thin twist axis, no damping
    with pytest.raises(ValueError, match="y axis"):
        check_stability(undamped, DT)
    d = ChainDrive.none(4, 16)
    with pytest.raises(ValueError, match="unstable"):
        simulate_reference(model, d, State.at_rest(np.tile([0, 0, 0, 1.0], (4, 16, 1))), dt=1 / 10,
                           steps_per_frame=1, n_frames=1)  # fmt: skip


def test_check_stability_refuses_unresolved_light_modes():
    # the undamped lock of the energy test: twist ~670 rad/s, accepted where dt w <= 0.25
    model = lock_model(2, 4, 0.02, 3e-3, 2e-4)
    check_stability(model, 1 / 4800)  # dt w = 0.14
    with pytest.raises(ValueError, match="y axis.*lightly damped"):
        check_stability(model, 1 / 1200)  # dt w = 0.56: linearly stable, but diverges
    # the same lock with hair-like damping is overdamped at link scale and accepted at 1/1200
    check_stability(ChainBatch(**{**model.__dict__, "damping": np.full((2, 4), 1e-4)}), 1 / 1200)


def test_non_finite_inputs_are_refused():
    model, drive, st = hc16_batch(2)
    q0, w0 = st.q, st.omega
    bad = model.masses.copy()
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"ChainBatch.masses: non-finite value at index \(1, 3\)"):
        ChainBatch(**{**model.__dict__, "masses": bad})
    f = drive.force.copy()
    f[0, 0] = np.inf
    with pytest.raises(ValueError, match="ChainDrive.force"):
        ChainDrive(**{**drive.__dict__, "force": f})
    w = w0.copy()
    w[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="omega0"):
        simulate_reference(model, drive, State(q0, w), dt=DT, steps_per_frame=1, n_frames=1)
    with pytest.raises(ValueError, match="link_lengths"):
        ChainBatch(**{**model.__dict__, "link_lengths": -model.link_lengths})


@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_extreme_forces_finite_or_clear_error(backend):
    if backend == "opencl" and not opencl_available():
        pytest.skip("no OpenCL device")
    model, _, st = hc16_batch(4)
    drive = ChainDrive(**{**ChainDrive.none(4, 16).__dict__, "force": np.full((4, 3), 1e6), "duration": np.ones(4)})
    sim = simulate_reference if backend == "numpy" else simulate_opencl
    try:
        res = sim(model, drive, st, dt=DT, steps_per_frame=50, n_frames=2)
    except ValueError as e:
        assert "diverged" in str(e)
    else:
        assert np.all(np.isfinite(res.points)) and np.all(np.isfinite(res.velocities))


# ---------------------------------------------------------------------------- layout, State, simulate


@pytest.mark.parametrize(
    "features, ncaps", [((), 0), (("boundary",), 0), (("boundary", "spring", "contact", "sdf"), 3), (("contact",), 2)]
)
def test_kernel_layout_is_generated_from_one_table(features, ncaps):
    from pathlib import Path

    from hairgraph_nodes.sim import _aba_opencl as aocl

    L = 5
    lay = aocl.Layout(L, frozenset(features), ncaps)
    d = lay.defines()
    # every block's slots tile it without gaps or overlaps, in table order
    for name in ("link_params", "chain_params", "link_state", "chain_state", "capsule", "frame", "consts"):
        slots = sorted(lay.block(name).values())
        assert [o for o, _ in slots] == list(np.cumsum([0] + [w for _, w in slots])[:-1])
    assert d["NPARAM"] == L * d["NPL"] + d["NPC"] and d["NSTATE"] == L * d["NSL"] + d["NSC"]
    assert ("PL_CLR" in d) == ("contact" in features) and ("PC_BOFF" in d) == ("boundary" in features)
    assert ("SC_BE" in d) == ("spring" in features) and ("C_SDF_CELL" in d) == ("sdf" in features)
    if "contact" in features:
        assert lay.block("consts")["CAPS"][1] == ncaps * d["CAP_SIZE"]
    header = lay.header()
    assert all(re.search(rf"^#define {k} {v}\b", header, re.M) for k, v in d.items())
    # the kernel spells no offset of its own: every slot name it uses comes from the header
    src = Path(aocl.__file__).with_name("chain_aba.cl").read_text()
    assert not re.findall(r"#define (?:PL|PC|SL|SC|C|CAP|FR)_[A-Z0-9]|#define N(?:PL|PC|SL|SC|PARAM|STATE)\b", src)


def test_pack_lanes_puts_each_slot_where_the_layout_says():
    from hairgraph_nodes.sim import _aba_opencl as aocl

    B, L, lanes = 5, 3, 4  # two groups, the last padded with copies of chain 4
    model = random_batch(B, L, seed=8)
    drive = forced_drive(B, L)
    st = State(qexp(np.random.default_rng(1).normal(size=(B, L, 3))), np.arange(B * L * 3.0).reshape(B, L, 3))
    lay = aocl.Layout(L, frozenset())
    d = lay.defines()
    params = aocl.pack_lanes(lay, "link_params", "chain_params", model, drive, st, lanes, np.float64)
    state = aocl.pack_lanes(lay, "link_state", "chain_state", model, drive, st, lanes, np.float64)
    assert params.shape == (2, d["NPARAM"], lanes) and state.shape == (2, d["NSTATE"], lanes)
    for b in (0, 3, 4, 7):
        g, lane, c = b // lanes, b % lanes, min(b, B - 1)
        assert params[g, 2 * d["NPL"] + d["PL_LEN"], lane] == model.link_lengths[c, 2]
        np.testing.assert_array_equal(params[g, d["NPL"] + d["PL_RX"] : d["NPL"] + d["PL_RX"] + 4, lane],
                                      qconj(model.rest_rotations[c, 1]))  # fmt: skip
        c0 = L * d["NPL"]
        np.testing.assert_array_equal(
            params[g, c0 + d["PC_WIND"] : c0 + d["PC_WIND"] + 3, lane], drive.wind_velocity[c]
        )
        assert params[g, c0 + d["PC_GFREQ"], lane] == 2 * np.pi * drive.gust_frequency[c]
        np.testing.assert_array_equal(state[g, d["NSL"] + d["SL_W"] : d["NSL"] + d["SL_W"] + 3, lane], st.omega[c, 1])


def test_simulate_picks_a_backend_and_a_result_continues_from_its_state():
    from hairgraph_nodes.sim._simulate import simulate

    model, drive, st = hc16_batch(3)
    kw = dict(dt=DT, steps_per_frame=5, n_frames=2)
    both = simulate(model, drive, st, backend="numpy", **kw)
    assert np.array_equal(both.points, simulate_reference(model, drive, st, **kw).points)
    # a still head: the second frame continued from the first's end state is the same bits
    first = simulate(model, drive, st, backend="numpy", **{**kw, "n_frames": 1})
    again = simulate(model, drive, first.state(), backend="numpy", **{**kw, "n_frames": 1})
    assert np.array_equal(again.points[:, 0], both.points[:, 1])
    assert isinstance(first.state(), State) and first.state().q.shape == (3, 16, 4)
    with pytest.raises(ValueError, match="float64 only"):
        simulate(model, drive, st, backend="numpy", precision="float32", **kw)
    with pytest.raises(ValueError, match="backend"):
        simulate(model, drive, st, backend="cuda", **kw)
    with pytest.raises(ValueError, match="omega0: expected shape"):
        simulate(model, drive, State(st.q, st.omega[:, :3]), backend="numpy", **kw)
    if opencl_available():
        r64 = simulate(model, drive, st, backend="opencl", precision="float64", **kw)
        assert np.abs(r64.points - both.points).max() < 1e-12
        first = simulate(model, drive, st, backend="opencl", precision="float64", **{**kw, "n_frames": 1})
        again = simulate(model, drive, first.state(), backend="opencl", precision="float64", **{**kw, "n_frames": 1})
        # (not the same bits: the start state is normalised exactly, the kernel's q to one Newton step)
        assert np.abs(again.points[:, 0] - r64.points[:, 1]).max() < 1e-13
