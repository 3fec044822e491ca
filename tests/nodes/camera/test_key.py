"""camera.key: a key camera from its parameters, key cameras chained and sorted, errors."""

import pytest

from hairgraph import NodeInputError
from hairgraph_nodes.camera.key import CameraKey


def key(frame, pos, previous=None, **kw):
    p = dict(target=[0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0], fov_deg=30.0, width=640, height=480) | kw
    return CameraKey().compute(previous, frame=frame, position=pos, **p)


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
