"""Remake the README's pictures from the current code: ``python tools/make_readme_pictures.py``.

This script owns how docs/wind_demo_frame.png (one rendered frame), docs/wind_demo.gif
(the shot's GIF), docs/wind_demo_keys.png (the four key frames as rendered, each with
its sketch drawn over it in red, in the sketch's own pixels), docs/own_head.png (the
README's own-character example, a frame of it) and docs/editor.png (the editor's
``--screenshot``) are made, so they always show what the code does. It runs the graphs
as a user does, through the command line, into a temporary folder.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FRAME = 40  # the frame of wind_demo the README shows (0-based), mid-gust
OWN_FRAME = 40


def _hairgraph(*args, env=None) -> None:
    cmd = [sys.executable, "-m", "hairgraph.cli", *map(str, args)]
    subprocess.run(cmd, check=True, cwd=ROOT, env=env)


def key_frames_sheet(out: Path, graph: Path, target: Path) -> None:
    """The key frames as rendered with their sketches (as drawn) over them, two by two."""
    from PIL import Image, ImageDraw

    import hairgraph

    g = hairgraph.load(graph)
    sketches = g.evaluate("sketches.sketches")  # files only: the sketches as sketch.load reads them
    first = int(g.get("frames.first_number"))
    pattern = g.get("frames.pattern")
    tiles = []
    for sk in sketches.sketches:
        t = int(sk.frame)
        img = Image.open(out / (pattern % (first + t))).convert("RGB")
        sx, sy = img.width / sk.camera.width, img.height / sk.camera.height
        draw = ImageDraw.Draw(img)
        for raw in sk.raw:
            pts = [(float(x) * sx, float(y) * sy) for x, y in np.asarray(raw)]
            draw.line(pts, fill=(220, 20, 30), width=4, joint="curve")
        draw.text((12, 10), f"key frame {t}", fill=(0, 0, 0))
        tiles.append(img.resize((img.width // 2, img.height // 2), Image.Resampling.LANCZOS))
    cols = 2
    rows = -(-len(tiles) // cols)
    tw, th = tiles[0].size
    sheet = Image.new("RGB", (cols * tw, rows * th), (255, 255, 255))
    for i, tile in enumerate(tiles):
        sheet.paste(tile, ((i % cols) * tw, (i // cols) * th))
    sheet.save(target, optimize=True)


def main() -> None:
    import os

    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", PYOPENGL_PLATFORM="egl")
    graph = ROOT / "graphs" / "wind_demo.hgraph"
    with tempfile.TemporaryDirectory(prefix="hairgraph-pictures-") as tmp:
        out = Path(tmp) / "out"
        _hairgraph("run", graph, "--out", out, "--quiet", env=env)
        frames = out / "wind_demo" / "frames"
        shutil.copyfile(frames / f"frame_{FRAME + 1:04d}.png", DOCS / "wind_demo_frame.png")
        shutil.copyfile(out / "wind_demo.gif", DOCS / "wind_demo.gif")
        key_frames_sheet(out, graph, DOCS / "wind_demo_keys.png")

        head = Path(tmp) / "my_head.glb"
        subprocess.run([sys.executable, str(ROOT / "tools" / "make_user_head.py"), str(head)], check=True, env=env)
        mine = Path(tmp) / "out_mine"
        _hairgraph(
            "run",
            graph,
            "--out",
            mine,
            "--quiet",
            "--frames",
            OWN_FRAME,
            "--set",
            f"head.path={head}",
            "--set",
            "head.fit_height=0.2",
            "--set",
            "head.recenter=true",
            "--set",
            "strands.fit_to_head=true",
            env=env,
        )
        shutil.copyfile(mine / "wind_demo" / "frames" / f"frame_{OWN_FRAME + 1:04d}.png", DOCS / "own_head.png")
    _hairgraph("editor", graph, "--screenshot", DOCS / "editor.png", env=env)
    print("wrote", ", ".join(str(p.relative_to(ROOT)) for p in sorted(DOCS.glob("*.png"))) + ", docs/wind_demo.gif")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
