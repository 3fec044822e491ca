"""The shipped graphs' finished shots keep hair out of the head and land on their sketches.

Measured as tools/quality_report.py measures them (tests/support/quality.py: the exact
head mesh distance by libigl, Eq. 1's measure, the rendered key frames): on every
frame, at most 0.1% of centerline points (past the first two) more than 1 mm inside the
head; at every key frame each sketched lock within 1 px (mean) of its stroke with the
root offset removed, an Eq. 1 error under 0.01 rad, and hair under at least 90% of the
stroke's pixels (past its first fifth); segment lengths kept; every key frame shown
after on_twos. A stroke that asks for the impossible (longer than the lock can look
from the camera, or only reachable behind the head) is named in a deform.rbf warning;
the fit rules are checked on every other stroke, and such strokes are counted so that
a regression that turns good strokes into warned ones fails.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hairgraph
from hairgraph.evaluate import Evaluator
from tests.conftest import ROOT
from tests.support import quality as q
from tests.support.small_graphs import shrink
from tests.support.tools import load_tool

report = load_tool("quality_report")

# (graph, strokes deform.rbf may warn about): the shipped sketches that ask more than the
# lock can do (see the closing note of issue 10 for which and why)
GRAPHS = [("wind_demo", 3), ("head_turn", 7), ("second_character", 4)]


def warned_locks(stats) -> set[tuple[int, str]]:
    out = set()
    for w in stats["deform"].warnings:
        if w.startswith("key frame "):
            frame = int(w.split()[2].rstrip(","))
            out.add((frame, w.split("'")[1]))
    return out


@pytest.mark.parametrize("name, may_warn", GRAPHS, ids=[g for g, _ in GRAPHS])
def test_shipped_graph_keeps_hair_outside_and_lands_on_its_sketches(name, may_warn):
    g = hairgraph.load(ROOT / "graphs" / f"{name}.hgraph")
    r = Evaluator(g).evaluate(
        [
            "transition.animation",
            "twos.held",
            "head.head",
            "sketches.sketches",
            "deform.units",
            "sim.db",
            "strands.model",
        ]
    )
    assert r.ok, r.errors
    ones, shown = r.outputs["transition"]["animation"], r.outputs["twos"]["held"]
    head, sketches, units = r.outputs["head"]["head"], r.outputs["sketches"]["sketches"], r.outputs["deform"]["units"]
    warned = warned_locks(r.stats)
    assert len(warned) <= may_warn, sorted(warned)

    for anim in (ones, shown):
        assert q.inside_stats(anim, head)["inside_fraction"] <= 0.001

    fit = q.sketch_fit(ones, sketches)
    for row in fit["rows"]:
        if (row["key_frame"], row["lock"]) in warned:
            continue
        assert row["px_root"] < 1.0, row
        assert row["eq1"] < 0.01, row

    # the hair-or-not colour test is for hair over flat skin: the painted face's dark eyes
    # and brows would read as outline, so the coverage is measured on a plain head
    plain = dataclasses.replace(head, uv=None, texture=None, vertex_colors=None)
    images = report.render_key_frames(g, shown, plain, sketches.frames.tolist(), full=False)
    hair, other = q.toon_palette(g.nodes["toon"].params)
    for sk in sketches.sketches:
        cov = q.stroke_coverage(images[int(sk.frame)], sk, hair, other)
        for lock, frac in zip(cov["locks"], cov["per_stroke"]):
            if (int(sk.frame), lock) not in warned:
                assert frac >= 0.9, (sk.frame, lock, frac)

    # lengths: the deform keeps its units' own (to 1e-6), the shot the model's (float32 output)
    db, model = r.outputs["sim"]["db"], r.outputs["strands"]["model"]
    K = units.points.shape[2]
    src = np.asarray(db.points, np.float64)[
        units.sequence[:, None, :], np.arange(db.frames_per_unit)[None, :, None], np.arange(K)
    ]
    seg = lambda p: np.linalg.norm(np.diff(np.asarray(p, np.float64), axis=-2), axis=-1)  # noqa: E731
    assert np.abs(seg(units.points) / seg(src) - 1).max() < 1e-6
    assert np.abs(seg(ones.points) / model.link_lengths - 1).max() < 2e-5

    assert q.key_frames_shown(shown, sketches.frames.tolist())["shown"] == [True] * sketches.n_keys


@pytest.mark.parametrize(
    "mode, kinds", [("per_lock", ["wind", "head_move"]), ("per_lock", ["head_move"]), ("joint", ["head_move"])]
)
def test_head_moves_keep_every_root_on_the_scalp_and_the_keys_on_their_sketches(mode, kinds):
    """A database whose designs move the head: the shot replays the matched units' head
    motion, and every root stays on the shot's scalp on every frame (at the units'
    fractional frames, between two units, and per lock, where the locks of one key frame
    show different frames of their units), and the key frames still land on their
    sketches. Until 2026-12-24 the head was taken at the nearest whole frame of lock 0
    and per-lock frames rode on other frames' heads: roots 17 mm (joint) and 46-65 mm
    (per lock) off the scalp with head moves alone."""
    g = shrink(hairgraph.load(ROOT / "graphs" / "wind_demo.hgraph"), only=("impulses.", "sim."))
    g.set("impulses.grid_kinds", kinds)
    g.set("find.mode", mode)
    r = Evaluator(g).evaluate(["transition.animation", "strands.model", "find.matches", "sim.db", "sketches.sketches"])
    assert r.ok, r.errors
    anim, model, mt, db, sketches = (
        r.outputs[n][p]
        for n, p in (
            ("transition", "animation"),
            ("strands", "model"),
            ("find", "matches"),
            ("sim", "db"),
            ("sketches", "sketches"),
        )
    )
    moves = db.head_pose[mt.sequence].reshape(-1, 4, 4)
    assert (
        np.abs(moves[:, :3, 3]).max() > 1e-3 or np.abs(moves[:, :3, :3] - np.eye(3)).max() > 1e-3
    )  # head moves matched
    roots = (
        np.einsum("tij,kj->tki", anim.head_pose[:, :3, :3], model.rest_points[:, 0]) + anim.head_pose[:, None, :3, 3]
    )
    assert np.abs(anim.points[:, :, 0] - roots).max() < 1e-5  # every root on the shot's scalp, every frame
    warned = warned_locks(r.stats)
    for row in q.sketch_fit(anim, sketches)["rows"]:
        if (row["key_frame"], row["lock"]) not in warned:
            assert row["px_root"] < 1.0, row


@pytest.mark.parametrize("name, at_most_mm", [("head_turn", 0.01), ("second_character", 3.0)])
def test_a_key_sketch_of_hair_at_rest_leaves_the_undrawn_locks_at_rest(name, at_most_mm):
    """The first key frames of head_turn and second_character draw a few bangs as they
    hang at rest. Eq. 1's best frame for them alone was one in a gust, a hundredth of a
    radian closer, which flung every lock the sketch leaves out (45 and 37 mm from rest
    on average, 29 and 22 cm at worst); the tie-break to the stillest of equally good
    frames keeps them at rest (second_character's strokes match no frame under th, and
    the tie-break applies to the closest ones alike). With the tie-break off (as a graph
    saved before it loads) the gust comes back."""

    def undrawn_from_rest(tolerance):
        g = hairgraph.load(ROOT / "graphs" / f"{name}.hgraph")
        if tolerance is not None:
            g.set("find.tie_tolerance", tolerance)
        r = Evaluator(g).evaluate(["transition.animation", "strands.model", "sketches.sketches"])
        assert r.ok, r.errors
        anim, model = r.outputs["transition"]["animation"], r.outputs["strands"]["model"]
        first = r.outputs["sketches"]["sketches"].sketches[0]
        undrawn = np.setdiff1d(np.arange(len(model.lock_ids)), first.lock_index)
        pose = np.asarray(anim.head_pose[first.frame], np.float64)
        head_space = (np.asarray(anim.points[first.frame], np.float64) - pose[:3, 3]) @ pose[:3, :3]
        return np.linalg.norm(head_space[undrawn] - model.rest_points[undrawn], axis=-1)

    assert undrawn_from_rest(None).mean() < at_most_mm * 1e-3  # as shipped
    assert undrawn_from_rest(0.0).mean() > 0.02


@pytest.mark.parametrize("name, at_most", [("head_turn", 0.4), ("second_character", 0.5), ("wind_demo", 1.0)])
def test_the_hair_does_not_stop_dead_or_start_at_full_speed_at_a_key(name, at_most):
    """The shipped key frames mostly match a unit's first or last frame, and a unit held
    hard at its ends stopped the hair dead at the key or started it at full speed out of
    it (head_turn's key 80: a tip at 20 mm a frame, then 2 mm; a jolt 76 times the shot's
    median). The transition's eased holds (ease_frames) spread that over a few frames:
    the worst jolt at a key is at most ``at_most`` of the hard holds' (wind_demo's worst
    key comes from Eq. 4's blend, not from a hold: no worse), and every key frame is the
    same pose, bit for bit."""
    g = hairgraph.load(ROOT / "graphs" / f"{name}.hgraph")
    assert g.get("transition.ease_frames") > 0
    ev = Evaluator(g)
    eased = ev.evaluate(["transition.animation", "sketches.sketches"])
    assert eased.ok, eased.errors
    keys = eased.outputs["sketches"]["sketches"].frames.tolist()
    g.set("transition.ease_frames", 0.0)
    hard = ev.evaluate(["transition.animation"])
    assert hard.ok, hard.errors
    a, b = eased.outputs["transition"]["animation"], hard.outputs["transition"]["animation"]
    assert np.array_equal(a.points[keys], b.points[keys])
    assert q.motion_jolts(a, keys)["keys_max_mm"] <= at_most * q.motion_jolts(b, keys)["keys_max_mm"]
