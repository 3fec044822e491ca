"""export.svg: one parseable SVG per frame, one closed path per lock, named by lock id."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hairgraph import EvalContext
from hairgraph_nodes.common.demo_shot import demo_animation, demo_model
from hairgraph_nodes.export.svg import ExportSvg

NT = ExportSvg.__hairgraph_node__
SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def anim():
    head, model = demo_model()
    return head, demo_animation(model, 4, on_twos=True)


def test_round_trip(anim, tmp_path):
    head, anim = anim
    files = ExportSvg().compute(anim, ctx=EvalContext("svg", out_dir=tmp_path), **NT.default_params())["files"]
    assert files == [f"svg/frame_{i:04d}.svg" for i in range(1, 5)]
    roots = [ET.parse(tmp_path / f).getroot() for f in files]
    for root in roots:
        assert root.tag == SVG + "svg" and root.get("width") == "1280" and root.get("height") == "720"
        paths = list(root.iter(SVG + "path"))
        assert sorted(p.get("id") for p in paths) == sorted(anim.lock_ids)
        for p in paths:
            d = p.get("d")
            assert d.startswith("M") and d.endswith("Z") and "C" in d
            nums = np.array(
                [
                    float(x)
                    for x in d.replace("M", " ")
                    .replace("C", " ")
                    .replace("L", " ")
                    .replace("Z", " ")
                    .replace(",", " ")
                    .split()
                ]
            )
            assert np.isfinite(nums).all() and (nums > -100).all() and (nums < 1400).all()
    # On twos: frames 1 and 2 show one drawing, frame 3 the next.
    d = lambda r: [p.get("d") for p in r.iter(SVG + "path")]  # noqa: E731
    assert d(roots[0]) == d(roots[1]) and d(roots[1]) != d(roots[2])


def test_head_hides_the_locks_behind_it(anim, tmp_path):
    head, anim = anim
    ExportSvg().compute(anim, head, ctx=EvalContext("svg", out_dir=tmp_path), **NT.default_params())
    ids = [p.get("id") for p in ET.parse(tmp_path / "svg/frame_0001.svg").getroot().iter(SVG + "path")]
    at = ids.index("head")
    assert set(ids) == {"head", *anim.lock_ids}
    assert any(i.startswith("back") for i in ids[:at]) and any(i.startswith("bang") for i in ids[at:])


def test_a_rerun_rewrites_only_the_frames_whose_drawing_changed(anim, tmp_path):
    """A drawing whose boundary, camera and head pose are as before is not made again and
    its files are left untouched; a changed drawing's frames are rewritten, as a run
    without the cache writes them."""
    import dataclasses
    import os

    from hairgraph.cache import MemoryCache

    head, anim = anim
    memory = MemoryCache()

    def run(a, out):
        ctx = EvalContext("svg", out_dir=out, memory=memory, piece_scope="export.svg@1")
        files = ExportSvg().compute(a, head, ctx=ctx, **NT.default_params())["files"]
        return files, dict(ctx.pieces)

    files, pieces = run(anim, tmp_path / "out")
    assert pieces == {"reused": 0, "computed": 2}  # 4 frames on twos: 2 drawings
    for f in files:
        os.utime(tmp_path / "out" / f, ns=(1_000_000_000, 1_000_000_000))
    boundary = np.array(anim.boundary, copy=True)
    boundary[2] += 0.01  # the second drawing (frames 2 and 3) moves
    moved = dataclasses.replace(anim, boundary=boundary)
    _, pieces = run(moved, tmp_path / "out")
    assert pieces == {"reused": 1, "computed": 1}
    touched = [f for f in files if os.stat(tmp_path / "out" / f).st_mtime_ns != 1_000_000_000]
    assert touched == ["svg/frame_0003.svg", "svg/frame_0004.svg"]
    fresh = ExportSvg().compute(moved, head, ctx=EvalContext("svg", out_dir=tmp_path / "fresh"), **NT.default_params())
    for f in fresh["files"]:
        assert (tmp_path / "out" / f).read_bytes() == (tmp_path / "fresh" / f).read_bytes()
