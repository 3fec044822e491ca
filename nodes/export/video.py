"""The ``export.video`` node: the shot as an MP4 (H.264 by x264 through PyAV) and a GIF."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types.render import Frames

from ._atomic import atomic_path


def x264_crf(quality: float) -> int:
    """The node's quality (1..10, 10 best) as x264's constant rate factor: imageio-ffmpeg's
    scale, which this node used first (7 -> 15), so saved graphs keep their files' quality."""
    return int((1.0 - float(quality) / 10.0) * 51)


def encode_mp4(path, frames: Frames, fps: float, quality: float, shot_frames=None) -> None:
    """Encode the frames ``shot_frames`` ((N,) int, ascending; None: every frame) as
    H.264, yuv420p, at a constant ``fps`` (a held drawing is repeated), for any
    player, to ``path``.

    Through PyAV (FFmpeg's libraries in this process): each distinct drawing is converted
    to YUV once and handed to x264 again for each frame of its hold, with no pipe to an
    ffmpeg process (a quarter less CPU than piping every frame's RGB to ffmpeg)."""
    import fractions

    import av

    w, h = frames.size
    # yuv420p needs even sizes: pad the last row / column rather than rescale.
    pad = ((0, h % 2), (0, w % 2), (0, 0))
    container = av.open(str(path), mode="w")
    try:
        stream = container.add_stream("libx264", rate=fractions.Fraction(fps).limit_denominator(1001))
        stream.width, stream.height, stream.pix_fmt = w + w % 2, h + h % 2, "yuv420p"
        stream.options = {"preset": "veryfast", "crf": str(x264_crf(quality))}
        stream.codec_context.thread_type = "AUTO"  # x264's frame threads, as the ffmpeg program uses
        shown, picture = None, None
        for pts, t in enumerate(range(frames.n_frames) if shot_frames is None else shot_frames):
            i = int(frames.frame_image[int(t)])
            if i != shown:
                img = frames.frame(int(t))
                if any(p[1] for p in pad[:2]):
                    img = np.pad(img, pad, mode="edge")
                # wrapped, not copied: swscale reads the drawing's own rows
                picture = av.VideoFrame.from_numpy_buffer(np.ascontiguousarray(img), format="rgb24").reformat(
                    format="yuv420p"
                )
                shown = i
            picture.pts = pts
            container.mux(stream.encode(picture))
        container.mux(stream.encode(None))  # flush the encoder's delayed frames
    finally:
        container.close()


def gif_images(frames: Frames, width: int, used=None) -> list:
    """The distinct drawings (those of ``used``, (D,) int indices into ``frames.images``;
    None: all) as palette images sharing one palette (no flicker from per-frame
    palettes), scaled to ``width`` pixels (0: full size)."""
    import av
    from PIL import Image

    w, h = frames.size
    size = (w, h) if not width or width >= w else (int(width), max(1, round(h * width / w)))
    images = frames.images if used is None else [frames.images[int(i)] for i in used]
    if size != (w, h):
        # Scaled by FFmpeg's swscale, area-averaging, straight from the RGB rows: half the
        # CPU of Pillow's (which first widens every pixel to four bytes), and within 0.6
        # levels on average of a Lanczos filter over the whole frame.
        images = [
            av.VideoFrame.from_numpy_buffer(np.ascontiguousarray(im), format="rgb24")
            .reformat(width=size[0], height=size[1], interpolation="AREA")
            .to_ndarray()
            for im in images
        ]
    rgb = [Image.fromarray(np.ascontiguousarray(im)) for im in images]
    # One palette from a strip of up to 8 drawings across the shot.
    pick = np.unique(np.linspace(0, len(rgb) - 1, min(8, len(rgb))).round().astype(int))
    strip = Image.new("RGB", (size[0], size[1] * len(pick)))
    for j, i in enumerate(pick):
        strip.paste(rgb[i], (0, size[1] * j))
    pal = strip.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    return [im.quantize(palette=pal, dither=Image.Dither.NONE) for im in rgb]


