"""sim._aba_reference, the numpy reference integrator: ABA against Pinocchio, a pendulum's period,
energy kept, MuJoCo's agreement on HC16, boundary lines, contact without colliders and drops onto a sphere."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph.bench.hc16 import DT, hc16_batch
from hairgraph_nodes.common.colliders import no_colliders
from hairgraph_nodes.sim._aba_opencl import opencl_available, simulate_opencl
from hairgraph_nodes.sim._aba_reference import forward_dynamics, simulate_reference
from hairgraph_nodes.sim._chain_model import (
    ChainBatch,
    ChainDrive,
    State,
    link_points,
    qconj,
    qexp,
    qlog,
    qmul,
)
from tests.support.chains import (
    BALL_AND_BAR,
    BENCH_BALL,
    chain_energy,
    depth,
    drop_onto,
    energy_drift,
    forced_drive,
    lock_model,
    pin_model,
    random_batch,
    with_contact,
)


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
        pm = pin_model(pin, model, b)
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


def test_energy_function_matches_pinocchio():
    pin = pytest.importorskip("pinocchio")
    model = random_batch(2, 5, seed=2)
    rng = np.random.default_rng(0)
    q = qexp(rng.normal(size=(2, 5, 3)) * 0.5)
    w = rng.normal(size=(2, 5, 3))
    e = chain_energy(model, q, w)
    for b in range(2):
        pm = pin_model(pin, model, b)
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
    rel, drift = energy_drift(simulate_reference, model, 1 / 1600, 200, 80, 0.3, scheme="midpoint")
    print(f"numpy energy error {rel:.3g}, drift {drift:.3g}")
    assert rel < 0.01 and drift < 0.002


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


def test_mujoco_agreement_hc16():
    pytest.importorskip("mujoco")
    from hairgraph.bench.hc16 import mujoco_rollout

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


def test_chains_dropped_onto_a_sphere_numpy():
    # the benchmark's contact variant: every chain reaches the sphere within its 250 steps
    res = drop_onto(BENCH_BALL, 250 * DT, 2e-5, backend="numpy", steps_per_frame=10)
    deep = depth(res.points, BENCH_BALL)
    assert (deep > -1e-3).any(axis=(1, 2)).mean() > 0.8
    assert deep.max() < 8e-3 and np.all(np.isfinite(res.velocities))


def test_no_colliders_is_the_code_path_without_contact():
    model, drive, st = hc16_batch(4)
    kw = dict(dt=DT, steps_per_frame=10, n_frames=2)
    base = simulate_reference(model, drive, st, **kw)
    empty = simulate_reference(with_contact(model, no_colliders()), drive, st, **kw)
    assert not with_contact(model, no_colliders()).has_contact
    assert np.array_equal(base.points, empty.points) and np.array_equal(base.q, empty.q)
    if opencl_available():
        for precision in ("float32", "float64"):
            a = simulate_opencl(model, drive, st, precision=precision, **kw)
            b = simulate_opencl(with_contact(model, no_colliders()), drive, st, precision=precision, **kw)
            assert np.array_equal(a.points, b.points) and np.array_equal(a.q, b.q)


def test_start_states_of_the_drop_are_outside():
    model, _, st = hc16_batch(7)
    q0 = st.q
    assert depth(link_points(model, q0), BENCH_BALL).max() < 0
    assert depth(link_points(model, q0), BALL_AND_BAR).max() < 0
