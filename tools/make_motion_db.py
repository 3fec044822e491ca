"""Writes graphs/motion_db.hgraph: the graph that builds the motion database of the default character.

320 impulse designs (wind, forces on root/middle/tip-weighted parts, head tilts; 16
directions at two elevations, two strengths, two start times) x all 31 demo locks,
simulated for one second and cut into units of 5 frames, saved to out/motion.hgdb when
the graph is run. This script only writes the graph (it simulates nothing); ``--out``
writes into another folder (tests/test_generators.py checks the shipped file is
reproduced).

Run: ``.venv/bin/python tools/make_motion_db.py [--out FOLDER]``
"""

from pathlib import Path

import hairgraph
from hairgraph.layout import layered_positions

GRAPHS = Path(__file__).resolve().parents[1] / "graphs"


def motion_db_graph():
    g = hairgraph.new()
    g.add("mesh.load_head", "head")
    g.add("hair.build_strands", "strands")
    g.add(
        "impulse.design",
        "impulses",
        grid_kinds=["wind", "force", "head_move"],
        grid_directions=8,
        grid_elevations_deg=[-20.0, 20.0],
        grid_strengths=[0.5, 1.0],
        grid_regions=["uniform", "middle", "tip"],
        grid_starts=[0.05, 0.25],
    )
    g.add("sim.batch", "sim", duration=1.0)
    g.add("sim.save_db", "save", file="motion.hgdb")
    g.connect("head.head", "strands.head")
    g.connect("strands.model", "sim.model")
    g.connect("impulses.impulses", "sim.impulses")
    g.connect("sim.db", "save.db")
    # Where the editor draws each node: its "Lay out graph" layout, wires left to right.
    for nid, (x, y) in layered_positions(g).items():
        g.set_ui(nid, pos=[x, y])
    # The test suite runs every example graph; these make it quick (fewer directions, less time).
    g.ui["test_overrides"] = {"impulses.grid_directions": 2, "impulses.grid_elevations_deg": [0.0], "sim.duration": 0.5}
    return g


def main(out_dir: Path = GRAPHS) -> None:
    """Write ``motion_db.hgraph`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    hairgraph.save(motion_db_graph(), out_dir / "motion_db.hgraph")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="Write graphs/motion_db.hgraph.")
    ap.add_argument("--out", type=Path, default=GRAPHS, help=f"folder to write into (default: {GRAPHS})")
    main(ap.parse_args().out)
