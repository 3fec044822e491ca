"""export.video: MP4 and GIF read back with imageio: frame count, size, rate; atomic writes."""

import imageio.v2 as iio2
import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image

from hairgraph import EvalContext
from hairgraph_nodes.export.video import ExportVideo
from tests.support.frames import frames

NT = ExportVideo.__hairgraph_node__


def run(fr, out, **params):
    return ExportVideo().compute(fr, ctx=EvalContext("video", out_dir=out), **{**NT.default_params(), **params})


def test_mp4_and_gif_round_trip(tmp_path):
    fr = frames(8)
    assert run(fr, tmp_path, gif_width=0)["files"] == ["hair.mp4", "hair.gif"]
    reader = iio2.get_reader(tmp_path / "hair.mp4", format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        assert reader.count_frames() == 8 and meta["size"] == (64, 48) and meta["fps"] == 24.0
        first = reader.get_data(0)
    finally:
        reader.close()
    assert np.abs(first.astype(int) - fr.frame(0)).mean() < 4  # lossy, but close
    gif = iio.imread(tmp_path / "hair.gif", index=None)
    assert gif.shape[:3] == (8, 48, 64)
    assert np.array_equal(gif[3][..., :3], fr.frame(3))  # few colours: the shared palette is exact


def test_mp4_repeats_held_drawings_at_a_constant_rate_and_pads_odd_sizes(tmp_path):
    fr = frames(8, on_twos=True, w=63, h=47)
    run(fr, tmp_path, write_gif=False, fps=30.0)
    reader = iio2.get_reader(tmp_path / "hair.mp4", format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        assert reader.count_frames() == 8 and meta["size"] == (64, 48) and meta["fps"] == 30.0
        shown = [reader.get_data(t)[:47, :63].astype(int) for t in range(8)]
    finally:
        reader.close()
    for t in range(8):  # each frame shows its drawing (a held one twice), lossy but close
        assert np.abs(shown[t] - fr.frame(t)).mean() < 4
    assert np.abs(shown[0] - shown[2]).mean() > 4 * np.abs(shown[0] - shown[1]).mean()


def test_gif_holds_drawings_on_twos_and_keeps_time(tmp_path):
    fr = frames(8, on_twos=True, w=96, h=64)
    run(fr, tmp_path, write_mp4=False, gif_width=48)
    assert not (tmp_path / "hair.mp4").exists()
    im = Image.open(tmp_path / "hair.gif")
    durations = []
    for i in range(im.n_frames):
        im.seek(i)
        durations.append(im.info["duration"])
    assert im.size == (48, 32) and im.n_frames == 4  # one GIF frame per held drawing
    assert abs(sum(durations) - 8 * 1000 / 24) <= 10


def test_failed_encode_leaves_nothing(tmp_path, monkeypatch):
    def broken(path, *a):
        with open(path, "wb") as f:
            f.write(b"half a video")
        raise RuntimeError("ffmpeg died")

    monkeypatch.setattr("hairgraph_nodes.export.video.encode_mp4", broken)
    with pytest.raises(RuntimeError):
        run(frames(3), tmp_path)
    assert list(tmp_path.iterdir()) == []
