"""Writes the example graphs (wind_demo, head_turn, second_character) and draws their
key sketches as an animator would, over the character's rest pose seen through each key
camera: each stroke starts at the lock's root, follows the lock's rest direction near
the root and sweeps toward where the wind pushes it, more toward the tip, with a little
flutter and the hand's wobble, drawn with a handful of unevenly spaced clicks. They are
drawn from an intent (wind direction, strength, flutter per key), never traced from a
simulated frame. Run: ``.venv/bin/python tools/make_graphs.py [--out FOLDER]`` (the
graphs into graphs/ or FOLDER, their sketches into its sketches/; tests/test_generators.py
checks the shipped files are reproduced); with ``--positions`` it only moves the nodes of
every graphs/*.hgraph to where the editor's "Lay out graph" puts them (after a node type
gained or lost a port, say), changing nothing else.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import hairgraph
from hairgraph.layout import layered_positions
from hairgraph.types.sketch import segment_angles, wrap_angle
from hairgraph_nodes.common.cameras import make_camera

GRAPHS = Path(__file__).resolve().parents[1] / "graphs"  # the shipped graphs of a checkout
W, H = 1280, 720
FRONT = {"position": [0.0, 0.02, 0.8], "target": [0.0, -0.01, 0.0], "up": [0.0, 1.0, 0.0], "fov_deg": 30.0}

# The impulses an animator designs for each shot (paper section 4): winds along the
# shot's own wind axis, at a few strengths, tilts and start times. A database of winds
# from every side would also let a sketch match hair blown toward or away from the
# camera, which looks the same in 2D and wrong in the shot.
SIDE_WIND = {  # wind_demo, second_character: +x and -x, 72 designs, 288 units of 5 frames
    "grid_kinds": ["wind"],
    "grid_directions": 2,
    "grid_strengths": [0.5, 1.0, 1.5, 2.0],
    "grid_elevations_deg": [-20.0, 0.0, 20.0],
    "grid_regions": ["uniform"],
    "grid_starts": [0.0, 0.25, 0.5],
}
TURN_WIND = {**SIDE_WIND, "grid_directions": 4, "grid_elevations_deg": [0.0, 20.0]}  # head_turn: 96 designs


def rest_model(head: str, layout: str):
    g = hairgraph.new()
    g.add("mesh.load_head", "head", path=head)
    g.add("hair.build_strands", "strands", layout=layout)
    g.connect("head.head", "strands.head")
    return g.evaluate("strands.model")


def draw_stroke(rest_uv, wind_uv, strength, flutter, phase, rng, clicks):
    """One stroke: (clicks, 2) pixel points, root first."""
    ang = segment_angles(rest_uv)  # (L,)
    seg = np.linalg.norm(np.diff(rest_uv, axis=0), axis=1)
    s_mid = (np.cumsum(seg) - seg / 2) / seg.sum()
    s = np.linspace(0, 1, 60)
    base = np.interp(s, s_mid, np.unwrap(ang))
    theta = base + strength * s**1.3 * wrap_angle(wind_uv - base) + flutter * s * np.sin(2 * np.pi * 1.3 * s + phase)
    step = seg.sum() * rng.uniform(0.95, 1.05) / (len(s) - 1)
    pts = np.concatenate([[rest_uv[0]], rest_uv[0] + np.cumsum(step * np.stack([np.cos(theta), np.sin(theta)], 1), 0)])
    pts = pts[:-1]
    t = np.linspace(0.0, 1.0, clicks)
    t[1:-1] += rng.uniform(-0.3, 0.3, clicks - 2) / (clicks - 1)  # clicks roughly, not exactly, even
    idx = t * (len(pts) - 1)
    out = np.stack([np.interp(idx, np.arange(len(pts)), pts[:, i]) for i in range(2)], 1)
    out[1:] += rng.normal(0.0, 1.2, out[1:].shape)  # the hand's wobble; the root stays on the root
    return np.round(out, 1)


def wind_angle(cam, model, wind):
    """Image angle of the wind seen at the head, and its visible fraction (foreshortening)."""
    c = model.rest_points[:, 0].mean(0)
    a, _ = cam.project(c)
    b, _ = cam.project(c + 0.05 * np.asarray(wind, float))
    ref, _ = cam.project(c + np.array([0.05, 0.0, 0.0]) @ np.eye(3))
    d = b - a
    full = np.linalg.norm(ref - a)
    return float(np.arctan2(d[1], d[0])), float(min(1.0, np.linalg.norm(d) / max(full, 1e-9)))


def sketch_doc(model, camd, frame, locks, wind, strength, flutter, seed, image=None):
    cam = make_camera(camd["position"], camd["target"], camd["up"], camd["fov_deg"], W, H)
    rest_uv, _ = cam.project(model.rest_points)
    ang, vis = wind_angle(cam, model, wind)
    rng = np.random.default_rng(seed)
    strands = {}
    for lock in locks:
        k = model.lock_index(lock)
        st = strength * vis * rng.uniform(0.85, 1.1)
        pts = draw_stroke(
            rest_uv[k],
            ang,
            st,
            flutter * rng.uniform(0.6, 1.2),
            rng.uniform(0, 2 * np.pi),
            rng,
            int(rng.integers(6, 10)),
        )
        strands[lock] = pts.tolist()
    doc = {
        "format": "hgsketch",
        "version": 1,
        "width": W,
        "height": H,
        "frame": frame,
        "camera": camd,
        "strands": strands,
    }
    if image:
        doc["image"] = image
    return doc


def write_json(path: Path, doc):
    """Readable JSON with each stroke's points on one line."""
    body = {k: v for k, v in doc.items() if k != "strands"}
    text = json.dumps(body, indent=1)
    if "strands" in doc:
        rows = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in doc["strands"].items())
        text = text[:-2] + ',\n "strands": {\n' + rows + "\n }\n}"
    path.write_text(text + "\n")


