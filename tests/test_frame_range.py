"""Frame-aware evaluation: ``run --frames`` and ``Evaluator.evaluate(frames=...)``.

A request for some shot frames computes and writes only those (the drawings they show,
the files they name), gives the same pixels as a whole run, and the frames made by one
request are reused by the next, whichever comes first.
"""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest

from hairgraph.errors import InputError
from hairgraph.evaluate import Evaluator
from hairgraph.frame_set import format_frames, parse_frames
from tests.conftest import ROOT
from tests.support.small_graphs import set_args, small_graph

WIND = ROOT / "graphs" / "wind_demo.hgraph"


def _small_wind_demo():
    return small_graph(WIND)


def test_frame_lists_parse_and_print():
    assert parse_frames("10-12,20") == (10, 11, 12, 20)
    assert parse_frames("0-8:4, 3") == (0, 3, 4, 8)
    assert parse_frames("5,5,4") == (4, 5)
    assert format_frames((10, 11, 12, 20)) == "10-12,20"
    assert format_frames(None) == "all"
    for bad in ("", "a-b", "9-3", "1-4:0", "-3", "1.5"):
        with pytest.raises(InputError, match="--frames"):
            parse_frames(bad)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The small wind_demo run whole (with independent nodes at once, and again one
    node at a time) and for frames 3-5 and 9, each cold (no cache shared)."""
    import subprocess
    import sys

    from tests.conftest import cli_env

    sets = set_args(WIND)
    base = tmp_path_factory.mktemp("frames")
    outs = {}
    for name, extra in (("full", []), ("part", ["--frames", "3-5,9"]), ("one_thread", ["--node-threads", "1"])):
        out = base / name
        res = subprocess.run(
            [sys.executable, "-m", "hairgraph.cli", "run", str(WIND), "--out", str(out), "--no-cache", "--quiet"]
            + sets
            + extra,
            capture_output=True,
            text=True,
            env=cli_env(base),
            timeout=600,
        )
        assert res.returncode == 0, res.stderr[-2000:]
        outs[name] = out
    return outs


def test_a_frame_range_writes_exactly_those_frames(two_runs):
    part = two_runs["part"] / "wind_demo"
    # export.frames numbers files from 1: shot frames 3-5 and 9 are files 4-6 and 10
    assert sorted(p.name for p in (part / "frames").iterdir()) == [
        "frame_0004.png",
        "frame_0005.png",
        "frame_0006.png",
        "frame_0010.png",
    ]
    assert sorted(p.name for p in (part / "svg").iterdir()) == [
        "frame_0004.svg",
        "frame_0005.svg",
        "frame_0006.svg",
        "frame_0010.svg",
    ]
    assert len(iio.imread(two_runs["part"] / "wind_demo.gif", index=None)) <= 4  # held drawings are one GIF frame
    import imageio.v2 as iio2

    reader = iio2.get_reader(two_runs["part"] / "wind_demo.mp4", format="FFMPEG")
    try:
        assert reader.count_frames() == 4
    finally:
        reader.close()
    report = json.loads((two_runs["part"] / "report.json").read_text())
    assert report["frames"] == "3-5,9" and not report.get("errors")
    toon = next(n for n in report["nodes"] if n["id"] == "toon")
    # on twos from frame 0: frames 3, 4, 5, 9 show the drawings of 2, 4, 8 (a key restarts none here)
    assert toon["per_frame"]["computed"] <= 4
    full = json.loads((two_runs["full"] / "report.json").read_text())
    full_toon = next(n for n in full["nodes"] if n["id"] == "toon")
    assert full_toon["per_frame"]["computed"] > toon["per_frame"]["computed"]


def test_a_frame_range_has_the_pixels_of_the_whole_run(two_runs):
    for name in ("frame_0004.png", "frame_0005.png", "frame_0006.png", "frame_0010.png"):
        a = iio.imread(two_runs["part"] / "wind_demo" / "frames" / name)
        b = iio.imread(two_runs["full"] / "wind_demo" / "frames" / name)
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_nodes_at_once_write_the_bits_of_one_node_at_a_time(two_runs):
    at_once, one = two_runs["full"] / "wind_demo", two_runs["one_thread"] / "wind_demo"
    for folder in ("frames", "svg"):
        names = sorted(p.name for p in (at_once / folder).iterdir())
        assert names and names == sorted(p.name for p in (one / folder).iterdir())
        for name in names:
            assert (at_once / folder / name).read_bytes() == (one / folder / name).read_bytes(), name


def test_usd_of_a_frame_range_has_only_those_time_samples(two_runs):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(two_runs["part"] / "wind_demo.usd"))
    times = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Root/Hair")).GetPointsAttr().GetTimeSamples()
    assert times == [4.0, 5.0, 6.0, 10.0]  # first_frame 1: shot frame t is time code t + 1


def test_frames_past_the_shot_are_one_clear_line(run_cli, tmp_path):
    sets = set_args(WIND)
    res = run_cli(
        "run", WIND, "--out", tmp_path / "o", "--no-cache", "--quiet", "--frames", "118-125", *sets, timeout=600
    )
    assert res.returncode == 2
    assert "frames 120-125: the shot has 120 frames (0-119)" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = run_cli("run", WIND, "--out", tmp_path / "o", "--frames", "x")
    assert res.returncode == 2 and "--frames" in res.stderr


def test_a_frame_past_the_shot_is_named_as_asked_for_not_as_a_hold_widens_it():
    g = _small_wind_demo()
    res = Evaluator(g).evaluate(["toon.frames"], frames=[999])  # on twos: the hold's 998 too
    assert not res.ok
    error = res.errors["transition"]
    assert "frames 999: the shot has" in error and "998" not in error


def test_a_frame_request_makes_only_the_poses_and_key_frames_its_frames_show():
    from hairgraph_nodes.common.key_spans import keys_shown

    g = _small_wind_demo()
    ev = Evaluator(g)
    part = ev.evaluate(["toon.frames"], frames=[31])
    assert part.ok, part.errors
    poses = part.outputs["transition"]["animation"]
    made = np.flatnonzero(np.isfinite(poses.points).all(axis=(1, 2, 3)))
    # on twos, frame 31 may show the drawing of 30 (on.twos' input_frames); the toon
    # paints the scalp where the roots are in frame 0 (its input_frames); nothing else
    assert made.tolist() == [0, 30, 31]
    assert part.stats["transition"].cached is None
    units = part.outputs["deform"]["units"]
    fitted = [m for m in range(units.n_keys) if units.fitted(m)]
    # frames 0, 30 and 31 lie on or after the first key, before the second
    assert fitted == np.flatnonzero(keys_shown(units.key_frames, made)).tolist() == [0, 1]
    assert part.stats["deform"].pieces == {"reused": 0, "computed": 2}

    whole = ev.evaluate(["toon.frames"])
    shot = whole.outputs["transition"]["animation"]
    assert np.isfinite(shot.points).all()
    for t in made:  # the poses of the whole shot, bit for bit
        np.testing.assert_array_equal(poses.points[t], shot.points[t])
        np.testing.assert_array_equal(poses.boundary[t], shot.boundary[t])
        np.testing.assert_array_equal(poses.head_pose[t], shot.head_pose[t])
    np.testing.assert_array_equal(part.values[("toon", "frames")].frame(31), whole.values[("toon", "frames")].frame(31))
    assert whole.stats["deform"].pieces == {"reused": 2, "computed": units.n_keys - 2}
    all_units = whole.outputs["deform"]["units"]
    assert np.isfinite(all_units.points).all()
    for m in fitted:  # the whole shot's key frames, bit for bit
        np.testing.assert_array_equal(units.points[m], all_units.points[m])
        np.testing.assert_array_equal(units.boundary[m], all_units.boundary[m])
    np.testing.assert_array_equal(units.head_pose, all_units.head_pose)
    np.testing.assert_array_equal(units.key_offset, all_units.key_offset)


def test_frames_made_by_one_request_are_reused_by_the_next():
    g = _small_wind_demo()
    ev = Evaluator(g)
    first = ev.evaluate(["toon.frames"], frames=[10])
    assert first.ok, first.errors
    frames = first.values[("toon", "frames")]
    assert frames.rendered().tolist() == [10]
    assert first.stats["toon"].pieces == {"reused": 0, "computed": 1}
    with pytest.raises(ValueError, match="frame 11 was not rendered"):
        frames.frame(11)

    whole = ev.evaluate(["toon.frames"])
    shot = whole.values[("toon", "frames")]
    assert shot.rendered().tolist() == list(range(shot.n_frames))
    n_drawings = len(np.unique(shot.frame_image))
    assert whole.stats["toon"].pieces == {"reused": 1, "computed": n_drawings - 1}
    np.testing.assert_array_equal(shot.frame(10), frames.frame(10))

    again = ev.evaluate(["toon.frames"], frames=range(20, 26))
    assert again.stats["toon"].pieces["computed"] == 0
    for t in range(20, 26):
        np.testing.assert_array_equal(again.values[("toon", "frames")].frame(t), shot.frame(t))


def test_changing_c_keeps_the_drawings_it_does_not_change():
    """A drawing depends on its own poses, camera and style, not on the shot's other
    frames: after a change of c the key frames (S = 0 there) and the hold before the
    first key come back from the cache."""
    g = _small_wind_demo()
    ev = Evaluator(g)
    assert ev.evaluate(["toon.frames"]).ok
    g.set("transition.c", float(g.get("transition.c")) * 0.5)
    res = ev.evaluate(["toon.frames"])
    assert res.ok
    assert res.stats["toon"].pieces["reused"] >= 4  # at least the four key frames


def test_changing_c_rewrites_only_the_exported_frames_it_changes(tmp_path):
    """The exporters keep what they make from a drawing (under the toon's key for it, or
    the digest of its poses): after a change of c the drawings the toon kept are neither
    encoded again nor their files rewritten."""
    import os

    g = _small_wind_demo()
    ev = Evaluator(g, out_dir=tmp_path)
    first = ev.evaluate(["frames", "svg", "toon.frames"])
    assert first.ok
    written = {ext: sorted(tmp_path.rglob(f"*.{ext}")) for ext in ("png", "svg")}
    for f in written["png"] + written["svg"]:
        os.utime(f, ns=(1_000_000_000, 1_000_000_000))
    g.set("transition.c", float(g.get("transition.c")) * 0.5)
    res = ev.evaluate(["frames", "svg", "toon.frames"])
    assert res.ok
    kept = res.stats["toon"].pieces["reused"]
    assert kept >= 4  # at least the four key frames
    assert res.stats["frames"].pieces == {"reused": kept, "computed": res.stats["toon"].pieces["computed"]}
    assert res.stats["svg"].pieces["reused"] == kept
    before, after = first.values[("toon", "frames")], res.values[("toon", "frames")]
    same = set(before.image_keys) & set(after.image_keys)
    frames_kept = sum(after.image_keys[i] in same for i in after.frame_image)
    for ext in ("png", "svg"):
        untouched = [f for f in written[ext] if os.stat(f).st_mtime_ns == 1_000_000_000]
        assert len(untouched) == frames_kept, ext


def test_some_frames_of_a_head_moving_shot_are_those_of_the_whole_shot():
    """Where the matched units' heads move, the transition blends relative to the head:
    a request for some frames still gives those frames bit for bit (per-lock matching,
    head-move designs only)."""
    import hairgraph
    from tests.support.small_graphs import shrink

    def shot(frames=None):
        g = shrink(hairgraph.load(WIND), only=("impulses.", "sim."))
        g.set("impulses.grid_kinds", ["head_move"])
        g.set("find.mode", "per_lock")
        r = Evaluator(g).evaluate(["transition.animation"], frames=frames)
        assert r.ok, r.errors
        return r.outputs["transition"]["animation"]

    some = [3, 10, 11, 57, 90]
    whole, part = shot(), shot(some)
    assert np.abs(whole.head_pose[:, :3, 3]).max() > 1e-3  # the head moves
    assert np.array_equal(whole.points[some], part.points[some])
    assert np.array_equal(whole.boundary[some], part.boundary[some])
    assert np.array_equal(whole.head_pose[some], part.head_pose[some])
