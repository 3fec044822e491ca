"""sim.batch: the motion database from a hair model and impulse designs, head contact included."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from tests.support.sim_fixtures import designs, simulate

STILL = {"kind": "wind", "magnitude": 0.0, "drag": 0.0, "gust": 0.0}


def test_hair_at_rest_keeps_its_style(hair):
    db = simulate(hair, designs([STILL]))
    drift = np.abs(db.points - hair.rest_points[None, None].astype(np.float32)).max()
    assert drift < 2e-4  # metres over half a second: the springs hold the style against gravity


def test_units_cut_from_each_design(hair):
    db = simulate(hair, designs([STILL, {"kind": "wind", "direction": [1, 0, 0], "magnitude": 3.0}]))
    K, L = hair.n_locks, hair.n_links
    # 0.5 s = 12 frames; units of 5 frames every 5 frames: starts 0 and 5
    assert db.points.shape == (4, 5, K, L + 1, 3) and db.points.dtype == np.float32
    assert db.velocities.shape == db.points.shape
    assert db.boundary.shape == (4, 5, K, L + 1, 2, 3)
    assert db.head_pose.shape == (4, 5, 4, 4)
    assert db.unit_design.tolist() == [0, 0, 1, 1] and db.unit_start_frame.tolist() == [1, 6, 1, 6]
    assert db.lock_ids == hair.lock_ids and db.fps == 24.0


def test_wind_blows_tips_downwind_only_on_the_locks_it_names(hair):
    lock = hair.lock_ids[0]
    imp = designs(
        [
            {"kind": "wind", "direction": [1, 0, 0], "magnitude": 4.0, "gust": 0.0, "start": 0.0, "duration": 0.5},
            {
                "kind": "wind",
                "direction": [1, 0, 0],
                "magnitude": 4.0,
                "gust": 0.0,
                "start": 0.0,
                "duration": 0.5,
                "locks": [lock],
            },
        ]
    )
    db = simulate(hair, imp)
    rest_tips = hair.rest_points[:, -1]
    moved = db.points[:, -1, :, -1] - rest_tips  # last frame of each unit, every tip
    assert np.mean(moved[1, :, 0]) > 5e-3  # design 0, second unit: tips pushed toward +x
    assert moved[3, 0, 0] > 5e-3  # design 1 moves its lock ...
    assert np.abs(moved[3, 1:]).max() < 1e-3  # ... and no other


def test_head_move_carries_the_roots(hair):
    imp = designs([{"kind": "head_move", "rotation_deg": [0, 40, 0], "start": 0.0, "duration": 0.3}])
    db = simulate(hair, imp)
    pose = db.head_pose[-1, -1].astype(np.float64)
    roots = hair.rest_points[:, 0] @ pose[:3, :3].T + pose[:3, 3]
    assert np.allclose(db.points[-1, -1, :, 0], roots, atol=1e-5)
    assert np.degrees(np.arccos((np.trace(pose[:3, :3]) - 1) / 2)) == pytest.approx(40.0, abs=0.1)


def test_progress_is_reported_in_order(hair):
    seen = []
    ctx = EvalContext("sim", on_progress=lambda n, f, m: seen.append(f))
    simulate(hair, designs([STILL]), ctx=ctx)
    assert seen and seen[-1] == 1.0 and seen == sorted(seen)


def test_extreme_forces_give_finite_results_or_a_clear_error(hair):
    # 300 times a link's weight: violent, but inside what the node accepts
    imp = designs([{"kind": "force", "direction": [0, 0, 1], "magnitude": 0.35, "start": 0.0, "duration": 0.2}])
    try:
        db = simulate(hair, imp)
    except NodeInputError as e:
        assert "force" in str(e) or "simulation" in str(e)
    else:
        assert np.all(np.isfinite(db.points)) and np.all(np.isfinite(db.velocities))


def test_too_short_a_duration_and_unknown_locks_are_refused(hair):
    with pytest.raises(NodeInputError, match="fewer than the 5 frames"):
        simulate(hair, designs([STILL]), duration=0.1)
    with pytest.raises(NodeInputError, match="lock 'nobody'"):
        simulate(hair, designs([{**STILL, "locks": ["nobody"]}]))


def test_a_database_beyond_the_machine_is_refused_with_an_estimate(hair):
    imp = designs([STILL] * 50, grid_kinds=["wind"], grid_directions=200, grid_strengths=[1.0] * 20)
    with pytest.raises(NodeInputError, match="GiB"):
        simulate(hair, imp, duration=60.0)


def test_absurd_forces_are_refused_up_front(hair):
    imp = designs([{"kind": "force", "direction": [0, 0, 1], "magnitude": 1000.0, "start": 0.0, "duration": 0.2}])
    with pytest.raises(NodeInputError, match="times its weight"):
        simulate(hair, imp)


def test_the_midpoint_scheme_is_a_choice_of_the_node(hair):
    imp = designs([{"kind": "wind", "direction": [1, 0, 0], "magnitude": 3.0}])
    a = simulate(hair, imp, scheme="euler")
    b = simulate(hair, imp, scheme="midpoint")
    assert a.points.shape == b.points.shape and np.all(np.isfinite(b.points))
    assert 0 < np.abs(a.points - b.points).max() < 0.02  # the same motion, integrated differently


def test_overlapping_units_share_their_frames(hair):
    imp = designs([{"kind": "wind", "direction": [1, 0, 0], "magnitude": 3.0}, STILL])
    db = simulate(hair, imp, unit_stride=3)  # 12 frames: units start at 0, 3, 6
    assert db.unit_start_frame.tolist() == [1, 4, 7, 1, 4, 7]
    assert np.array_equal(db.points[1, 0], db.points[0, 3])  # the same trajectory frame
    assert np.array_equal(db.boundary[2, 1], db.boundary[1, 4])
    assert np.array_equal(db.velocities[4, 0], db.velocities[3, 3])
    wide = simulate(hair, imp)  # units every 5 frames: the same trajectory, cut differently
    assert np.array_equal(wide.points[1, 0], db.points[1, 2])  # frame 5 of design 0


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


def test_the_node_without_contact_gives_the_same_database(hair):
    import dataclasses

    imp = designs([{"kind": "wind", "direction": [1, 0, 0], "magnitude": 3.0}])
    bare = dataclasses.replace(hair, colliders=None, clearance=None)
    a = simulate(bare, imp, duration=0.25)
    b = simulate(hair, imp, duration=0.25, contact=False)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.boundary, b.boundary)
    assert a.colliders is None and b.colliders is None


def test_the_node_refuses_unstable_contact(hair):
    with pytest.raises(NodeInputError, match="unstable contact"):
        simulate(hair, designs([{"kind": "wind", "magnitude": 0.0}]), contact_stiffness=1e7)


def test_a_device_that_cannot_build_kernels_falls_back_to_numpy_saying_why(hair, monkeypatch):
    # as on a CPU newer than the PoCL's LLVM: the device is listed, and every build fails
    from hairgraph_nodes.sim import _aba_opencl

    reason = "'pthread-AMD EPYC' (OpenCL 3.0 PoCL 3.0-rc2): error: unknown target CPU 'generic'"
    monkeypatch.setattr(_aba_opencl, "_DEVICE_LIST", [[]])
    monkeypatch.setattr(_aba_opencl, "_REJECTED", [reason])
    ctx = EvalContext("sim")
    db = simulate(hair, designs([STILL]), ctx=ctx, backend="auto")
    assert db.points.shape[0] == 2 and np.isfinite(db.points).all()
    assert any("unknown target CPU 'generic'" in w and "numpy" in w for w in ctx.warnings)
    with pytest.raises(NodeInputError, match="no OpenCL device runs the chain kernel.*unknown target CPU"):
        simulate(hair, designs([STILL]), backend="opencl")
