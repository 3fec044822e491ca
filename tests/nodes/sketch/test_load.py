"""sketch.load: sketch.json and SVG files read, resampled, their cameras, the clear errors."""

import json

import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.camera.key import CameraKey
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


def test_svg_transformed_group_and_arc_load_to_the_right_pixels(tmp_path):
    svg = (
        '<svg xmlns="http://www.w3.org/2000/svg" width="640" height="480" viewBox="0 0 640 480">'
        '<g transform="translate(300 100) rotate(90)"><g transform="scale(2)">'
        '<path id="bang_c" transform="translate(5 0)" d="M 0 0 L 10 0 A 10 10 0 0 1 30 0"/></g></g>'
        '<path id="back_01" transform="matrix(1 0 0 1 10 20) skewX(45)" d="M 0 0 V 30"/></svg>'
    )
    (tmp_path / "t.svg").write_text(svg)
    (tmp_path / "t.svg.json").write_text(json.dumps({"width": 640, "height": 480, "frame": 3, "camera": CAM}))
    from hairgraph_nodes.sketch._svg import read_svg

    strands, _ = read_svg(svg)
    # x' = 300 - 2 y, y' = 100 + 2 (x + 5): the path's points, the arc's top at (20, -10) included
    bang = strands["bang_c"]
    assert np.allclose(bang[0], [300, 110]) and np.allclose(bang[1], [300, 130]) and np.allclose(bang[-1], [300, 170])
    arc = bang[2:]
    assert np.allclose(np.linalg.norm(arc - [300, 150], axis=1), 20.0)  # radius 10, scaled by 2
    assert np.isclose(arc[:, 0].max(), 320, atol=0.5)  # the arc's top (y = -10) lands at x' = 320
    # skewX(45) moves the tip of the vertical stroke 30 px right
    assert np.allclose(strands["back_01"], [[10, 20], [40, 50]])
    sk = load(tmp_path, ["t.svg"])["sketches"].sketches[0]
    assert sk.lock_ids == ("bang_c", "back_01") and np.allclose(sk.points[0, 0], [300, 110])
    assert np.allclose(sk.points[0, -1], [300, 170])


@pytest.mark.parametrize(
    "element,msg",
    [
        ('<path id="bang_c" d="M 0 0 L 3"/>', r"<path id='bang_c'>: malformed path data"),
        ('<path id="bang_c" d="10 10 L 3 4"/>', r"<path id='bang_c'>: path data must start with a command"),
        ('<path id="bang_c" transform="warp(2)" d="M 0 0 L 3 4"/>', r"<path id='bang_c'>: unsupported transform warp"),
        ('<g transform="rotate(a)"><path id="bang_c" d="M 0 0 L 3 4"/></g>', r"<g>: malformed transform"),
        ('<path d="M 0 0 L 3 4"/>', "without an id"),
    ],
)
def test_svg_bad_elements_are_one_clear_line(tmp_path, element, msg):
    (tmp_path / "b.svg").write_text(f'<svg xmlns="http://www.w3.org/2000/svg">{element}</svg>')
    (tmp_path / "b.svg.json").write_text(json.dumps({"width": 64, "height": 48, "frame": 0, "camera": CAM}))
    with pytest.raises(NodeInputError, match=msg) as e:
        load(tmp_path, ["b.svg"])
    assert str(e.value).startswith("b.svg: ") and "\n" not in str(e.value)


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
