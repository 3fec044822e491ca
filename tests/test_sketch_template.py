"""Sketch templates, lock listings and sketch.load's warnings.

``hairgraph sketch-template`` on the shipped wind_demo graph (shrunk by its
``ui.test_overrides``, as tests/test_example_graphs.py does) writes an SVG that
sketch.load reads back to the same strokes; ``hairgraph locks`` lists the hair model's
lock ids; sketch.load warns about strokes that start far from their lock's root and
about a wired key camera overriding a file's own; bad inputs exit 2 with one line.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from hairgraph import EvalContext
from hairgraph.cache import DiskCache
from hairgraph.evaluate import Evaluator
from hairgraph.fileformat import load
from tests.conftest import ROOT, cli_env
from tests.support.small_graphs import overrides_of, set_args

WIND = ROOT / "graphs" / "wind_demo.hgraph"
FRAME = 30
OVERRIDES = overrides_of(WIND)
SETS = set_args(WIND)


def _cli(*args, cwd, cache_env=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "hairgraph.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=cli_env(cache_env),
    )


def _one_line_exit_2(res, *words):
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """(folder, cache folder, template path): the shrunk wind_demo's frame 30 template,
    written by the CLI, its evaluation kept in a disk cache for the other tests."""
    d = tmp_path_factory.mktemp("template")
    cache = d / "cache"
    svg = d / "key30.svg"
    res = _cli("sketch-template", WIND, "--frame", FRAME, "--out", svg, "--cache", cache, *SETS, cwd=d)
    assert res.returncode == 0, res.stderr[-2000:]
    return d, cache, svg


def _graph(cache):
    g = load(WIND)
    for k, v in OVERRIDES.items():
        g.set(k, v)
    return g, Evaluator(g, disk=DiskCache(cache))


def test_template_svg_round_trips_through_sketch_load(shot):
    from hairgraph.sketch_template import build_template
    from hairgraph_nodes.common.arc_length import resample_polyline

    _d, cache, svg = shot
    text = svg.read_text()
    assert re.search(r'<image [^>]*href="data:image/png;base64,', text)
    assert '<metadata id="hgsketch">' in text
    g, ev = _graph(cache)
    t = build_template(g, FRAME, evaluator=ev, render=False)
    assert t.strokes.shape == (len(t.lock_ids), OVERRIDES["strands.links"] + 1, 2)
    for lock in t.lock_ids:
        m = re.search(rf'<path id="{lock}"[^>]* d="M [^"]+"[^>]* fill="none" stroke="#', text)
        assert m, lock

    g.set("sketches.paths", [str(svg)])  # the file as it is, camera.key still wired in
    res = ev.evaluate(["sketches.sketches"])
    assert not res.errors, res.errors
    assert res.stats["sketches"].warnings == []  # a good sketch: no warning
    (sk,) = res.values[("sketches", "sketches")].sketches
    assert sk.frame == FRAME and set(sk.lock_ids) == set(t.lock_ids)
    assert (sk.camera.width, sk.camera.height) == (t.width, t.height) == (1280, 720)
    for lock, raw, pts in zip(sk.lock_ids, sk.raw, sk.points, strict=True):
        want = t.strokes[t.lock_ids.index(lock)]
        assert raw.shape == want.shape and np.abs(raw - want).max() < 0.1, lock
        assert np.abs(pts - resample_polyline(want, sk.points.shape[1] - 1)).max() < 0.1, lock

    # and without the wired camera, the file's own camera frames it the same
    sk2 = _load_direct(g, ev, svg)
    assert np.abs(sk2.points - sk.points).max() < 1e-6
    # as an editor may save it: the size in points (96 px per inch), the same pixels
    pt = svg.with_name("key30_pt.svg")
    pt.write_text(text.replace('width="1280" height="720" viewBox', 'width="960pt" height="540pt" viewBox', 1))
    sk3 = _load_direct(g, ev, pt)
    assert np.abs(sk3.points - sk.points).max() < 1e-6


def _load_direct(g, ev, path):
    from hairgraph_nodes.sketch.load import SketchLoad

    model = ev.pull("strands.model")
    ctx = EvalContext("sketches")
    out = SketchLoad().compute(model, None, paths=[str(path)], frames=120, ctx=ctx)
    assert ctx.warnings == []
    return out["sketches"].sketches[0]


def test_template_background_is_the_rendered_frame(shot):
    import base64
    import io

    from PIL import Image

    _d, _cache, svg = shot
    uri = re.search(r'href="data:image/png;base64,([^"]+)"', svg.read_text()).group(1)
    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(uri))).convert("RGB"))
    assert img.shape == (720, 1280, 3)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 10  # a drawing, not a flat colour


def test_locks_lists_the_lock_ids(shot, tmp_path):
    _d, cache, _svg = shot
    g, ev = _graph(cache)
    model = ev.pull("strands.model")
    res = _cli("locks", WIND, "--json", "--cache", cache, *SETS, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    locks = json.loads(res.stdout)["locks"]
    assert [r["id"] for r in locks] == list(model.lock_ids)
    assert [r["group"] for r in locks] == list(model.groups)
    res = _cli("locks", WIND, "--cache", cache, *SETS, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = dict(line.split(": ", 1) for line in res.stdout.strip().splitlines())
    assert set(lines) == set(model.groups)
    assert sorted(i for v in lines.values() for i in v.split()) == sorted(model.lock_ids)
    assert "bang_c" in lines["bangs"].split()


def test_bad_inputs_exit_2_with_one_line(shot, tmp_path):
    _d, cache, _svg = shot
    c = ["--cache", cache, *SETS]
    _one_line_exit_2(_cli("locks", tmp_path / "nope.hgraph", cwd=tmp_path), "nope.hgraph")
    _one_line_exit_2(
        _cli("sketch-template", tmp_path / "nope.hgraph", "--frame", 1, "--out", "a.svg", cwd=tmp_path), "nope.hgraph"
    )
    (tmp_path / "broken.hgraph").write_text("{not json")
    _one_line_exit_2(_cli("locks", tmp_path / "broken.hgraph", cwd=tmp_path), "broken.hgraph")
    _one_line_exit_2(_cli("locks", WIND, "--set", "strands.links=lots", cwd=tmp_path), "strands.links")
    st = ("sketch-template", WIND)
    _one_line_exit_2(_cli(*st, "--frame", 9999, "--out", tmp_path / "a.svg", *c, cwd=tmp_path), "--frame 9999")
    _one_line_exit_2(_cli(*st, "--frame", -1, "--out", tmp_path / "a.svg", *c, cwd=tmp_path), "--frame -1")
    _one_line_exit_2(_cli(*st, "--frame", 3, "--out", tmp_path / "a.png", *c, cwd=tmp_path), "a.png", ".svg")
    _one_line_exit_2(_cli(*st, "--frame", "x", "--out", tmp_path / "a.svg", cwd=tmp_path), "--frame")
    _one_line_exit_2(_cli(*st, "--out", tmp_path / "a.svg", cwd=tmp_path), "--frame")
    _one_line_exit_2(_cli(*st, "--frame", 3, "--out", tmp_path / "a.svg", "--width", 4, *c, cwd=tmp_path), "--width")
    assert not (tmp_path / "a.svg").exists()


# sketch.load's warnings ---------------------------------------------------------------
CAM = {"position": [0.0, 0.02, 0.8], "target": [0.0, -0.01, 0.0], "up": [0.0, 1.0, 0.0], "fov_deg": 30.0}


@pytest.fixture(scope="module")
def hair():
    from tests.support.sim_fixtures import small_hair

    return small_hair()


def _roots(hair, cam=CAM, w=640, h=360):
    from hairgraph_nodes.common.cameras import make_camera

    c = make_camera(cam["position"], cam["target"], cam["up"], cam["fov_deg"], w, h)
    uv, _ = c.project(np.asarray(hair.rest_points, np.float64))
    return {lock: uv[k] for k, lock in enumerate(hair.lock_ids)}  # (L+1, 2) each


def _sketch(tmp_path, name, strands, camera=CAM):
    doc = {"format": "hgsketch", "version": 1, "width": 640, "height": 360, "frame": 10, "camera": camera}
    doc["strands"] = {k: np.asarray(v).tolist() for k, v in strands.items()}
    (tmp_path / name).write_text(json.dumps(doc))
    return name


def _load(hair, tmp_path, paths, cameras=None, **params):
    from hairgraph_nodes.sketch.load import SketchLoad

    ctx = EvalContext("sketches", base_dir=tmp_path)
    SketchLoad().compute(hair, cameras, paths=paths, frames=120, ctx=ctx, **params)
    return ctx.warnings


def _key(**over):
    from hairgraph_nodes.camera.key import CameraKey

    p = {**CAM, "frame": 10, "width": 640, "height": 360, **over}
    return CameraKey().compute(None, **p)["keys"]


def test_no_warning_for_a_good_sketch(hair, tmp_path):
    r = _roots(hair)
    good = _sketch(tmp_path, "good.sketch.json", {"bang_c": r["bang_c"], "side_l1": r["side_l1"] + [3.0, 2.0]})
    assert _load(hair, tmp_path, [good]) == []
    assert _load(hair, tmp_path, [good], cameras=_key()) == []  # the same camera wired in: nothing overridden


def test_warns_when_a_stroke_starts_far_from_its_root(hair, tmp_path):
    r = _roots(hair)
    far = _sketch(tmp_path, "far.sketch.json", {"bang_c": r["bang_c"] + [40.0, 0.0], "side_l1": r["side_l1"]})
    (w,) = _load(hair, tmp_path, [far])
    assert "far.sketch.json" in w and "'bang_c'" in w and "40.0 px" in w and "root_warn_px 25" in w
    assert _load(hair, tmp_path, [far], root_warn_px=50.0) == []
    assert _load(hair, tmp_path, [far], root_warn_px=0.0) == []  # 0: never
    rev = _sketch(tmp_path, "rev.sketch.json", {"side_l1": r["side_l1"][::-1]})
    (w,) = _load(hair, tmp_path, [rev])
    assert "'side_l1'" in w and "tip to root" in w


def test_warns_when_a_wired_camera_overrides_the_files(hair, tmp_path):
    r = _roots(hair)
    own = _sketch(tmp_path, "own.sketch.json", {"bang_c": r["bang_c"]})
    ws = _load(hair, tmp_path, [own], cameras=_key(fov_deg=31.0))
    (w,) = ws
    assert "own.sketch.json" in w and "overrides its own camera" in w and "the wired one wins" in w
    # no camera of its own: nothing to override, no warning
    d = json.loads((tmp_path / own).read_text())
    del d["camera"]
    (tmp_path / "nocam.sketch.json").write_text(json.dumps(d))
    assert _load(hair, tmp_path, ["nocam.sketch.json"], cameras=_key()) == []
