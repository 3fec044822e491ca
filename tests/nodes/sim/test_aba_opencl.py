"""sim._aba_opencl, the OpenCL kernels: against the numpy reference (with forcing, soft boundaries,
contact with spheres, capsules and the head grid), bits independent of lane neighbours, energy, progress
and cancel, and the kernel's parameter layout generated from one table."""

from __future__ import annotations

import re

import numpy as np
import pytest

from hairgraph.bench.hc16 import DT, hc16_batch
from hairgraph_nodes.sim._aba_opencl import opencl_available, simulate_opencl
from hairgraph_nodes.sim._aba_reference import simulate_reference
from hairgraph_nodes.sim._chain_model import (
    ChainBatch,
    ChainDrive,
    State,
    qconj,
    qexp,
)
from hairgraph_nodes.sim._database import batch_model
from tests.support.chains import (
    BALL_AND_BAR,
    depth,
    drop_onto,
    energy_drift,
    forced_drive,
    head_move_drive,
    head_space,
    lock_model,
    needs_cl,
    random_batch,
    spheres,
    with_contact,
)


@needs_cl
def test_undamped_chain_keeps_energy_opencl():
    # an 8 cm lock in 4 links of 2 cm, 3 mm thick, springs 2e-4 N m/rad: twist mode ~670 rad/s
    # (the stiff one), bending ~240 rad/s; dt = 1/19200 s puts dt w at 0.035
    model = lock_model(4, 4, 0.02, 3e-3, 2e-4)
    rel, drift = energy_drift(simulate_opencl, model, 1 / 19200, 240, 800, 0.1, precision="float64", scheme="midpoint")
    print(f"opencl f64 4-link energy error {rel:.3g}, drift {drift:.3g}")
    assert rel < 0.01 and drift < 0.002
    # the cause of the drift: MuJoCo's Euler (velocity-product terms explicit) on the same chain
    rel_e, drift_e = energy_drift(simulate_opencl, model, 1 / 19200, 240, 800, 0.1, precision="float64")
    print(f"  with scheme='euler': energy error {rel_e:.3g}, drift {drift_e:.3g}")
    assert drift_e > 0.05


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


@needs_cl
@pytest.mark.parametrize("moving_head", [False, True])
def test_opencl_matches_numpy_with_a_sphere_and_a_capsule(moving_head):
    B, L = 7, 16
    model, drive, st = hc16_batch(B)
    if moving_head:
        drive = head_move_drive(B, L)
    m = with_contact(model, BALL_AND_BAR)
    kw = dict(dt=DT, steps_per_frame=40, n_frames=4)  # the first chains reach the sphere at step ~90
    ref = simulate_reference(m, drive, st, **kw)
    deep = depth(head_space(ref), BALL_AND_BAR)
    assert (deep[:, -1] > 0).any(axis=-1).sum() >= 2  # chains pressed into the solids at the end
    for lanes in (1, 8):
        r64 = simulate_opencl(m, drive, st, precision="float64", lanes=lanes, **kw)
        assert np.abs(r64.points - ref.points).max() < 1e-9
        assert np.abs(r64.velocities - ref.velocities).max() < 1e-7
    r32 = simulate_opencl(m, drive, st, precision="float32", **kw)
    err = np.abs(r32.points - ref.points).max()
    print(f"float32 vs numpy with contact after 4 frames: {err:.3g} m")
    assert err < 1e-4


@pytest.fixture(scope="module")
def pushed_hair(hair):
    """The test hair (its head grid and clearances) pushed into the head for 0.1 s."""
    assert hair.colliders is not None and hair.colliders.has_sdf
    model, start = batch_model(hair, 1)
    B, L = model.n_chains, model.n_links
    inward = -model.root_positions / np.linalg.norm(model.root_positions, axis=1, keepdims=True)
    weight = model.masses.mean(axis=1, keepdims=True) * 9.81
    d = ChainDrive.none(B, L).__dict__
    drive = ChainDrive(**{**d, "force": 30.0 * weight * inward, "start": np.zeros(B), "duration": np.full(B, 0.2)})
    return model, drive, start.q, start.omega


@needs_cl
def test_opencl_matches_numpy_against_the_head_grid(pushed_hair):
    model, drive, q0, w0 = pushed_hair
    kw = dict(dt=DT, steps_per_frame=50, n_frames=3)
    ref = simulate_reference(model, drive, State(q0, w0), **kw)
    free = simulate_reference(ChainBatch(**{**model.__dict__, "colliders": None}), drive, State(q0, w0), **kw)
    assert np.abs(ref.points - free.points).max() > 1e-3  # the head pushes back
    for lanes in (1, 8):
        r64 = simulate_opencl(model, drive, State(q0, w0), precision="float64", lanes=lanes, **kw)
        assert np.abs(r64.points - ref.points).max() < 1e-9
    r32 = simulate_opencl(model, drive, State(q0, w0), precision="float32", **kw)
    err = np.abs(r32.points - ref.points).max()
    print(f"float32 vs numpy against the head grid: {err:.3g} m")
    assert err < 1e-4


@needs_cl
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_contact_chain_bits_independent_of_lane_neighbours(precision, pushed_hair):
    # with contact, some lanes of a group are in contact while others are not; and every lane
    # reads its own grid cells: a chain's bits must not depend on the others
    model, drive, q0, w0 = pushed_hair
    idx = np.arange(16)
    model, drive, q0, w0 = model.subset(idx), drive.subset(idx), q0[idx], w0[idx]
    kw = dict(dt=DT, steps_per_frame=40, n_frames=2, precision=precision)
    together = simulate_opencl(model, drive, State(q0, w0), **kw)
    for b in (0, 5, 15):
        alone = simulate_opencl(model.subset([b]), drive.subset([b]), State(q0[[b]], w0[[b]]), **kw)
        assert np.array_equal(alone.points[0], together.points[b])
        assert np.array_equal(alone.q[0], together.q[b])


@needs_cl
def test_chains_dropped_onto_a_sphere_stay_outside_and_settle():
    ball = spheres([0.1, -0.16, 0.0, 0.1, -0.16, 0.0, 0.1])
    res = drop_onto(ball, 3.0, 1e-3, backend="opencl")
    assert np.all(np.isfinite(res.points))
    deep = depth(res.points, ball)
    speed = np.linalg.norm(res.velocities, axis=-1)
    print(
        f"deepest {deep.max() * 1e3:.2f} mm, in the last second {deep[:, -24:].max() * 1e3:.2f} mm, "
        f"final speed {speed[:, -1].max():.3g} m/s"
    )
    assert deep.max() < 8e-3  # the impact of a 0.32 m lock swung down from horizontal, ~3 m/s at the tip
    assert deep[:, -24:].max() < 1e-3  # resting: its own weight presses ~g / kc per link
    assert speed[:, -1].max() < 0.05  # settled, not bouncing
    touching = (deep[:, -1] > -2e-3).any(axis=1)
    assert touching.mean() > 0.5  # most chains lie on the sphere at the end
