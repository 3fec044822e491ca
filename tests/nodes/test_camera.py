"""camera.key / camera.track: pinhole conventions, interpolation, errors."""

import numpy as np
import pytest

from hairgraph import NodeInputError
from hairgraph_nodes.camera._pinhole import make_camera, project
from hairgraph_nodes.camera.key import CameraKey
from hairgraph_nodes.camera.track import CameraTrackNode


def key(frame, pos, previous=None, **kw):
    p = dict(target=[0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0], fov_deg=30.0, width=640, height=480) | kw
    return CameraKey().compute(previous, frame=frame, position=pos, **p)


def test_pinhole_origin_top_left_v_down():
    cam = make_camera([0, 0, 1], [0, 0, 0], [0, 1, 0], 90.0, 200, 100)
    uv, z = project(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]), cam)
    assert np.allclose(uv[0], [100, 50]) and np.allclose(z, 1.0)
    assert uv[1, 0] > 100 and np.isclose(uv[1, 1], 50)  # +x is to the right
    assert uv[2, 1] < 50  # up is toward v = 0 (v grows downward)
    assert np.isclose(uv[2, 1], 50 - 0.1 * 50)  # focal = (h/2)/tan(45 deg) = 50 px


@pytest.mark.parametrize(
    "kw,msg",
    [
        (dict(position=[0, 0, 0]), "looks nowhere"),
        (dict(up=[0, 0, 1]), "parallel"),
        (dict(up=[0, 0, 0]), "zero vector"),
    ],
)
def test_camera_looking_nowhere_refused(kw, msg):
    with pytest.raises(NodeInputError, match=msg):
        key(0, kw.pop("position", [0, 0, 1]), **kw)


def test_keys_chain_sorted_and_duplicates_refused():
    k1 = key(40, [1, 0, 1])["keys"]
    k2 = key(0, [0, 0, 1], previous=k1)["keys"]
    assert k2.frames.tolist() == [0, 40]
    with pytest.raises(NodeInputError, match="frame 40"):
        key(40, [0, 0, 2], previous=k2)


def test_track_linear_position_and_no_flip():
    keys = key(0, [0.0, 0.0, 1.0])["keys"]
    keys = key(10, [1.0, 0.0, 0.0], previous=keys, up=[0.0, 1.0, 0.2])["keys"]
    tr = CameraTrackNode().compute(keys, frames=20, fps=24.0)["track"]
    assert tr.n_frames == 20
    assert np.allclose(tr.positions[5], [0.5, 0.0, 0.5])  # linear between keys
    assert np.allclose(tr.positions[15], [1.0, 0.0, 0.0])  # held after the last key
    fwd = tr.targets - tr.positions
    assert np.allclose((tr.ups * fwd).sum(1), 0.0, atol=1e-9)  # orthogonal to the view
    assert np.all((tr.ups[1:] * tr.ups[:-1]).sum(1) > 0.99)  # no flips or jumps
    assert np.all(tr.ups[:, 1] > 0.9)


def test_track_key_outside_shot():
    keys = key(50, [0.0, 0.0, 1.0])["keys"]
    with pytest.raises(NodeInputError, match="outside"):
        CameraTrackNode().compute(keys, frames=20, fps=24.0)