def write_svg(path: Path, doc):
    """The same sketch as an SVG (cubic-free polyline paths) plus its sidecar."""
    lines = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}">']
    for lock, pts in doc["strands"].items():
        d = "M " + " L ".join(f"{u:.1f} {v:.1f}" for u, v in pts)
        lines.append(f'  <path id="{lock}" d="{d}" fill="none" stroke="black" stroke-width="3"/>')
    lines.append("</svg>")
    path.write_text("\n".join(lines) + "\n")
    side = {k: v for k, v in doc.items() if k != "strands"}
    write_json(path.with_name(path.name + ".json"), side)


def pipeline(g, head, layout, sketch_paths, *, name, database=SIDE_WIND, camera=None, frames=120):
    """The sketches-to-animation graph, rendered and exported under --out as NAME.*;
    ``camera``: a fixed key camera's params."""
    g.add("mesh.load_head", "head", path=head)
    g.add("hair.build_strands", "strands", layout=layout)
    g.add("impulse.design", "impulses", **database)
    g.add("sim.batch", "sim", duration=1.0)
    g.add("sketch.load", "sketches", paths=sketch_paths, frames=frames)
    g.add("camera.track", "track", frames=frames)
    g.add("match.project", "project")
    g.add("match.find", "find", th=0.6, mode="joint")  # one unit for all locks: coherent hair
    g.add("deform.rbf", "deform")
    # units stretched to 0.3 frames a frame: each key's motion spreads over ~13 frames of the shot
    g.add("timeline.transition", "transition", c=1.0, playback_rate=0.3)
    g.add("timeline.on_twos", "twos")
    g.add("render.thickness", "thickness")
    g.add("render.toon", "toon", width=W, height=H)
    g.add("export.frames", "frames", pattern=f"{name}/frames/frame_%04d.png")
    g.add("export.video", "video", mp4=f"{name}.mp4", gif=f"{name}.gif")
    g.add("export.svg", "svg", pattern=f"{name}/svg/frame_%04d.svg", width=W, height=H)
    g.add("export.usd", "usd", path=f"{name}.usd")
    wires = [
        ("head.head", "strands.head"),
        ("strands.model", "sim.model"),
        ("impulses.impulses", "sim.impulses"),
        ("strands.model", "sketches.model"),
        ("sim.db", "project.db"),
        ("sketches.sketches", "project.sketches"),
        ("project.projection", "find.projection"),
        ("sketches.sketches", "find.sketches"),
        ("sim.db", "deform.db"),
        ("sketches.sketches", "deform.sketches"),
        ("find.matches", "deform.matches"),
        ("deform.units", "transition.units"),
        ("track.track", "transition.camera"),
        ("strands.model", "transition.model"),
        ("transition.animation", "twos.animation"),
        ("deform.units", "twos.units"),  # every key frame is a drawing that is shown
        ("twos.held", "thickness.animation"),
        ("thickness.meshes", "toon.meshes"),
        ("twos.held", "toon.animation"),
        ("head.head", "toon.head"),
        ("toon.frames", "frames.frames"),
        ("toon.frames", "video.frames"),
        ("twos.held", "svg.animation"),
        ("head.head", "svg.head"),
        ("twos.held", "usd.animation"),
        ("head.head", "usd.head"),
    ]
    if camera is not None:
        g.add("camera.key", "camera", frame=0, width=W, height=H, **camera)
        wires += [("camera.keys", "sketches.cameras"), ("camera.keys", "track.keys")]
    else:
        wires += [("sketches.keys", "track.keys")]
    for a, b in wires:
        g.connect(a, b)
    # Where the editor draws each node: its "Lay out graph" layout, wires left to right.
    for nid, (x, y) in layered_positions(g).items():
        g.set_ui(nid, pos=[x, y])
    # tests/test_example_graphs.py runs every example with these (a small database, small frames)
    g.ui["test_overrides"] = {
        "impulses.grid_directions": 4,
        "impulses.grid_strengths": [1.0, 2.0],
        "impulses.grid_elevations_deg": [0.0],
        "impulses.grid_starts": [0.0],
        "sim.duration": 0.5,
        "strands.links": 8,
        "toon.width": 320,
        "toon.height": 180,
    }
    return g


