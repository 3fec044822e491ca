"""The editor evaluates the frame in the viewer first: after an edit the viewed frame (and
the key frame under the sketch in the key-frame view) is drawn and shown before the rest
of the shot is rendered in the background, a newer edit drops the rest of an older job,
and scrubbing to a frame not drawn yet shows that it is being rendered (never another
frame's image)."""

from __future__ import annotations

import numpy as np

from tests.conftest import ROOT
from tests.support.small_graphs import shrink

WIND = ROOT / "graphs" / "wind_demo.hgraph"


def _small_wind_demo(w):
    assert w.open_file(WIND, confirm=False, offer_recovery=False)
    shrink(w.graph, WIND)


def test_the_viewed_frame_is_shown_before_the_others(make_window, qtbot):
    w = make_window(auto_eval=False)
    _small_wind_demo(w)
    w.evaluate_now()
    assert w.wait_for_evaluation(600) == "ok"
    w.frame_viewer.slider.setValue(30)

    shown = []
    w.frames_shown.connect(lambda frames: shown.append((frames, w.outputs["toon"]["frames"])))
    w.graph.set("transition.c", 0.37)
    with qtbot.waitSignal(w.frames_shown, timeout=600_000):
        w.evaluate_now()
    ((frames, partial),) = shown
    # the frame viewer's frame and the key frame under the sketch in the key-frame view
    key = w.keyframe_viewer.shown_frames()
    assert len(key) == 1 and frames == tuple(sorted({30, *key}))
    assert partial.rendered().tolist() == list(frames)  # nothing else drawn yet
    assert w.frame_viewer.has_frame(30) and w.frame_viewer.image.image is not None
    assert w.wait_for_evaluation(600) == "ok"
    whole = w.outputs["toon"]["frames"]
    assert whole.rendered().tolist() == list(range(whole.n_frames))
    np.testing.assert_array_equal(whole.frame(30), partial.frame(30))
    w.d_key.hide()  # a hidden key-frame view puts nothing of its own first
    assert w.live.viewed_frames() == (30,)


def test_a_newer_edit_drops_the_rest_of_the_older_job(make_window, qtbot):
    w = make_window(auto_eval=False)
    _small_wind_demo(w)
    w.evaluate_now()
    assert w.wait_for_evaluation(600) == "ok"
    w.graph.set("transition.c", 0.5)
    with qtbot.waitSignal(w.frames_shown, timeout=600_000):
        w.evaluate_now()
    first_gen = w.gen
    w.graph.set("transition.c", 2.0)  # while the first job renders the rest
    w.evaluate_now()
    assert w.wait_for_evaluation(600) == "ok"
    assert w.gen == first_gen + 1
    whole = w.outputs["toon"]["frames"]
    assert whole.rendered().tolist() == list(range(whole.n_frames))
    # the shown shot is the newest c's: the transition output it came from says so
    assert w.graph.get("transition.c") == 2.0 and "evaluated" in w.status_label.text()


def test_a_frame_not_drawn_yet_says_so(make_window, qtbot):
    from hairgraph.types.render import Frames

    w = make_window(auto_eval=False)
    images = np.zeros((1, 8, 8, 3), np.uint8)
    part = Frames(images=images, frame_image=np.array([-1, 0, -1], np.int32), fps=24.0)
    w.frame_viewer.set_data({"toon": {"frames": part}}, ["toon"], None)
    w.frame_viewer.slider.setValue(1)
    assert w.frame_viewer.has_frame(1) and w.frame_viewer.image.image is not None
    w.frame_viewer.slider.setValue(2)
    assert not w.frame_viewer.has_frame(2)
    assert w.frame_viewer.image.image is None and "rendering" in w.frame_viewer.image.placeholder


def test_a_pose_not_made_yet_says_so(make_window, qtbot):
    # an Animation of a frame request (no renderer in the graph): the frames not asked
    # for are NaN until the background pass, and are never drawn as lines
    from hairgraph.types import Animation, CameraTrack

    w = make_window(auto_eval=False)
    T, K, P = 3, 2, 4
    points = np.full((T, K, P, 3), np.nan, np.float32)
    points[1] = np.linspace(0.0, 0.1, K * P * 3, dtype=np.float32).reshape(K, P, 3)
    boundary = np.repeat(points[:, :, :, None], 2, axis=3)
    cam = CameraTrack(
        np.tile([0.0, 0.0, 1.0], (T, 1)),
        np.zeros((T, 3)),
        np.tile([0.0, 1.0, 0.0], (T, 1)),
        np.full(T, 30.0),
        64,
        48,
        24.0,
    )
    anim = Animation(
        points,
        boundary,
        np.full((T, 4, 4), np.nan, np.float32),
        cam,
        ("a", "b"),
        ("", ""),
        np.ones(K, np.float32),
        24.0,
        np.arange(T, dtype=np.int32),
    )
    w.frame_viewer.set_data({"transition": {"animation": anim}}, ["transition"], None)
    w.frame_viewer.slider.setValue(1)
    assert w.frame_viewer.has_frame(1) and "computing" not in w.frame_viewer.label.text()
    w.frame_viewer.slider.setValue(2)
    assert not w.frame_viewer.has_frame(2) and "computing" in w.frame_viewer.label.text()