def encode_gif(path, frames: Frames, fps: float, width: int, shot_frames=None) -> None:
    """A looping GIF of ``shot_frames`` ((N,) int, ascending; None: every frame); a held
    drawing is one GIF frame shown for its whole hold.

    GIF delays are whole hundredths of a second: each is rounded so that the frames'
    start times stay within 5 ms of t / fps."""
    idx = np.asarray(frames.frame_image)
    if shot_frames is not None:
        idx = idx[np.asarray(shot_frames, dtype=np.int64)]
    used, idx = np.unique(idx, return_inverse=True)
    images = gif_images(frames, width, used)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    ends = np.r_[starts[1:], len(idx)]
    cs = lambda t: np.round(100.0 * t / fps).astype(int)  # noqa: E731
    durations = [int(10 * (e - s)) for s, e in zip(cs(starts), cs(ends))]
    seq = [images[idx[s]] for s in starts]
    seq[0].save(
        str(path),
        format="GIF",
        save_all=True,
        append_images=seq[1:],
        duration=durations if len(seq) > 1 else durations[0],
        loop=0,
        optimize=False,
        disposal=1,
    )


@node("export.video", version=1, category="Export", side_effect=True, frame_aware=True)
class ExportVideo:
    """Write the shot as an MP4 (H.264) and a looping GIF, at the shot's frame rate.

    The GIF is scaled to ``gif_width`` and shares
    one palette over the shot; each file is written to a temporary name and renamed.
    An evaluation of some frames only (``run --frames``) writes a clip of just those.
    """

    frames = In(Frames, doc="the rendered shot")
    mp4 = Param("hair.mp4", kind="outpath", doc="MP4 file, relative to --out")
    gif = Param("hair.gif", kind="outpath", doc="GIF file, relative to --out")
    write_mp4 = Param(True, doc="write the MP4")
    write_gif = Param(True, doc="write the GIF")
    fps = Param(0.0, min=0.0, max=240.0, unit="1/s", doc="frames per second (0: the shot's, 24)")
    quality = Param(7.0, min=1.0, max=10.0, doc="MP4 quality (10 best; x264's CRF = 51 x (1 - quality / 10))")
    gif_width = Param(480, min=0, max=8192, unit="px", doc="GIF width (0: full size)")
    files = Out(list, doc="the files written, relative to --out")

    def compute(
        self,
        frames: Frames,
        *,
        mp4: str,
        gif: str,
        write_mp4: bool,
        write_gif: bool,
        fps: float,
        quality: float,
        gif_width: int,
        ctx,
    ) -> dict:
        if frames.n_frames == 0:
            raise NodeInputError("frames: the shot has no frames")
        wanted = ctx.shot_frames(frames.n_frames)
        missing = frames.not_rendered(wanted)
        if missing:
            raise NodeInputError(f"frames: frame {missing[0]} was not rendered")
        shot_frames = None if ctx.frames is None else wanted
        rate = float(fps) or float(frames.fps) or 24.0
        jobs = []
        if write_mp4:
            jobs.append((mp4, lambda tmp: encode_mp4(tmp, frames, rate, quality, shot_frames)))
        if write_gif:
            jobs.append((gif, lambda tmp: encode_gif(tmp, frames, rate, gif_width, shot_frames)))
        ctx.progress(0.0, " and ".join(name for name, _ in jobs))

        # The MP4 (x264's threads) and the GIF (swscale and Pillow's C code, which let go
        # of the GIL) are encoded at the same time, each into its temporary file; both are
        # renamed into place only when both are whole (a failure leaves neither).
        with ExitStack() as files:
            temps = [files.enter_context(atomic_path(ctx.output_path(name))) for name, _ in jobs]
            with ThreadPoolExecutor(max_workers=max(1, len(jobs))) as pool:
                futures = [pool.submit(encode, tmp) for (_, encode), tmp in zip(jobs, temps)]
                for future in futures:
                    future.result()
        ctx.progress(1.0)
        return {"files": [name for name, _ in jobs]}