def main(out_dir: Path = GRAPHS) -> None:
    """Write the three example graphs into ``out_dir`` and their sketches into ``out_dir/sketches``."""
    out_dir = Path(out_dir)
    sketches = out_dir / "sketches"
    sketches.mkdir(parents=True, exist_ok=True)
    # wind_demo: a fixed front camera; a wind from the character's left rises, gusts,
    # streams the hair sideways, then dies down and the hair swings back.
    m1 = rest_model("builtin:head", "builtin:default")
    wind = [1.0, -0.25, 0.0]
    keys = [
        (0, ["bang_l2", "bang_c", "bang_r2"], 0.12, 0.05),
        (32, ["bang_l3", "bang_c", "bang_r2", "side_l1", "side_r1"], 0.45, 0.15),
        (68, ["bang_l3", "bang_l1", "bang_r1", "bang_r3", "side_l1", "side_r1", "ahoge"], 0.75, 0.3),
        (104, ["bang_l2", "bang_c", "bang_r2", "side_r1"], -0.2, 0.1),
    ]
    names = []
    for i, (frame, locks, strength, flutter) in enumerate(keys):
        doc = sketch_doc(m1, FRONT, frame, locks, wind, strength, flutter, seed=100 + i)
        doc.pop("camera")  # the graph's camera.key gives the camera
        if i == 2:  # one key as SVG + sidecar, as an animator's drawing program writes it
            name = f"wind_{i + 1}.svg"
            write_svg(sketches / name, doc)
        else:
            name = f"wind_{i + 1}.sketch.json"
            write_json(sketches / name, doc)
        names.append(f"sketches/{name}")
    g = pipeline(hairgraph.new(), "builtin:head", "builtin:default", names, name="wind_demo", camera=FRONT)
    hairgraph.save(g, out_dir / "wind_demo.hgraph")

    # head_turn: the camera swings from the front round to the character's right side
    # (paper Fig. 10) while a wind from the front streams the hair backwards.
    wind = [0.0, 0.1, -1.0]
    cams = [
        (0, [0.0, 0.02, 0.8]),
        (40, [0.45, 0.05, 0.66]),
        (80, [0.75, 0.06, 0.27]),
        (119, [0.8, 0.04, -0.05]),
    ]
    strengths = [0.2, 0.5, 0.7, 0.6]
    names = []
    for i, (frame, pos) in enumerate(cams):
        camd = {"position": pos, "target": [0.0, -0.01, 0.0], "up": [0.0, 1.0, 0.0], "fov_deg": 30.0}
        locks = ["bang_c", "bang_r2", "side_r1", "side_r3", "back_08"] if i else ["bang_l2", "bang_c", "bang_r2"]
        doc = sketch_doc(m1, camd, frame, locks, wind, strengths[i], 0.15, seed=200 + i)
        name = f"turn_{i + 1}.sketch.json"
        write_json(sketches / name, doc)
        names.append(f"sketches/{name}")
    g = pipeline(hairgraph.new(), "builtin:head", "builtin:default", names, name="head_turn", database=TURN_WIND)
    hairgraph.save(g, out_dir / "head_turn.hgraph")

    # second_character: another head and hairstyle, its own lock layout; a wind from the
    # other side, lifting the hair a little. Fixed camera.
    m2 = rest_model("builtin:head2", "builtin:second")
    wind = [-1.0, 0.2, 0.0]
    keys = [
        (0, ["bang_2", "bang_4", "bang_6"], 0.1, 0.05),
        (45, ["bang_1", "bang_3", "bang_5", "side_l2", "side_r2"], 0.55, 0.2),
        (95, ["bang_2", "bang_4", "bang_6", "side_l2", "side_r2", "crown_2"], 0.8, 0.25),
    ]
    names = []
    for i, (frame, locks, strength, flutter) in enumerate(keys):
        doc = sketch_doc(m2, FRONT, frame, locks, wind, strength, flutter, seed=300 + i)
        name = f"second_{i + 1}.sketch.json"
        write_json(sketches / name, doc)
        names.append(f"sketches/{name}")
    g = pipeline(hairgraph.new(), "builtin:head2", "builtin:second", names, name="second_character", camera=FRONT)
    hairgraph.save(g, out_dir / "second_character.hgraph")


def lay_out_files(paths):
    """Set every node's ``ui.pos`` in the .hgraph files ``paths`` to ``layered_positions``;
    the rest of each file stays byte for byte (the files are hairgraph.save's JSON)."""
    for path in paths:
        g = hairgraph.load(path)
        doc = json.loads(Path(path).read_text())
        for nid, (x, y) in layered_positions(g).items():
            doc["nodes"][nid].setdefault("ui", {})["pos"] = [x, y]
        Path(path).write_text(json.dumps(doc, indent=2, sort_keys=False, allow_nan=False) + "\n")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="Write the example graphs and draw their key sketches.")
    ap.add_argument("--out", type=Path, default=GRAPHS, help=f"folder to write into (default: {GRAPHS})")
    ap.add_argument("--positions", action="store_true", help="only lay out the nodes of every graphs/*.hgraph")
    a = ap.parse_args()
    if a.positions:
        lay_out_files(sorted(GRAPHS.glob("*.hgraph")))
    else:
        main(a.out)
