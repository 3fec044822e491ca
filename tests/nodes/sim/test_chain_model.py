"""sim._chain_model: the styled rest pose held at equilibrium, stability checks (contact included),
non-finite inputs refused, subsets."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph.bench.hc16 import DT, hc16_batch
from hairgraph_nodes.sim._aba_reference import simulate_reference
from hairgraph_nodes.sim._chain_model import (
    ChainBatch,
    ChainDrive,
    State,
    check_stability,
    equilibrium_rest_rotations,
    link_points,
    link_world_rotations,
    qexp,
    qmat,
    styled_state,
)
from tests.support.chains import (
    BENCH_BALL,
    lock_model,
    with_contact,
)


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


def test_unstable_contact_constants_are_refused():
    model, *_ = hc16_batch(4)
    check_stability(with_contact(model, BENCH_BALL), DT)  # the defaults
    with pytest.raises(ValueError, match="unstable contact.*contact_stiffness <= "):
        check_stability(with_contact(model, BENCH_BALL, contact_stiffness=1e7), DT)  # diverges
    with pytest.raises(ValueError, match="unstable contact.*contact_damping"):
        check_stability(with_contact(model, BENCH_BALL, contact_damping=2000.0), DT)  # oscillates
    check_stability(with_contact(model, BENCH_BALL, contact_stiffness=1e7), DT / 20)  # fine at a smaller dt
    with pytest.raises(ValueError, match="contact_stiffness"):
        with_contact(model, BENCH_BALL, contact_stiffness=-1.0)
    with pytest.raises(ValueError, match="clearance"):
        with_contact(model, BENCH_BALL, clearance=np.zeros((4, 3)))


def test_subset_slices_the_clearance():
    model, *_ = hc16_batch(6)
    clear = np.arange(6 * 17, dtype=np.float64).reshape(6, 17) * 1e-4
    m = with_contact(model, BENCH_BALL, clearance=clear)
    np.testing.assert_array_equal(m.subset([4, 1]).clearance, clear[[4, 1]])
    assert m.subset(slice(2, 4)).colliders is BENCH_BALL
