"""timeline.on_twos: drawings held for 2 or 3 frames, data repeated to match."""

import numpy as np
import pytest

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


def units_at(key_frames):
    """DeformedUnits carrying only what on_twos reads: the key frames."""
    from hairgraph.types.sketch import DeformedUnits

    M = len(key_frames)
    z = np.zeros((M, 1, 2, 3, 3))
    return DeformedUnits(
        key_frames=np.asarray(key_frames, np.int64),
        points=z,
        boundary=np.stack([z, z], -2),
        head_pose=np.tile(np.eye(4), (M, 1, 1, 1)),
        key_offset=np.zeros((M, 2), np.int64),
        sequence=np.zeros((M, 2), np.int64),
        angle_offsets=np.zeros((M, 2, 2)),
        lock_ids=("a", "b"),
    )


def test_odd_key_frames_are_shown_and_held_twos_elsewhere():
    T = 20
    keys = [3, 8, 13]
    out = OnTwos().compute(anim(T), units_at(keys), hold=2, hold_camera=True)["held"]
    d = out.drawing.tolist()
    assert d == [0, 0, 2, 3, 3, 5, 5, 7, 8, 8, 10, 10, 12, 13, 13, 15, 15, 17, 17, 19]
    for k in keys:  # every key frame shows its own drawing, and the data follow it
        assert d[k] == k and out.points[k, 0, 0, 0] == k and out.camera.positions[k, 0] == k
    # every drawing starting at or after a key is held 2 frames, except where the shot ends
    runs = np.split(np.arange(T), np.flatnonzero(np.diff(d)) + 1)
    for r in runs:
        if r[0] >= keys[0] and r[-1] < T - 1 and r[-1] + 1 not in keys:
            assert len(r) == 2, r
    # first frame shows itself; the last is a drawing of its own or holds the one before
    assert d[0] == 0 and d[-1] in (T - 1, T - 2)


def test_key_param_and_units_combine_and_first_last_frames():
    a = anim(9)
    out = OnTwos().compute(a, units_at([5]), hold=2, hold_camera=False, keys=[0, 8])["held"]
    assert out.drawing.tolist() == [0, 0, 2, 2, 4, 5, 5, 7, 8]  # last frame a key: shown
    assert out.camera.positions[:, 0].tolist() == list(range(9))  # camera on ones
    three = OnTwos().compute(a, hold=3, hold_camera=True, keys=[4])["held"]
    assert three.drawing.tolist() == [0, 0, 0, 3, 4, 4, 4, 7, 7]


def test_without_keys_the_old_grid_stays_and_bad_keys_refused():
    from hairgraph import NodeInputError

    a = anim(7)
    assert OnTwos().compute(a, None, hold=2, hold_camera=True, keys=[])["held"].drawing.tolist() == [
        0,
        0,
        2,
        2,
        4,
        4,
        6,
    ]
    with pytest.raises(NodeInputError, match="outside the shot"):
        OnTwos().compute(a, hold=2, hold_camera=True, keys=[7])
    with pytest.raises(NodeInputError, match="whole frame"):
        OnTwos().compute(a, hold=2, hold_camera=True, keys=[1.5])


def test_version_1_graph_loads_with_the_old_behaviour():
    from hairgraph.catalog import default_registry
    from hairgraph.fileformat import graph_from_document

    doc = {
        "format": "hgraph",
        "version": 1,
        "nodes": {"twos": {"type": "timeline.on_twos", "type_version": 1, "params": {"hold": 2, "hold_camera": True}}},
        "edges": [],
    }
    g = graph_from_document(doc, "old.hgraph", default_registry())
    assert g.get("twos.keys") == [] and g.nodes["twos"].type.version == 2
    assert g.nodes["twos"].type.inputs["units"].optional
