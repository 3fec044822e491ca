"""camera.track: the key cameras interpolated over the shot, keys outside it refused."""

import numpy as np
import pytest

from hairgraph import NodeInputError
from hairgraph_nodes.camera.track import CameraTrackNode
from tests.nodes.camera.test_key import key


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
