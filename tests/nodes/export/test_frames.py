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


def _keyed(fr, keys):
    from hairgraph.types.render import Frames

    return Frames(images=fr.images, frame_image=fr.frame_image, fps=fr.fps, image_keys=tuple(keys))


def _run_cached(fr, out, memory):
    ctx = EvalContext("frames", out_dir=out, memory=memory, piece_scope="export.frames@1")
    files = ExportFrames().compute(fr, ctx=ctx, **NT.default_params())["files"]
    return files, dict(ctx.pieces)


def test_a_rerun_rewrites_only_the_frames_whose_drawing_changed(tmp_path):
    """Drawings with the same key are not encoded again, and their files (which hold the
    same bytes) are left untouched; a changed drawing's frames are rewritten."""
    import os

    from hairgraph.cache import MemoryCache

    memory = MemoryCache()
    fr = frames(6, on_twos=True)  # 3 drawings, each held 2 frames
    files, pieces = _run_cached(_keyed(fr, ["a", "b", "c"]), tmp_path, memory)
    assert pieces == {"reused": 0, "computed": 3}
    for f in files:  # an old time: a rewrite is seen whatever the clock's resolution
        os.utime(tmp_path / f, ns=(1_000_000_000, 1_000_000_000))
    stamp = {f: os.stat(tmp_path / f).st_mtime_ns for f in files}

    changed = fr.images.copy()
    changed[1, :5] = (255, 0, 0)  # drawing 1 (frames 2 and 3) drawn again, differently
    fr2 = _keyed(type(fr)(images=changed, frame_image=fr.frame_image, fps=fr.fps), ["a", "b2", "c"])
    files2, pieces = _run_cached(fr2, tmp_path, memory)
    assert files2 == files and pieces == {"reused": 2, "computed": 1}
    touched = sorted(f for f in files if os.stat(tmp_path / f).st_mtime_ns != stamp[f])
    assert touched == ["frames/frame_0003.png", "frames/frame_0004.png"]
    for t, name in enumerate(files):
        assert np.array_equal(iio.imread(tmp_path / name), fr2.frame(t))


def test_a_file_changed_on_disk_is_written_again(tmp_path):
    """A kept encoding is compared with the file, not trusted: a file edited or truncated
    since is replaced by the frame's bytes."""
    from hairgraph.cache import MemoryCache

    memory = MemoryCache()
    fr = _keyed(frames(2), ["a", "b"])
    files, _ = _run_cached(fr, tmp_path, memory)
    (tmp_path / files[0]).write_bytes(b"not a png")
    (tmp_path / files[1]).unlink()
    _, pieces = _run_cached(fr, tmp_path, memory)
    assert pieces == {"reused": 2, "computed": 0}
    for t, name in enumerate(files):
        assert np.array_equal(iio.imread(tmp_path / name), fr.frame(t))


def test_kept_encodings_are_the_encoders_bytes(tmp_path):
    """A PNG found in the cache is byte for byte what encoding the drawing now gives."""
    from hairgraph.cache import MemoryCache
    from hairgraph_nodes.export.frames import png_bytes

    memory = MemoryCache()
    fr = _keyed(frames(3), ["a", "b", "c"])
    _run_cached(fr, tmp_path / "one", memory)
    files, pieces = _run_cached(fr, tmp_path / "two", memory)  # all three found, none encoded
    assert pieces == {"reused": 3, "computed": 0}
    for t, name in enumerate(files):
        assert (tmp_path / "two" / name).read_bytes() == png_bytes(fr.frame(t))
