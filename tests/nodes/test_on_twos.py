"""timeline.on_twos: drawings held for 2 or 3 frames, data repeated to match."""

import numpy as np

from hairgraph.types import Animation, CameraTrack
from hairgraph_nodes.timeline.on_twos import OnTwos


def anim(T=7):
    z = np.zeros((T, 3))
    pts = np.arange(T, dtype=np.float32)[:, None, None, None] * np.ones((T, 2, 3, 3), np.float32)
    cam = CameraTrack(z + np.arange(T)[:, None], z, z + [0, 1, 0], np.full(T, 30.0), 64, 48, 24.0)
    return Animation(
        points=pts,
        boundary=np.stack([pts, pts], -2),
        head_pose=np.tile(np.eye(4, dtype=np.float32), (T, 1, 1)),
        camera=cam,
        lock_ids=("a", "b"),
        groups=("g", "g"),
        thickness=np.ones(2, np.float32),
        fps=24.0,
        drawing=np.arange(T, dtype=np.int32),
    )


def test_twos_and_threes():
    a = anim()
    two = OnTwos().compute(a, hold=2, hold_camera=True)["held"]
    assert two.drawing.tolist() == [0, 0, 2, 2, 4, 4, 6] and two.drawing.dtype == np.int32
    assert two.points[:, 0, 0, 0].tolist() == [0, 0, 2, 2, 4, 4, 6]
    assert two.boundary.shape == a.boundary.shape and two.n_frames == 7
    assert two.camera.positions[:, 0].tolist() == [0, 0, 2, 2, 4, 4, 6]
    three = OnTwos().compute(a, hold=3, hold_camera=False)["held"]
    assert three.drawing.tolist() == [0, 0, 0, 3, 3, 3, 6]
    assert three.camera.positions[:, 0].tolist() == list(range(7))  # camera on ones


def test_twos_of_twos_keeps_drawings():
    two = OnTwos().compute(anim(), hold=2, hold_camera=True)["held"]
    again = OnTwos().compute(two, hold=2, hold_camera=True)["held"]
    assert again.drawing.tolist() == two.drawing.tolist()
