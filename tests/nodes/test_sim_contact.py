"""Head collision in the batch simulation: OpenCL vs numpy with contact, drops, head moves, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph import NodeInputError
from hairgraph.types import Colliders
from hairgraph_nodes.common.colliders import no_colliders
from hairgraph_nodes.sim._aba_opencl import opencl_available, simulate_opencl
from hairgraph_nodes.sim._aba_reference import simulate_reference
from hairgraph_nodes.sim._chain_model import ChainBatch, ChainDrive, State, check_stability, link_points
from hairgraph_nodes.sim._database import batch_model
from hairgraph_nodes.sim._db_io import load_motion_db, save_motion_db
from hairgraph_nodes.sim._hc16 import CONTACT_SPHERE, DT, hc16_batch
from tests.support.sim_fixtures import designs, simulate

needs_cl = pytest.mark.skipif(not opencl_available(), reason="no OpenCL device")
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


# ---------------------------------------------------------------------------- agreement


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


# ---------------------------------------------------------------------------- behaviour


def _drop_onto(colliders, seconds, damping, *, backend, steps_per_frame=50):
    """HC16 start states (straight chains, horizontal to 30 degrees down) falling onto colliders."""
    model, drive, st = hc16_batch(14)
    m = with_contact(model, colliders, damping=np.full_like(model.damping, damping))
    sim = simulate_opencl if backend == "opencl" else simulate_reference
    extra = {"precision": "float64"} if backend == "opencl" else {}
    n = int(round(seconds / (DT * steps_per_frame)))
    return sim(m, drive, st, dt=DT, steps_per_frame=steps_per_frame, n_frames=n, **extra)


@needs_cl
def test_chains_dropped_onto_a_sphere_stay_outside_and_settle():
    ball = spheres([0.1, -0.16, 0.0, 0.1, -0.16, 0.0, 0.1])
    res = _drop_onto(ball, 3.0, 1e-3, backend="opencl")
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


def test_chains_dropped_onto_a_sphere_numpy():
    # the benchmark's contact variant: every chain reaches the sphere within its 250 steps
    res = _drop_onto(BENCH_BALL, 250 * DT, 2e-5, backend="numpy", steps_per_frame=10)
    deep = depth(res.points, BENCH_BALL)
    assert (deep > -1e-3).any(axis=(1, 2)).mean() > 0.8
    assert deep.max() < 8e-3 and np.all(np.isfinite(res.velocities))


def test_a_lock_resting_near_the_head_stays_out_during_a_head_move(hair):
    imp = designs([{"kind": "head_move", "rotation_deg": [0, 0, 50], "start": 0.0, "duration": 0.3}])
    dbs = {c: simulate(hair, imp, contact=c) for c in (True, False)}
    deepest = {}
    for c, db in dbs.items():
        pose = db.head_pose.astype(np.float64)
        pts = db.points.astype(np.float64)  # world -> head space
        head_pts = np.einsum("sfji,sfkpj->sfkpi", pose[..., :3, :3], pts - pose[:, :, None, None, :3, 3])
        d, _ = hair.colliders.signed_distance(head_pts[..., 1:, :])
        deepest[c] = float((hair.clearance[None, None, :, 1:] - d).max())
    print(f"deepest below clearance: with contact {deepest[True] * 1e3:.2f} mm, without {deepest[False] * 1e3:.2f} mm")
    # (measured: 2.3 mm under a 2-4 mm clearance with contact, 49 mm without)
    assert deepest[True] < 3e-3
    assert deepest[False] > 10 * deepest[True]
    db = dbs[True]
    assert db.colliders is hair.colliders and db.clearance.shape == (hair.n_locks, hair.n_links + 1)
    assert dbs[False].colliders is None and dbs[False].clearance is None


# ---------------------------------------------------------------------------- no contact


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


def test_the_node_without_contact_gives_the_same_database(hair):
    import dataclasses

    imp = designs([{"kind": "wind", "direction": [1, 0, 0], "magnitude": 3.0}])
    bare = dataclasses.replace(hair, colliders=None, clearance=None)
    a = simulate(bare, imp, duration=0.25)
    b = simulate(hair, imp, duration=0.25, contact=False)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.boundary, b.boundary)
    assert a.colliders is None and b.colliders is None


# ---------------------------------------------------------------------------- refusals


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


def test_the_node_refuses_unstable_contact(hair):
    with pytest.raises(NodeInputError, match="unstable contact"):
        simulate(hair, designs([{"kind": "wind", "magnitude": 0.0}]), contact_stiffness=1e7)


def test_subset_slices_the_clearance():
    model, *_ = hc16_batch(6)
    clear = np.arange(6 * 17, dtype=np.float64).reshape(6, 17) * 1e-4
    m = with_contact(model, BENCH_BALL, clearance=clear)
    np.testing.assert_array_equal(m.subset([4, 1]).clearance, clear[[4, 1]])
    assert m.subset(slice(2, 4)).colliders is BENCH_BALL


# ---------------------------------------------------------------------------- the database file


def test_database_file_keeps_the_colliders(hair, tmp_path):
    db = simulate(hair, designs([{"kind": "wind", "magnitude": 0.0}]), duration=0.25)
    save_motion_db(db, tmp_path / "c.hgdb")
    back = load_motion_db(tmp_path / "c.hgdb")
    # the head grid is stored compactly (every other node, 0.2 mm steps, clamped 1 cm outside):
    # near the head the distances agree to a fraction of a millimetre (0.7 mm worst, by the nose)
    pts = hair.rest_points.reshape(-1, 3)
    pts = pts + np.random.default_rng(0).normal(scale=0.01, size=pts.shape)
    d0, n0 = db.colliders.sdf_distance(pts)
    d1, n1 = back.colliders.sdf_distance(pts)
    near = d0 < 8e-3
    err = np.abs(d1 - d0)[near]
    assert near.sum() > 50 and err.max() < 1e-3 and np.median(err) < 2e-4
    assert back.colliders.names == db.colliders.names
    np.testing.assert_array_equal(back.colliders.capsules, db.colliders.capsules)
    np.testing.assert_array_equal(back.clearance, db.clearance)
    # a file written before contact existed (no collider members) still loads
    import dataclasses

    old = dataclasses.replace(db, colliders=None, clearance=None)
    save_motion_db(old, tmp_path / "old.hgdb")
    back = load_motion_db(tmp_path / "old.hgdb")
    assert back.colliders is None and back.clearance is None


def test_start_states_of_the_drop_are_outside():
    model, _, st = hc16_batch(7)
    q0 = st.q
    assert depth(link_points(model, q0), BENCH_BALL).max() < 0
    assert depth(link_points(model, q0), BALL_AND_BAR).max() < 0
