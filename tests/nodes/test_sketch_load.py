"""sketch.load: sketch.json and SVG reading, arc-length resampling, the clear errors."""

import json

import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.camera.key import CameraKey
from hairgraph_nodes.sketch._resample import resample_polyline
from hairgraph_nodes.sketch._svg import parse_path
from hairgraph_nodes.sketch.load import SketchLoad


class Model:  # the parts of a HairModel sketch.load reads
    lock_ids = ("bang_c", "side_l1", "back_01")
    n_locks = 3
    n_links = 4

    def lock_index(self, lock):
        return self.lock_ids.index(lock)


CAM = {"position": [0, 0, 1], "target": [0, 0, 0], "up": [0, 1, 0], "fov_deg": 30}


def write(tmp_path, name, **over):
    doc = {"format": "hgsketch", "version": 1, "width": 640, "height": 480, "frame": 10, "camera": CAM}
    doc["strands"] = {"bang_c": [[320, 100], [320, 150], [330, 250]]}
    doc.update(over)
    (tmp_path / name).write_text(json.dumps(doc))
    return name


def load(tmp_path, paths, cameras=None, frames=120):
    ctx = EvalContext("sketches", base_dir=tmp_path)
    return SketchLoad().compute(Model(), cameras, paths=paths, frames=frames, ctx=ctx)


def test_resample_equal_arc_length():
    p = resample_polyline(np.array([[0, 0], [0, 0], [10, 0], [10, 30]]), 4)  # duplicate point allowed
    assert p.shape == (5, 2)
    assert np.allclose(np.linalg.norm(np.diff(p, axis=0), axis=1), 10.0)
    assert np.allclose(p[0], [0, 0]) and np.allclose(p[-1], [10, 30])


def test_json_loaded_sorted_resampled(tmp_path):
    a = write(tmp_path, "b.sketch.json", frame=40)
    b = write(tmp_path, "a.sketch.json", frame=5, strands={"side_l1": [[0, 0], [0, 40]], "bang_c": [[1, 1], [5, 5]]})
    out = load(tmp_path, [a, b])
    sk = out["sketches"]
    assert sk.frames.tolist() == [5, 40] and sk.n_links == 4
    first = sk.sketches[0]
    assert first.lock_ids == ("side_l1", "bang_c") and first.lock_index.tolist() == [1, 0]
    assert first.points.shape == (2, 5, 2)
    assert np.allclose(first.angles()[0], np.pi / 2)  # straight down: v grows downward
    assert out["keys"].frames.tolist() == [5, 40]


def test_svg_with_sidecar_and_metadata(tmp_path):
    svg = (
        '<svg xmlns="http://www.w3.org/2000/svg" width="640" height="480" viewBox="0 0 320 240">'
        '<g transform="translate(10 0)"><path id="bang_c" d="M 150 50 C 150 80 160 100 170 120"/></g>'
        '<polyline id="back_01" points="10,10 20,20 30,40"/></svg>'
    )
    (tmp_path / "k.svg").write_text(svg)
    (tmp_path / "k.svg.json").write_text(json.dumps({"width": 640, "height": 480, "frame": 3, "camera": CAM}))
    sk = load(tmp_path, ["k.svg"])["sketches"].sketches[0]
    assert sk.lock_ids == ("bang_c", "back_01") and sk.frame == 3
    assert np.allclose(sk.points[0, 0], [320, 100])  # translate then viewBox scale x2
    assert np.allclose(sk.points[0, -1], [360, 240])
    meta = svg.replace(
        "<g ",
        '<metadata id="hgsketch">'
        + json.dumps({"width": 640, "height": 480, "frame": 7, "camera": CAM})
        + "</metadata><g ",
    )
    (tmp_path / "m.svg").write_text(meta)
    assert load(tmp_path, ["m.svg"])["sketches"].frames.tolist() == [7]


def test_svg_path_commands():
    p = parse_path("m 0 0 l 10 0 h 5 v 5 Q 20 10 25 5 z")
    assert np.allclose(p[0], [0, 0]) and np.allclose(p[1], [10, 0]) and np.allclose(p[2], [15, 0])
    assert np.allclose(p[-1], [0, 0])


def test_svg_entities_refused(tmp_path):
    (tmp_path / "x.svg").write_text('<!DOCTYPE svg [<!ENTITY a "b">]><svg xmlns="http://www.w3.org/2000/svg"/>')
    (tmp_path / "x.svg.json").write_text(json.dumps({"width": 1, "height": 1, "frame": 0, "camera": CAM}))
    with pytest.raises(NodeInputError, match="x.svg: .*DOCTYPE"):
        load(tmp_path, ["x.svg"])


@pytest.mark.parametrize(
    "over,msg",
    [
        ({"strands": {"nope": [[0, 0], [1, 1]]}}, "lock 'nope' is not in the hair model"),
        ({"strands": {"bang_c": [[0, 0]]}}, "1 point"),
        ({"strands": {"bang_c": [[3, 3], [3, 3]]}}, "zero length"),
        ({"frame": 500}, "field 'frame' is 500, outside the shot"),
        ({"camera": dict(CAM, target=[0, 0, 1])}, "looks nowhere"),
        ({"camera": dict(CAM, up=[0, 0, 2])}, "parallel"),
        ({"width": 0}, "width"),
        ({"format": "other"}, "field 'format'"),
        ({"strands": {"bang_c": "x"}}, "strands.bang_c"),
    ],
)
def test_clear_errors(tmp_path, over, msg):
    name = write(tmp_path, "bad.sketch.json", **over)
    with pytest.raises(NodeInputError, match=msg) as e:
        load(tmp_path, [name])
    assert "bad.sketch.json" in str(e.value)


def test_two_sketches_one_frame_and_missing_file(tmp_path):
    a, b = write(tmp_path, "a.sketch.json"), write(tmp_path, "b.sketch.json")
    with pytest.raises(NodeInputError, match="also sketched"):
        load(tmp_path, [a, b])
    with pytest.raises(NodeInputError, match="missing.sketch.json: cannot read"):
        load(tmp_path, ["missing.sketch.json"])


def test_key_camera_input_overrides_and_fills(tmp_path):
    cams = CameraKey().compute(
        None,
        frame=0,
        position=[0.0, 0.0, 2.0],
        target=[0.0, 0.0, 0.0],
        up=[0.0, 1.0, 0.0],
        fov_deg=40.0,
        width=640,
        height=480,
    )["keys"]
    doc_path = tmp_path / "c.sketch.json"
    write(tmp_path, "c.sketch.json")
    d = json.loads(doc_path.read_text())
    del d["camera"]
    doc_path.write_text(json.dumps(d))
    with pytest.raises(NodeInputError, match="'camera' is missing"):
        load(tmp_path, ["c.sketch.json"])
    sk = load(tmp_path, ["c.sketch.json"], cameras=cams)["sketches"].sketches[0]
    assert sk.camera.fov_deg == 40.0
