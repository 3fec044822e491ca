"""export.frames: a PNG per frame under --out, read back exactly; no half-written files."""

import imageio.v3 as iio
import numpy as np
import pytest

from hairgraph import EvalContext, NodeInputError
from hairgraph_nodes.export import _atomic
from hairgraph_nodes.export.frames import ExportFrames
from tests.support.frames import frames

NT = ExportFrames.__hairgraph_node__


def run(fr, out, **params):
    return ExportFrames().compute(fr, ctx=EvalContext("frames", out_dir=out), **{**NT.default_params(), **params})


def test_round_trip(tmp_path):
    fr = frames(5, on_twos=True)
    files = run(fr, tmp_path)["files"]
    assert files == [f"frames/frame_{i:04d}.png" for i in range(1, 6)]
    for t, name in enumerate(files):
        back = iio.imread(tmp_path / name)
        assert back.shape == (48, 64, 3) and np.array_equal(back, fr.frame(t))
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == [f.split("/")[1] for f in files]


def test_pattern_and_numbering(tmp_path):
    files = run(frames(2), tmp_path, pattern="x/shot_%03d.png", first_number=0)["files"]
    assert files == ["x/shot_000.png", "x/shot_001.png"]
    with pytest.raises(NodeInputError, match="integer field"):
        run(frames(2), tmp_path, pattern="x/no_number.png")


def test_refuses_paths_outside_out(tmp_path):
    with pytest.raises(NodeInputError):
        run(frames(2), tmp_path / "out", pattern="../escape_%04d.png")
    assert not (tmp_path / "escape_0001.png").exists()


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    def broken(target, data):
        with _atomic.atomic_path(target) as tmp:
            tmp.write_bytes(data[: len(data) // 2])
            raise OSError("disk full")

    monkeypatch.setattr("hairgraph_nodes.export.frames.write_bytes", broken)
    with pytest.raises(OSError):
        run(frames(3), tmp_path)
    assert list((tmp_path / "frames").iterdir()) == []


def test_a_frame_without_an_image_is_refused_before_anything_is_written(tmp_path):
    from hairgraph.types.render import Frames

    fr = frames(3)
    part = Frames(images=fr.images[:1], frame_image=np.array([0, -1, -1], np.int32), fps=fr.fps)
    with pytest.raises(NodeInputError, match="frame 1 was not rendered"):
        run(part, tmp_path)
    assert not (tmp_path / "frames").exists()
    ctx = EvalContext("frames", out_dir=tmp_path, frames=(0,))  # the frame it has: written
    assert ExportFrames().compute(part, ctx=ctx, **NT.default_params())["files"] == ["frames/frame_0001.png"]


def test_a_cel_frame_is_no_larger_than_pillows_filtered_png(tmp_path):
    """The unfiltered rows lose nothing on flat colours with anti-aliased outlines."""
    import io

    from PIL import Image

    from hairgraph_nodes.export.frames import png_bytes

    yy, xx = np.mgrid[0:360, 0:640]
    r = np.hypot(xx - 320.0, yy - 180.0)
    img = np.empty((360, 640, 3), np.uint8)
    img[:] = (219, 235, 250)  # background
    for radius, colour in ((150, (140, 84, 56)), (90, (89, 48, 38))):  # lit and shadow bands
        cover = np.clip(radius + 0.5 - r, 0.0, 1.0)[..., None]  # anti-aliased edge
        img[:] = np.round(img * (1 - cover) + np.asarray(colour) * cover).astype(np.uint8)
    ink = np.clip(1.5 - np.abs(r - 150.0), 0.0, 1.0)[..., None]  # a 3 px outline
    img[:] = np.round(img * (1 - ink)).astype(np.uint8)
    data = png_bytes(img)
    assert np.array_equal(iio.imread(data), img)
    pil = io.BytesIO()
    Image.fromarray(img).save(pil, format="PNG", compress_level=3)
    assert len(data) <= len(pil.getvalue())
